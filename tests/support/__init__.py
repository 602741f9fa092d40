"""Test scaffolding, not installed: tiny random-weight models and their exports (tiny_models.py), a toy
training set in the official layout (toy_dataset.py), a textured corridor for two-view geometry (corridor.py)."""
