"""The CECI networks (the paper's GCN and the v2 context network), checkpoints and the predictor."""
