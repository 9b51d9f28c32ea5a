"""Task parsing, travel cost, target ranking and room visit order (no torch, no FastAPI)."""
