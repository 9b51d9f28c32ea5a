"""The FastAPI sidecar and the `ceci` CLI."""
