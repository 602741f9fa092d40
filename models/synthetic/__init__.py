"""Synthetic scenes with exact flow and poses (numpy + OpenCV only, no torch)."""
