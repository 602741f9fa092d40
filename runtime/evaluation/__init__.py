"""Trajectory evaluation as evo computes it: alignment, ATE, RPE, KITTI metrics (numpy only)."""
