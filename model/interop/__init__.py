"""Converters for foreign scene-graph formats: Spark-DSG (Hydra) and Matterport3D houses."""
