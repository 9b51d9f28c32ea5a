"""The HTTP API: app factory, settings, dependencies, routes, schemas, errors and middleware."""
