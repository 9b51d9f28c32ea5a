"""HM3D-Semantics reading, dataset build, augmentation, encoding and synthetic buildings."""
