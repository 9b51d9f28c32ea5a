"""ASGI middleware the libraries lack: load shedding, timeouts, request ids and logs."""
