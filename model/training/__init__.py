"""Training of the networks and the calibration of their heads."""
