"""Other graph formats: one module each (Spark-DSG, Matterport3D, node-link), and their registry."""
