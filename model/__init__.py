"""Scene graphs, taxonomy, HM3D dataset and the CECI affordance estimator (no HTTP)."""
