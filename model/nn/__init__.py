"""The CECI network, its fast inference path, checkpoints and the predictor."""
