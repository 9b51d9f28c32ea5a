"""The `ceci` command line: one module per command, shared options in common.py."""
