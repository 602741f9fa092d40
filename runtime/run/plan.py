"""The mvo-run use case: `plan` checks everything a run needs, `RunPlan.execute` runs it.

`plan` makes every check that can be made before the first pose, once, cheapest first, before any output
is opened: the options, the input and its calibration, the ground truth (``--scale gt`` needs it; it must
share timestamps with the frames, and fewer than 90 % shared is warned of), the output paths (writable,
distinct, none of them a file the run reads), the first two decodable frames (the intrinsics must fit
their size), the model directory, the onnxruntime sessions, and last both frames through the odometry's
preprocessing. Bad input is a one-line error (`runtime.errors`); nothing has been written, so an earlier
result under the same name is intact.

`RunPlan.execute` opens the files and streams: each final pose (and its raw motion) is written and flushed
as it comes. The first Ctrl-C lets the current frame finish, flushes the trajectory stage into the files
and stops; a second stops at once. An input error mid-stream (a frame of another size) stops the run the
same way, keeping what was written; it is returned in the result, as is a stream of fewer than two frames.
Then come the summary and, with ground truth or ``--plot``, the evaluation and the plot.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator
from contextlib import ExitStack, closing
from dataclasses import dataclass
from itertools import chain
from pathlib import Path

from mvoformer.runtime import model_dir as model_dirs
from mvoformer.runtime.backend import check_view, make_stage
from mvoformer.runtime.camera import check_intrinsics
from mvoformer.runtime.errors import InputError
from mvoformer.runtime.evaluation import Comparison
from mvoformer.runtime.frames import Frame
from mvoformer.runtime.gt_steps import GroundTruthSteps, require_common_timestamps
from mvoformer.runtime.limits import check_threads, check_tolerance
from mvoformer.runtime.model_dir import ModelError, ModelSpec, load_model_dir
from mvoformer.runtime.odometry import Odometry, Pose
from mvoformer.runtime.output_paths import STDOUT, check_outputs
from mvoformer.runtime.overlay import OverlayVideo, check_video_path
from mvoformer.runtime.pose_chain import ScaleMode
from mvoformer.runtime.run.evaluate import evaluate_and_plot
from mvoformer.runtime.run.inputs import RunInput, open_input
from mvoformer.runtime.run.loop import PoseLog, StopOnSignal, track_frames
from mvoformer.runtime.run.options import RunOptions
from mvoformer.runtime.run.outputs import MotionWriter, default_output
from mvoformer.runtime.run.record import run_record, write_record
from mvoformer.runtime.run.report import Progress, RunResult, WarningHandler, format_summary
from mvoformer.runtime.trajectory import OutputFormat, TrajectoryWriter
from mvoformer.runtime.version import package_version
from mvoformer.runtime.viz import RunView, import_rerun

SCALE_NOTES = {
    ScaleMode.NETWORK: "translation as the network predicts it (monocular: the trajectory's scale is arbitrary)",
    ScaleMode.UNIT: "every step has length 1",
    ScaleMode.GT: "every step rescaled to the ground-truth motion norm of its frame pair (TartanVO protocol)",
}
FORMAT_NOTES = {
    OutputFormat.TUM: "tum: timestamp tx ty tz qx qy qz qw, timestamps in seconds",
    OutputFormat.KITTI: "kitti: 3x4 row-major camera-to-world, no timestamps",
    OutputFormat.TARTANAIR: "tartanair: tx ty tz qx qy qz qw, no timestamps",
}
CONVENTION_NOTES = {"camera": "x right, y down, z forward", "ned": "x forward, y right, z down"}
MIN_MATCHED_SHARE = 0.9  # of the frames with a ground-truth pose: below this, the likely cause is named
TO_STDOUT = ("--output", "--motions")  # the outputs that may be '-'

log = logging.getLogger("mvoformer")


@dataclass(frozen=True, eq=False)
class RunPlan:
    """A checked run, ready to execute once: its inputs, outputs, model and odometry."""

    options: RunOptions
    input: RunInput
    output: Path  # the trajectory file
    spec: ModelSpec
    frame_size: tuple[int, int]  # (height, width) of the decoded frames
    frames: Iterator[Frame]  # the first two frames (decoded by the plan) and the rest
    odometry: Odometry
    steps: GroundTruthSteps | None  # scale mode gt: each pair's step length

    def header(self) -> list[str]:
        """The comment lines that say what the files hold (the trajectory writer adds ``# convention:``)."""
        src, o = self.input, self.options
        h, w = self.frame_size
        k = " ".join(f"{n} {v:.10g}" for n, v in zip(("fx", "fy", "cx", "cy"), src.intrinsics.as_tuple()))
        dist = ",".join(f"{v:.10g}" for v in src.distortion) if src.distortion else "none"
        gt_note = f", from {src.ground_truth_source}" if o.scale is ScaleMode.GT and src.ground_truth_source else ""
        convention = self.convention
        return [
            f"mvo-run (mvoformer {package_version()}): MVOFormer monocular visual odometry",
            f"input: {src.source} ({src.kind}, {w}x{h} frames, start {src.frames.start}, stride "
            f"{src.frames.stride}); timestamps: {src.clock}",
            f"model: {self.spec.path} ({self.spec.configuration.value}, {self.spec.flow_source.value} flow, "
            f"input {self.spec.input_size[1]}x{self.spec.input_size[0]})",
            f"intrinsics: {k} (pixels of the input frames); distortion: {dist}; resize: {o.resize.value}",
            f"scale: {o.scale.value}: {SCALE_NOTES[o.scale]}{gt_note}",
            f"backend: {self.odometry.stage.describe()}{self._view_note()}",
            f"poses: camera-to-world, first pose identity, {convention} convention ({CONVENTION_NOTES[convention]})",
            f"format: {FORMAT_NOTES[o.fmt]}",
        ]

    def _view_note(self) -> str:
        """Where --track-view asked for a finer view: the one this input gives, or why there is none."""
        if self.options.track_view <= 1.0:
            return ""
        view = self.odometry.view
        if view is None:
            return " (the frames are no finer than the network's input: tracks on the network's input)"
        h, w = view.crop.dst_size
        return f" ({w}x{h} here)"

    @property
    def convention(self) -> str:
        """The axes of the written poses: TartanAir files are NED, the others camera convention."""
        return "ned" if self.options.fmt is OutputFormat.TARTANAIR else "camera"

    def execute(self, warnings: WarningHandler | None = None) -> RunResult:
        """Track every frame into the files; the result holds what was done and the report to print."""
        o = self.options
        progress = Progress(len(self.input.frames), quiet=o.quiet)
        if warnings is not None:
            warnings.progress = progress  # warnings clear the progress line first
        keep = PoseLog() if self.input.ground_truth is not None or o.plot is not None else None
        result = RunResult()
        header = self.header()
        t0 = time.perf_counter()
        with ExitStack() as files, StopOnSignal() as stop:
            trajectory = files.enter_context(TrajectoryWriter(self.output, o.fmt.value, header, "camera"))
            motions = files.enter_context(MotionWriter(o.motions, header)) if o.motions is not None else None
            view = self._view(files)
            video = files.enter_context(closing(OverlayVideo(o.video_out, self.input.frames.rate))) \
                if o.video_out is not None else None

            def write(pose: Pose) -> None:
                trajectory.write(pose.matrix, pose.timestamp)
                if pose.motion is not None:
                    if motions is not None:
                        motions.write(pose.motion)
                    result.motions += 1
                if view is not None:
                    view.add(result.frames, pose)
                if video is not None:
                    video.add(pose)
                result.frames += 1
                if keep is not None:
                    keep.add(pose)
                progress.update(result.frames)

            try:
                for pose in track_frames(self.odometry, self.frames, self.steps, stop=lambda: stop.requested,
                                         tracked=None if view is None else lambda: self._live(view)):
                    write(pose)
            except KeyboardInterrupt:  # a second Ctrl-C: stop at once, still writing what the back end holds
                result.interrupted = True
                self._flush_into(write)
            except (ValueError, OSError) as error:  # bad input mid-stream: stop, keep the files
                result.error = error
                self._flush_into(write)
            result.interrupted = result.interrupted or stop.requested
            result.seconds = time.perf_counter() - t0
            progress.close()
            result.skipped = self.input.frames.skipped
            result.dropped = getattr(self.input.frames, "dropped", 0)
            report, result.comparison = self._report(result, keep)
            if view is not None and result.comparison is not None:
                view.reference(result.comparison)
        result.report = "\n".join(report)
        if o.json is not None:
            write_record(o.json, run_record(self, result))
        return result

    def _live(self, view: RunView) -> None:
        """The newest frame's provisional pose into the view (the final one follows when the window lets
        it go)."""
        pose = self.odometry.latest()
        if pose is not None:
            view.live(pose)

    def _view(self, files: ExitStack) -> RunView | None:
        """The Rerun view of the run (--viz, --rrd), closed with the files."""
        o = self.options
        if not (o.viz or o.rrd is not None):
            return None
        return files.enter_context(closing(RunView(Path(o.input).name or "live", o.rrd, spawn=o.viz)))

    def _flush_into(self, write) -> None:
        """The poses the back end still holds, after the loop stopped early (they are as good as those
        written); a failure here (a third Ctrl-C, a frame left half-tracked) keeps what is written."""
        try:
            for pose in self.odometry.finish():
                write(pose)
        except (Exception, KeyboardInterrupt):  # noqa: BLE001 - the files already hold every earlier pose
            pass

    def _report(self, result: RunResult, keep: PoseLog | None) -> tuple[list[str], Comparison | None]:
        """The summary's lines, and the evaluation's comparison (None without ground truth)."""
        o, times = self.options, self.odometry.times
        trajectory, motions = (None if p is None else "standard output" if p == STDOUT else str(p)
                               for p in (self.output, o.motions))
        lines = [f"providers:     {', '.join(self.odometry.providers)}",
                 f"timestamps:    {self.input.clock}",
                 format_summary(result, times.seconds, times.calls, trajectory=trajectory, motions=motions,
                                gt_unmatched=self.steps.unmatched if self.steps else 0, t_max_diff=o.t_max_diff)]
        done = self.odometry.stage.summary()
        if done is not None:
            lines.insert(2, f"backend:       {done}")
        comparison = None
        if keep is not None and len(keep) >= 2:
            evaluation, comparison = evaluate_and_plot(keep.trajectory(), self.input.ground_truth,
                                                       self.input.ground_truth_source, trajectory, o.plot,
                                                       o.t_max_diff)
            lines += evaluation
        for what, path in (("video", o.video_out), ("recording", o.rrd), ("record", o.json)):
            if path is not None:
                lines.append(f"{what + ':':<15}{path}")
        return lines, comparison


def plan(options: RunOptions) -> RunPlan:
    """Check everything a run needs (see the module docstring); raises a one-line error, writes nothing."""
    o = options
    check_threads(o.threads)
    check_tolerance(o.t_max_diff)
    check_view(o.track_view, o.backend)
    src = open_input(o.input, o.dataset.value if o.dataset else None, o.intrinsics, o.distortion, o.gt, o.fps,
                     o.start, o.stride, o.max_frames, o.calib_row)
    if o.scale is ScaleMode.GT and src.ground_truth is None:
        raise InputError("--scale gt needs ground truth: --gt FILE, or a --dataset folder that has it")
    if src.ground_truth is not None:
        _check_ground_truth_share(src, o.t_max_diff)
    output = o.output or default_output(o.input)
    outputs = {"--output": output, "--motions": o.motions, "--plot": o.plot, "--json": o.json, "--rrd": o.rrd,
               "--video-out": o.video_out}
    check_outputs(outputs, src.reads, TO_STDOUT)
    check_extras(o)
    head, rest = _first_two_frames(src)
    spec = _model_spec(o.model)
    check_outputs(outputs, {"a file of the model directory": spec.files}, TO_STDOUT)
    steps = GroundTruthSteps(src.ground_truth, o.t_max_diff) if o.scale is ScaleMode.GT else None
    odometry = Odometry(spec, intrinsics=src.intrinsics, distortion=src.distortion, device=o.device,
                        threads=o.threads, scale=o.scale, resize=o.resize,
                        backend=make_stage(o.backend, view=o.track_view))
    for frame in head:
        odometry.check_frame(frame.image)
    return RunPlan(o, src, output, spec, head[0].image.shape[:2], chain(head, rest), odometry, steps)


def check_extras(o: RunOptions) -> None:
    """What the viewer and the video need, before anything is opened: the Rerun SDK, a video suffix."""
    if o.viz or o.rrd is not None:
        import_rerun()
    if o.video_out is not None:
        check_video_path(o.video_out)


def _check_ground_truth_share(src: RunInput, t_max_diff: float) -> None:
    """Two frames at least must have a ground-truth pose; below MIN_MATCHED_SHARE of them, a warning names
    the likely cause (an assumed frame rate, ground truth of another rate or part of the sequence)."""
    planned = src.planned_timestamps()
    matched = require_common_timestamps(src.ground_truth, planned, t_max_diff, src.ground_truth_source)
    if matched >= MIN_MATCHED_SHARE * len(planned):
        return
    f = src.frames
    cause = (f"the frame rate is assumed ({f.assumed_fps:g} fps): give the recording's --fps"
             if f.assumed_fps is not None else
             "is the ground truth of another rate, a stride or another part of the sequence?")
    log.warning("only %d of %d frames have a ground-truth pose within %g s (timestamps: %s): %s; the "
                "evaluation covers those frames only", matched, len(planned), t_max_diff, src.clock, cause)


def _first_two_frames(src: RunInput) -> tuple[list[Frame], Iterator[Frame]]:
    """The first two decodable frames of ``src`` (one frame has no motion to estimate) and the iterator
    that goes on after them; the first frame's size checks the intrinsics."""
    frames = iter(src.frames)
    head = [frame for _, frame in zip(range(2), frames)]  # a video with no decodable frame raises here
    if len(head) < 2:
        raise InputError(f"fewer than two frames of {src.source} decode ({len(head)} of {len(src.frames) or '?'}, "
                         f"{src.frames.skipped} skipped as corrupt): no motion to estimate")
    height, width = head[0].image.shape[:2]
    check_intrinsics(src.intrinsics, width, height)
    return head, frames


def _model_spec(model: Path | None) -> ModelSpec:
    """The model directory, checked (graphs present, sha256 as listed)."""
    bundled = model_dirs.DEFAULT_MODEL_DIR  # read at call time: an install may lack the assets
    if model is None and not bundled.is_dir():
        raise ModelError(f"no --model given and the bundled default model is not installed ({bundled}): "
                         "pass --model DIR (a folder made by mvo-export)")
    return load_model_dir(model)
