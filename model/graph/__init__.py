"""The scene-graph core: value types, the JSON document and its checks, `SceneGraph` (no torch)."""
