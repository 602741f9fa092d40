"""The options mvo-run and mvo-batch share, written once (mvo-batch applies them to every sequence)."""

from __future__ import annotations

import typer

from mvoformer.runtime.pose_chain import ScaleMode
from mvoformer.runtime.providers import Device

STRIDE_OPTION = typer.Option(1, "--stride", help="Use every n-th frame.")
START_OPTION = typer.Option(0, "--start", help="Index of the first frame used.")
FORMAT_OPTION = typer.Option("tum", "--format", help="Trajectory format (tartanair is written in NED).")
DEVICE_OPTION = typer.Option(Device.AUTO, "--device", help="onnxruntime execution provider (falls back to cpu).")
SCALE_OPTION = typer.Option(ScaleMode.NETWORK, "--scale", help="Step lengths: as predicted, 1, or the GT motion "
                            "norm of each pair (needs GT).")
T_MAX_DIFF_OPTION = typer.Option(0.01, "--t-max-diff", help="Max timestamp difference to match GT poses (s).")
