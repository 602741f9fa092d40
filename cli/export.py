"""mvo-export: MVOFormer (+ Sea-RAFT, DINOv3) checkpoints -> a model directory that mvo-run executes.

Examples:
  mvo-export --mvoformer MVOFormer.pth --sea-raft Tartan-C-T-TSKH-kitti432x960-S.pth --out models/mvoformer
  mvo-export --mvoformer MVOFormer_nodino.pth --dinov3 dinov3_vits16plus.pth --sea-raft S.pth --out m
  mvo-export --mvoformer stage_1_model.pth --sea-raft M.pth --sea-raft-variant L --out models/stage1-L
  mvo-export --mvoformer trained_on_dis.pth --flow-source dis --out models/dis

Writes one ONNX file per graph (opset 18, static shapes, batch 1) and manifest.json; every graph is
run in ONNX Runtime CPU after export and compared with torch (--no-verify skips that).
"""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from mvoformer.cli.common import VERSION_OPTION, Command, command_app, run_app, torch_extra
from mvoformer.runtime.contract import Configuration, FlowSource
from mvoformer.runtime.dis_flow import DISPreset
from mvoformer.runtime.errors import fail, one_line_errors

app = command_app("Export MVOFormer checkpoints to an ONNX model directory for mvo-run.")


class SeaRAFTVariant(str, Enum):
    """Mirrors mvoformer.models.sea_raft.Variant, which cannot be imported here without torch."""

    S = "S"
    M = "M"
    L = "L"


@app.command(cls=Command, name="mvo-export")
@one_line_errors
def export(
    mvoformer: Path = typer.Option(..., "--mvoformer", help="MVOFormer.pth, stage_1_model.pth or a checkpoint "
                                   "of this project's training."),
    out: Path = typer.Option(..., "--out", help="Model directory to write (new, empty, or --force)."),
    sea_raft: Optional[Path] = typer.Option(None, "--sea-raft", help="Sea-RAFT weights (.pth or .safetensors)."),
    sea_raft_variant: Optional[SeaRAFTVariant] = typer.Option(
        None, "--sea-raft-variant", case_sensitive=False,
        help="S or M (checked against the weights; detected if not given), L = M weights with 12 iterations."),
    dinov3: Optional[Path] = typer.Option(
        None, "--dinov3", help="DINOv3 ViT-S+/16 weights, when the MVOFormer file does not carry them."),
    height: int = typer.Option(480, "--height", help="Input height of every graph (multiple of 8)."),
    width: int = typer.Option(640, "--width", help="Input width of every graph (multiple of 8)."),
    flow_source: Optional[FlowSource] = typer.Option(
        None, "--flow-source", help="sea_raft (graphs in the directory) or dis (OpenCV DIS in the runtime); "
        "default: sea_raft, or what the checkpoint was trained on."),
    configuration: Optional[Configuration] = typer.Option(
        None, "--configuration", help="full or flow_only; default: read from the checkpoint."),
    dis_preset: Optional[DISPreset] = typer.Option(
        None, "--dis-preset", help="DIS preset for --flow-source dis (default: the checkpoint's, else medium)."),
    force: bool = typer.Option(False, "--force", help="Export into a non-empty --out (its model files are replaced)."),
    verify: bool = typer.Option(True, "--verify/--no-verify", help="Compare each graph in ONNX Runtime with torch."),
    version: bool = VERSION_OPTION,
) -> None:
    """Export the flow_features, flow, dino and decoder graphs the configuration needs, and manifest.json."""
    with torch_extra("mvo-export"):
        from mvoformer.export.exporter import ParityError, check_output_dir, check_size, export_model_dir
        from mvoformer.export.sources import load_sources

    # Cheap checks first: loading full-size checkpoints takes seconds.
    check_size(height, width)
    check_output_dir(out, force)
    _check_sources_stay(out, {"the --mvoformer file": mvoformer, "the --sea-raft file": sea_raft,
                              "the --dinov3 file": dinov3})
    models = load_sources(mvoformer, sea_raft, dinov3, None if sea_raft_variant is None else sea_raft_variant.value,
                          flow_source, configuration, None if dis_preset is None else dis_preset.value)
    for note in models.notes:
        typer.echo(f"note: {note}", err=True)
    typer.echo(f"exporting {models.configuration.value} model, flow from {models.flow_source.value}, "
               f"{height}x{width} -> {out}")
    try:
        report = export_model_dir(models, out, height, width, force=force, verify=verify, progress=_print_graph)
    except ParityError as error:  # not bad input, but a model the runtime would compute differently
        fail(str(error), code=1)
    typer.echo(f"manifest:      {report.manifest}")


def _check_sources_stay(out: Path, sources: dict[str, Optional[Path]]) -> None:
    """--force replaces the manifest and graph files of --out: none of them may be a checkpoint the export reads."""
    from mvoformer.runtime.contract import GRAPH_FILES, MANIFEST_NAME
    from mvoformer.runtime.errors import InputError
    from mvoformer.runtime.output_paths import ReadFiles

    read = ReadFiles({what: [path] for what, path in sources.items() if path is not None})
    for name in (MANIFEST_NAME, *GRAPH_FILES.values()):
        what = read.find(out / name)
        if what is not None:
            raise InputError(f"--out {out}: exporting replaces its {name}, which is {what}")


def _print_graph(report) -> None:
    checks = "; ".join(f"{name} {p.describe()}" for name, p in report.parity.items()) or "not verified"
    typer.echo(f"  {report.path.name:<20} {report.bytes / 1e6:8.2f} MB  {report.seconds:6.1f} s  {checks}")


def main() -> None:
    run_app(app)


if __name__ == "__main__":
    main()
