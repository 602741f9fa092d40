"""Readers for public dataset layouts: KITTI, TUM RGB-D, TartanAir, EuRoC."""
