"""The options that benchmarks.accuracy and benchmarks.accuracy_precision share (the same sequences, so
the same ways to choose them)."""

from __future__ import annotations

import typer

from benchmarks._common import SHARED_DATA

SYNTHETIC_SEQUENCES = typer.Option(6, "--synthetic-sequences", help="Synthetic test sequences (0: none).")
SYNTHETIC_FRAMES = typer.Option(60, "--synthetic-frames", help="Frames per synthetic sequence.")
SYNTHETIC_SIZE = typer.Option("240x320", "--synthetic-size", help="Rendered HxW of the synthetic frames.")
SKIP_SHARED = typer.Option(False, "--skip-shared", help="Synthetic sequences only.")
DATA_ROOT = typer.Option(SHARED_DATA, "--data-root", help="Folder holding the shared clips.")
MAX_FRAMES = typer.Option(None, "--max-frames", help="First N frames of each shared clip.")
THREADS = typer.Option(2, "--threads", help="ORT intra-op threads and OpenCV threads.")
