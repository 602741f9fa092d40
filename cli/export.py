"""mvo-export: MVOFormer (+ Sea-RAFT, DINOv3) checkpoints -> a model directory that mvo-run executes.

Examples:
  mvo-export --mvoformer MVOFormer.pth --sea-raft Tartan-C-T-TSKH-kitti432x960-S.pth --out models/mvoformer
  mvo-export --mvoformer MVOFormer_nodino.pth --dinov3 dinov3_vits16plus.pth --sea-raft S.pth --out m
  mvo-export --mvoformer stage_1_model.pth --sea-raft M.pth --sea-raft-variant L --out models/stage1-L
  mvo-export --mvoformer trained_on_dis.pth --flow-source dis --out models/dis
  mvo-export --mvoformer MVOFormer.pth --sea-raft S.pth --precision int8 --out models/mvoformer-int8
  mvo-export --from-model models/mvoformer --precision fp16 --out models/mvoformer-fp16

Writes one ONNX file per graph (opset 18, static shapes, batch 1) and manifest.json; every graph is
run in ONNX Runtime CPU after export and compared with torch (--no-verify skips that). --precision int8
or fp16 then derives reduced-precision graphs from the fp32 ones, calibrated and compared on real frames
(--calibration-frames); --from-model does that for a directory exported before (the bundled model too).
"""

from __future__ import annotations

import shutil
import tempfile
from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from mvoformer.cli.common import VERSION_OPTION, Command, command_app, run_app, torch_extra
from mvoformer.runtime.contract import Configuration, FlowSource
from mvoformer.runtime.dis_flow import DISPreset
from mvoformer.runtime.errors import InputError, fail, one_line_errors
from mvoformer.runtime.precision import Precision

app = command_app("Export MVOFormer checkpoints to an ONNX model directory for mvo-run.")


class SeaRAFTVariant(str, Enum):
    """Mirrors mvoformer.models.sea_raft.Variant, which cannot be imported here without torch."""

    S = "S"
    M = "M"
    L = "L"


@app.command(cls=Command, name="mvo-export")
@one_line_errors
def export(
    mvoformer: Optional[Path] = typer.Option(None, "--mvoformer", help="MVOFormer.pth, stage_1_model.pth or a "
                                             "checkpoint of this project's training."),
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
    precision: Precision = typer.Option(Precision.FP32, "--precision", help="fp32, int8 (CPU: static QDQ, "
                                        "kept per graph where it measures faster) or fp16 (GPU providers)."),
    from_model: Optional[Path] = typer.Option(None, "--from-model", help="Reduce this exported fp32 model "
                                              "directory to --precision instead of exporting checkpoints."),
    calibration_frames: Optional[Path] = typer.Option(None, "--calibration-frames", help="A KITTI, TUM, TartanAir "
                                                      "or EuRoC folder (default: ../shared/data's TUM fr1/rpy clip)."),
    calibration_pairs: int = typer.Option(16, "--calibration-pairs", help="Frame pairs calibrated and compared on."),
    speed_check: bool = typer.Option(True, "--speed-check/--no-speed-check", help="int8: keep a graph int8 only "
                                     "where it runs faster than fp32 on this CPU (off: for another CPU)."),
    threads: Optional[int] = typer.Option(None, "--threads", help="onnxruntime threads for calibration and timing."),
    version: bool = VERSION_OPTION,
) -> None:
    """Export the flow_features, flow, dino and decoder graphs the configuration needs, and manifest.json."""
    with torch_extra("mvo-export"):
        from mvoformer.export.exporter import ParityError, check_output_dir, check_size, export_model_dir
        from mvoformer.export.reduce import reduce_model_dir
        from mvoformer.export.sources import load_sources

    if (mvoformer is None) == (from_model is None):
        raise InputError("give --mvoformer (checkpoints to export) or --from-model (an exported fp32 directory)")
    check_output_dir(out, force)

    def reduce(source: Path) -> None:
        typer.echo(f"reducing {source} to {precision.value} -> {out}")
        report = reduce_model_dir(source, out, precision, calibration_frames, calibration_pairs, threads,
                                  speed_check, force, progress=_print_reduced)
        e2e = report.reduction["end_to_end"]
        typer.echo(f"end to end over {e2e['pairs']} calibration pairs: motion rel {e2e['motion']['rel']:.2g}, "
                   f"rotation within {e2e['rotation_difference_deg']['max']:.3g} deg of fp32's")
        typer.echo(f"manifest:      {out / 'manifest.json'}")

    if from_model is not None:
        if precision is Precision.FP32:
            raise InputError("--from-model needs --precision int8 or fp16")
        reduce(from_model)
        return
    # Cheap checks first: loading full-size checkpoints takes seconds.
    check_size(height, width)
    _check_sources_stay(out, {"the --mvoformer file": mvoformer, "the --sea-raft file": sea_raft,
                              "the --dinov3 file": dinov3})
    models = load_sources(mvoformer, sea_raft, dinov3, None if sea_raft_variant is None else sea_raft_variant.value,
                          flow_source, configuration, None if dis_preset is None else dis_preset.value)
    for note in models.notes:
        typer.echo(f"note: {note}", err=True)
    typer.echo(f"exporting {models.configuration.value} model, flow from {models.flow_source.value}, "
               f"{height}x{width} -> {out}")
    fp32_out = out if precision is Precision.FP32 else Path(tempfile.mkdtemp(prefix=f".{out.name}.fp32-",
                                                                              dir=out.parent if out.parent.is_dir() else None))
    try:
        report = export_model_dir(models, fp32_out, height, width, force=force, verify=verify, progress=_print_graph)
        if precision is Precision.FP32:
            typer.echo(f"manifest:      {report.manifest}")
        else:
            reduce(fp32_out)
    except ParityError as error:  # not bad input, but a model the runtime would compute differently
        fail(str(error), code=1)
    finally:
        if fp32_out != out:
            shutil.rmtree(fp32_out, ignore_errors=True)


def _print_reduced(result) -> None:
    from mvoformer.export.reduce import describe

    typer.echo(f"  {describe(result)}")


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
