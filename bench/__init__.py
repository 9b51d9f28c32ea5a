"""Benchmarks (`make bench`) and the `ceci serve` launcher they and the tests share."""
