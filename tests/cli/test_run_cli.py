"""mvo-run: every option on a short synthetic clip with a tiny exported model (flow_only + DIS)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import cv2
import numpy as np
import pytest

from mvoformer.cli.eval import app as eval_app
from mvoformer.runtime import geometry as G
from mvoformer.runtime.evaluation.figures import matplotlib_available
from mvoformer.runtime.run.outputs import read_motions
from mvoformer.runtime.trajectory import read_kitti, read_tartanair, read_tum

FPS = 10.0
FRAMES = 12


def ok(result):
    assert result.exit_code == 0, (result.stdout, result.stderr)
    assert "Traceback" not in result.output
    return result


def render(out, frames=FRAMES, size=(120, 160), video=True):
    from mvoformer.models.synthetic.clip import render_clip

    record = render_clip(out, seed=3, n_frames=frames, size=size, fps=FPS, video=video)
    return out / record["media"], ",".join(f"{v:.10g}" for v in record["intrinsics"])


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """(video path, intrinsics text, ground-truth TUM path, folder of the video's decoded frames as PNGs)."""
    out = tmp_path_factory.mktemp("clip")
    video, k = render(out)
    frames = out / "decoded"
    frames.mkdir()
    cap = cv2.VideoCapture(str(video))
    for i in range(FRAMES):
        ok_, image = cap.read()
        assert ok_
        cv2.imwrite(str(frames / f"{i:06d}.png"), image)
    cap.release()
    return video, k, out / "groundtruth_tum.txt", frames


def data_lines(path):
    return [line for line in path.read_text().splitlines() if not line.startswith("#")]


def steps(poses):
    return np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)


def test_help_lists_every_option(mvo_run):
    result = ok(mvo_run("--help"))
    for option in ("--intrinsics", "--model", "--dataset", "--distortion", "--stride", "--start", "--max-frames",
                   "--fps", "--output", "--format", "--motions", "--plot", "--device", "--threads", "--gt", "--scale",
                   "--t-max-diff", "--resize", "--backend", "--track-view"):
        assert option in result.stdout


def test_import_loads_no_torch():
    code = "import sys, mvoformer.cli.run; print(sorted(m for m in sys.modules if m.split('.')[0] == 'torch'))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_video_run(clip, model, tmp_path, mvo_run):
    video, k, _, _ = clip
    out, motions = tmp_path / "t.txt", tmp_path / "m.txt"
    result = ok(mvo_run(video, "--intrinsics", k, "--model", model, "-o", out, "--motions", motions,
                        "--backend", "none"))
    lines = out.read_text().splitlines()
    header = [line for line in lines if line.startswith("#")]
    assert header[0].startswith("# mvo-run (mvoformer ")
    assert header[1] == (f"# input: {video} (video, 160x120 frames, start 0, stride 1); "
                         "timestamps: video container presentation time")
    assert header[2] == f"# model: {model} (flow_only, dis flow, input 160x128)"
    fx, fy, cx, cy = k.split(",")
    assert header[3] == (f"# intrinsics: fx {fx} fy {fy} cx {cx} cy {cy} (pixels of the input frames); "
                         "distortion: none; resize: cover")
    assert header[4].startswith("# scale: network: ")
    assert header[5].startswith("# backend: none: the motion source's motions chained as they are")
    assert header[6] == "# poses: camera-to-world, first pose identity, camera convention (x right, y down, z forward)"
    assert header[-1] == "# convention: camera"
    traj = read_tum(out)
    assert traj.convention == "camera" and len(traj) == FRAMES
    np.testing.assert_allclose(traj.timestamps, np.arange(FRAMES) / FPS, atol=1e-9)  # real (container) times
    np.testing.assert_array_equal(traj.poses[0], np.eye(4))
    m = read_motions(motions)
    assert m.shape == (FRAMES - 1, 6) and np.all(np.linalg.norm(m[:, :3], axis=1) > 0)
    # the poses are the motions chained (NED, P_t = P_t-1 M_t) and turned into the camera convention
    chained = G.ned_to_camera(G.compose_motions(m))
    np.testing.assert_allclose(traj.poses, chained, atol=1e-6)
    assert "tx ty tz rx ry rz" in motions.read_text() and "NED camera frame" in motions.read_text()
    s = result.stdout
    assert f"frames:        {FRAMES} tracked, {FRAMES - 1} motions, 0 corrupt frames skipped" in s
    assert "FPS overall" in s and "providers:     CPUExecutionProvider" in s
    table = {line.split()[0]: line.split() for line in s.splitlines() if line[:10].strip() in
             ("preprocess", "dis_flow", "decoder")}
    assert table["preprocess"][1] == str(FRAMES) and table["dis_flow"][1] == table["decoder"][1] == str(FRAMES - 1)
    assert f"trajectory:    {out} ({FRAMES} poses)" in s and f"motions:       {motions} ({FRAMES - 1} lines)" in s
    assert result.stderr == ""  # no progress line in a short run off a terminal, no warning


def test_folder_and_glob_give_the_video_poses(clip, model, tmp_path, mvo_run):
    video, k, _, frames = clip
    ok(mvo_run(video, "--intrinsics", k, "--model", model, "-o", tmp_path / "v.txt", "--motions", tmp_path / "vm.txt"))
    ok(mvo_run(frames, "--intrinsics", k, "--model", model, "-o", tmp_path / "f.txt", "--fps", FPS,
              "--motions", tmp_path / "fm.txt"))
    ok(mvo_run(str(frames / "*.png"), "--intrinsics", k, "--model", model, "-o", tmp_path / "g.txt", "--fps", FPS))
    assert data_lines(tmp_path / "v.txt") == data_lines(tmp_path / "f.txt") == data_lines(tmp_path / "g.txt")
    assert data_lines(tmp_path / "vm.txt") == data_lines(tmp_path / "fm.txt")
    assert "(images, 160x120 frames" in (tmp_path / "f.txt").read_text()


def test_default_output_is_the_input_name_in_the_current_folder(clip, model, tmp_path, monkeypatch, mvo_run):
    video, k, _, frames = clip
    monkeypatch.chdir(tmp_path)
    result = ok(mvo_run(video, "--intrinsics", k, "--model", model))
    assert (tmp_path / "clip_traj.txt").is_file() and "trajectory:    clip_traj.txt" in result.stdout
    ok(mvo_run(frames, "--intrinsics", k, "--model", model, "--fps", FPS))
    assert len(read_tum(tmp_path / "decoded_traj.txt")) == FRAMES


def test_start_stride_max_frames_and_fps(clip, model, tmp_path, mvo_run):
    video, k, _, _ = clip
    ok(mvo_run(video, "--intrinsics", k, "--model", model, "-o", tmp_path / "a.txt", "--start", 1, "--stride", 2,
              "--max-frames", 4))
    traj = read_tum(tmp_path / "a.txt")
    np.testing.assert_allclose(traj.timestamps, [0.1, 0.3, 0.5, 0.7], atol=1e-9)
    assert "start 1, stride 2" in (tmp_path / "a.txt").read_text()
    ok(mvo_run(video, "--intrinsics", k, "--model", model, "-o", tmp_path / "b.txt", "--fps", 4))
    traj = read_tum(tmp_path / "b.txt")
    np.testing.assert_allclose(traj.timestamps, np.arange(FRAMES) / 4.0, atol=1e-9)
    assert "timestamps: video frame index / 4 fps (--fps)" in (tmp_path / "b.txt").read_text()


def test_formats_hold_the_same_poses(clip, model, tmp_path, mvo_run):
    video, k, _, _ = clip
    for fmt in ("tum", "kitti", "tartanair"):
        ok(mvo_run(video, "--intrinsics", k, "--model", model, "-o", tmp_path / f"{fmt}.txt", "--format", fmt))
    tum = read_tum(tmp_path / "tum.txt")
    kitti = read_kitti(tmp_path / "kitti.txt")
    assert not (tmp_path / "kitti.txt").read_text().startswith("#")  # KITTI files have no comment syntax
    assert all(len(line.split()) == 12 for line in data_lines(tmp_path / "kitti.txt"))
    np.testing.assert_allclose(kitti.poses, tum.poses, atol=1e-7)
    tartan = read_tartanair(tmp_path / "tartanair.txt")
    assert "# convention: ned" in (tmp_path / "tartanair.txt").read_text()
    assert "ned convention (x forward, y right, z down)" in (tmp_path / "tartanair.txt").read_text()
    np.testing.assert_allclose(tartan.poses, G.camera_to_ned(tum.poses), atol=1e-7)


def test_scale_unit_and_gt(clip, model, tmp_path, mvo_run):
    video, k, gt, _ = clip
    ok(mvo_run(video, "--intrinsics", k, "--model", model, "-o", tmp_path / "n.txt", "--motions", tmp_path / "n_m.txt"))
    ok(mvo_run(video, "--intrinsics", k, "--model", model, "-o", tmp_path / "u.txt", "--scale", "unit"))
    np.testing.assert_allclose(steps(read_tum(tmp_path / "u.txt").poses), 1.0, atol=1e-7)
    result = ok(mvo_run(video, "--intrinsics", k, "--model", model, "-o", tmp_path / "g.txt", "--scale", "gt",
                       "--gt", gt, "--motions", tmp_path / "g_m.txt"))
    est = read_tum(tmp_path / "g.txt")
    np.testing.assert_allclose(steps(est.poses), steps(read_tum(gt).poses), atol=1e-7)
    # the scale mode changes step lengths only: rotations and raw motions are those of the network run
    net = read_tum(tmp_path / "n.txt")
    np.testing.assert_allclose(est.poses[:, :3, :3], net.poses[:, :3, :3], atol=1e-7)
    assert data_lines(tmp_path / "g_m.txt") == data_lines(tmp_path / "n_m.txt")
    assert f"# scale: gt: every step rescaled to the ground-truth motion norm of its frame pair (TartanVO " \
           f"protocol), from {gt}" in (tmp_path / "g.txt").read_text()
    assert "ATE (m)" in result.stdout and result.stdout.count("ATE") == 1  # the table alone: the ATE once


def test_evaluation_equals_mvo_eval_and_plot(clip, model, tmp_path, mvo_run, runner):
    video, k, gt, _ = clip
    out, png = tmp_path / "t.txt", tmp_path / "p.png"
    result = ok(mvo_run(video, "--intrinsics", k, "--model", model, "-o", out, "--gt", gt, "--plot", png))
    row = next(line for line in result.stdout.splitlines() if line.startswith("ATE (m)"))
    reference = ok(runner.invoke(eval_app, [str(gt), str(out)]))
    assert row == next(line for line in reference.stdout.splitlines() if line.startswith("ATE (m)"))
    assert f"matched:       {FRAMES} pose pairs" in result.stdout and f"ground truth:  {gt}" in result.stdout
    assert f"plot:          {png}" in result.stdout
    page = (1045, 1430, 3) if matplotlib_available() else (800, 900, 3)  # evo's page, or OpenCV's fallback
    image = cv2.imread(str(png))
    assert image.shape == page and (image < 128).any()
    alone = tmp_path / "alone.png"  # a new file: the one above cannot pass for it
    result = ok(mvo_run(video, "--intrinsics", k, "--model", model, "-o", out, "--plot", alone, "--max-frames", 5))
    assert f"plot:          {alone}" in result.stdout and "ATE" not in result.stdout
    assert cv2.imread(str(alone)).shape == page  # without GT: the estimate alone, on the same page


def test_resize_distortion_threads_device(tmp_path, model, mvo_run):
    video, k = render(tmp_path / "big", frames=5, size=(240, 320))
    runs = {"cover": [], "official": ["--resize", "official"], "dist": ["--distortion", "0.05,-0.01,0,0"],
            "threads": ["--threads", "1", "--device", "cpu"]}
    for name, extra in runs.items():
        ok(mvo_run(video, "--intrinsics", k, "--model", model, "-o", tmp_path / f"{name}.txt",
                  "--motions", tmp_path / f"{name}_m.txt", *extra))
    motions = {name: read_motions(tmp_path / f"{name}_m.txt") for name in runs}
    assert not np.allclose(motions["official"], motions["cover"], atol=1e-6)  # a 320x240 crop vs a 0.53x downscale
    assert not np.allclose(motions["dist"], motions["cover"], atol=1e-6)
    np.testing.assert_allclose(motions["threads"], motions["cover"], atol=1e-5)
    assert "resize: official" in (tmp_path / "official.txt").read_text()
    assert "distortion: 0.05,-0.01,0,0;" in (tmp_path / "dist.txt").read_text()
    result = ok(mvo_run(video, "--intrinsics", k, "--model", model, "-o", tmp_path / "x.txt", "--device", "cuda"))
    import onnxruntime as ort

    if "CUDAExecutionProvider" not in ort.get_available_providers():
        warnings = [line for line in result.stderr.splitlines() if line.startswith("warning: device 'cuda'")]
        assert len(warnings) == 1  # one line, not one per graph session
        assert "providers:     CPUExecutionProvider" in result.stdout


def kitti_folder(root, frames, k, gt):
    """A KITTI odometry sequence folder made of the clip's frames and ground truth."""
    (root / "image_2").mkdir(parents=True)
    for i, png in enumerate(sorted(frames.glob("*.png"))):
        (root / "image_2" / f"{i:06d}.png").write_bytes(png.read_bytes())
    fx, fy, cx, cy = (float(v) for v in k.split(","))
    p = f"{fx} 0 {cx} 0 0 {fy} {cy} 0 0 0 1 0"
    (root / "calib.txt").write_text("".join(f"P{i}: {p}\n" for i in range(4)))
    traj = read_tum(gt)
    (root / "times.txt").write_text("".join(f"{t:.6e}\n" for t in traj.timestamps))
    (root / "poses.txt").write_text("".join(" ".join(f"{v:.12e}" for v in pose[:3].reshape(-1)) + "\n"
                                            for pose in traj.poses))
    return root


def test_dataset_folder(clip, model, tmp_path, mvo_run):
    _, k, gt, frames = clip
    seq = kitti_folder(tmp_path / "05", frames, k, gt)
    result = ok(mvo_run(seq, "--dataset", "kitti", "--model", model, "-o", tmp_path / "t.txt", "--scale", "gt"))
    est = read_tum(tmp_path / "t.txt")
    np.testing.assert_allclose(steps(est.poses), steps(read_tum(gt).poses), atol=1e-7)
    text = (tmp_path / "t.txt").read_text()
    assert "(kitti, 160x120 frames" in text and "timestamps: the kitti dataset's timestamps" in text
    assert f"intrinsics: fx {k.split(',')[0]} " in text
    assert f"ground truth:  kitti dataset {seq}" in result.stdout
    # the folder's frames are the decoded video's: the same poses as the plain folder run
    ok(mvo_run(frames, "--intrinsics", k, "--model", model, "-o", tmp_path / "f.txt", "--fps", FPS,
              "--scale", "gt", "--gt", gt))
    assert data_lines(tmp_path / "t.txt") == data_lines(tmp_path / "f.txt")
    # the official layout keeps poses outside the sequence folder: --gt names the file
    poses = (seq / "poses.txt").rename(tmp_path / "05.txt")
    result = mvo_run(seq, "--dataset", "kitti", "--model", model, "--scale", "gt")
    assert result.exit_code == 2 and "--scale gt needs ground truth" in result.stderr
    ok(mvo_run(seq, "--dataset", "kitti", "--model", model, "-o", tmp_path / "g.txt", "--scale", "gt", "--gt", poses))
    assert data_lines(tmp_path / "g.txt") == data_lines(tmp_path / "t.txt")


def test_real_kitti_clip(shared_data, model, tmp_path, mvo_run):
    result = ok(mvo_run(shared_data / "kitti_seq1", "--dataset", "kitti", "--model", model, "-o", tmp_path / "k.txt",
                       "--scale", "gt", "--max-frames", 20, "--format", "kitti"))
    assert len(read_kitti(tmp_path / "k.txt")) == 20 and "matched:       20 pose pairs" in result.stdout


def test_real_euroc_clip_with_distortion(shared_data, model, tmp_path, mvo_run):
    root = shared_data / "euroc_v101_micro"
    result = ok(mvo_run(root, "--dataset", "euroc", "--model", model, "-o", tmp_path / "e.txt", "--stride", 3))
    traj = read_tum(tmp_path / "e.txt")
    assert len(traj) == 32 and traj.timestamps[0] == pytest.approx(1403715273.262143, abs=1e-6)  # ns names -> s
    assert "distortion: -0.28340811,0.07395907," in (tmp_path / "e.txt").read_text()
    assert "matched:       32 pose pairs" in result.stdout and "ground truth:  euroc dataset" in result.stdout


def test_t_max_diff(clip, model, tmp_path, mvo_run):
    video, k, gt, _ = clip
    late = tmp_path / "late.txt"  # the ground truth 20 ms late: beyond the default 10 ms
    late.write_text("".join(f"{float(r.split()[0]) + 0.02:.6f} {' '.join(r.split()[1:])}\n" for r in data_lines(gt)))
    result = mvo_run(video, "--intrinsics", k, "--model", model, "-o", tmp_path / "t.txt", "--gt", late)
    assert result.exit_code == 2 and "no common timestamps within 0.01 s" in result.stderr
    result = ok(mvo_run(video, "--intrinsics", k, "--model", model, "-o", tmp_path / "t.txt", "--gt", late,
                       "--t-max-diff", 0.03, "--scale", "gt"))
    assert f"{FRAMES} pose pairs (by timestamp, max diff 0.03 s)" in result.stdout
    np.testing.assert_allclose(steps(read_tum(tmp_path / "t.txt").poses), steps(read_tum(gt).poses), atol=1e-7)


def test_corrupt_frame_is_skipped_and_counted(clip, model, tmp_path, mvo_run):
    _, k, _, frames = clip
    folder = tmp_path / "frames"
    folder.mkdir()
    for png in sorted(frames.glob("*.png")):
        (folder / png.name).write_bytes(png.read_bytes())
    (folder / "000004.png").write_bytes(b"\x89PNG broken")
    result = ok(mvo_run(folder, "--intrinsics", k, "--model", model, "-o", tmp_path / "t.txt", "--fps", FPS))
    assert f"frames:        {FRAMES - 1} tracked, {FRAMES - 2} motions, 1 corrupt frame skipped" in result.stdout
    bad = folder / "000004.png"
    assert result.stderr.splitlines() == [f"warning: skipping {bad}: the file does not decode as an image"]
    stamps = read_tum(tmp_path / "t.txt").timestamps
    np.testing.assert_allclose(stamps, [i / FPS for i in range(FRAMES) if i != 4], atol=1e-9)


def mjpg_with_corrupt_frame(path, bad):
    """An MJPG .avi of textured frames whose frame ``bad`` has its JPEG data zeroed (it fails to decode)."""
    rng = np.random.default_rng(0)
    base = cv2.resize(rng.integers(0, 255, (30, 40, 3), dtype=np.uint8), (200, 150), interpolation=cv2.INTER_CUBIC)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (160, 120))
    for i in range(8):
        writer.write(np.ascontiguousarray(base[10 + i:130 + i, 20 + 2 * i:180 + 2 * i]))
    writer.release()
    data = bytearray(path.read_bytes())
    soi = [i for i in range(len(data) - 1) if data[i] == 0xFF and data[i + 1] == 0xD8]
    data[soi[bad]:soi[bad + 1] - 8] = bytes(soi[bad + 1] - 8 - soi[bad])
    path.write_bytes(bytes(data))
    return path


def test_corrupt_video_frame_is_skipped(model, tmp_path, mvo_run):
    video = mjpg_with_corrupt_frame(tmp_path / "v.avi", bad=3)
    result = ok(mvo_run(video, "--intrinsics", "100,100,80,60", "--model", model, "-o", tmp_path / "t.txt"))
    assert "frames:        7 tracked, 6 motions, 1 corrupt frame skipped" in result.stdout
    assert f"warning: skipping frame 3 of {video}: it does not decode" in result.stderr
    np.testing.assert_allclose(read_tum(tmp_path / "t.txt").timestamps, [0, .1, .2, .4, .5, .6, .7], atol=1e-9)


def test_interrupt_keeps_every_pose(clip, model, tmp_path, monkeypatch, mvo_run):
    """A KeyboardInterrupt inside the loop (a second Ctrl-C) and a first SIGINT (finish the frame, stop)."""
    from mvoformer.runtime.odometry import Odometry

    video, k, _, _ = clip
    track = Odometry.track
    calls = {"n": 0}

    def interrupted_track(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 5 and calls["mode"] == "raise":
            raise KeyboardInterrupt
        pose = track(self, *args, **kwargs)
        if calls["n"] == 5 and calls["mode"] == "signal":
            os.kill(os.getpid(), signal.SIGINT)
        return pose

    monkeypatch.setattr(Odometry, "track", interrupted_track)
    for mode, poses in (("raise", 4), ("signal", 5)):
        calls.update(n=0, mode=mode)
        out, motions = tmp_path / f"{mode}.txt", tmp_path / f"{mode}_m.txt"
        result = mvo_run(video, "--intrinsics", k, "--model", model, "-o", out, "--motions", motions)
        assert result.exit_code == 130, (result.stdout, result.stderr)
        assert f"frames:        {poses} tracked, {poses - 1} motions, 0 corrupt frames skipped (interrupted)" \
               in result.stdout
        assert "interrupted: every pose computed so far" in result.stderr and "Traceback" not in result.output
        assert len(read_tum(out)) == poses and len(read_motions(motions)) == poses - 1
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the handler is put back


def test_sigint_to_a_running_process(model, tmp_path):
    """A real Ctrl-C: the process exits 130 with a valid file holding every pose written so far."""
    import time

    video = tmp_path / "long.avi"
    rng = np.random.default_rng(1)
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (160, 120))
    base = cv2.resize(rng.integers(0, 255, (60, 80, 3), dtype=np.uint8), (1400, 200), interpolation=cv2.INTER_CUBIC)
    for i in range(1200):
        writer.write(np.ascontiguousarray(base[40:160, i:i + 160]))
    writer.release()
    out = tmp_path / "t.txt"
    code = "from mvoformer.cli.run import main; main()"
    proc = subprocess.Popen([sys.executable, "-c", code, str(video), "--intrinsics", "100,100,80,60", "--model",
                             str(model), "-o", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if out.exists() and len(data_lines(out)) >= 10:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    if proc.returncode == 0:
        pytest.skip("the run finished before the signal arrived")
    assert proc.returncode == 130, stderr
    # the output is absent only where the run had not opened it within the 60 s above
    assert out.exists(), f"no output within 60 s of the start; stdout: {stdout[-300:]!r} stderr: {stderr[-300:]!r}"
    traj = read_tum(out)
    assert 10 <= len(traj) < 1200 and f"frames:        {len(traj)} tracked" in stdout
    assert "Traceback" not in stderr
