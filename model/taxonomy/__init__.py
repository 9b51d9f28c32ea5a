"""The class taxonomy, its affordance categories and the raw-label mapping (reviewed data files)."""
