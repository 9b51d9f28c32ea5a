"""The scene-graph core: nodes, edges, validation, JSON and networkx forms (no torch)."""
