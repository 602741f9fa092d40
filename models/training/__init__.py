"""Training: datasets in the official layout, augmentation, the two-stage recipe."""
