"""The room visit order: the problem and its objectives, the exact and the heuristic solver."""
