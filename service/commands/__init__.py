"""Sub-commands of the `ceci` CLI, one module per job."""
