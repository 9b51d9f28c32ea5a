"""The HTTP API's bodies (pydantic): requests, responses and their OpenAPI examples."""
