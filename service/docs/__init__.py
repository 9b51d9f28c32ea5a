"""The generated parts of README.md and docs/: `python -m service.docs` (`make docs`)."""
