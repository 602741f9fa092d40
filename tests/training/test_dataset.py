"""Samples at the input size as the runtime prepares frames; DIS flow computed by the runtime's function."""

from __future__ import annotations

import os

import cv2
import numpy as np
import torch

from mvoformer.models.training import dis_cache
from mvoformer.models.training.config import AugmentConfig, DataConfig, DatasetSpec, TrainingFlow
from mvoformer.models.training.dataset import PairDataset
from mvoformer.models.training.frames import fit_transform, read_frame
from mvoformer.models.training.layout import index_datasets
from mvoformer.runtime.dis_flow import DISFlow, DISParams, grey_u8
from mvoformer.runtime.frames import FrameSource
from mvoformer.runtime.camera import Intrinsics
from mvoformer.runtime.preprocess import Preprocessor

INPUT = (32, 48)  # the toy's 48 x 64 frames are scaled by 0.75 to 36 x 48, then centre-cropped
OFF = AugmentConfig(enabled=False)


def make(toy, flow=TrainingFlow.STORED, augment=OFF, tmp=None, params=DISParams(preset="fast")):
    index = index_datasets(DataConfig(datasets=(DatasetSpec(path=str(toy)),), flow=flow))
    flows = dis_cache.precompute(index, params, INPUT, tmp, log=lambda _: None) if flow is TrainingFlow.DIS else None
    return index, PairDataset(index, INPUT, flow, augment, seed=1, dis=params, dis_flows=flows)


def decoded(*paths):
    """The frames as the runtime decodes them (mvo-run on an image folder)."""
    return [frame.image for frame in FrameSource.from_paths(list(paths), [0.0] * len(paths))]


def runtime_frames(seq, j):
    pre = Preprocessor(seq.size, INPUT, Intrinsics(*seq.intrinsics))
    a, b = decoded(seq.images[j], seq.images[j + 1])
    return pre, pre(a), pre(b)


def test_every_kind_of_frame_is_read_as_the_runtime_reads_it(tmp_path):
    rng = np.random.default_rng(0)
    kinds = {"rgb8": rng.integers(0, 256, (48, 64, 3)), "grey8": rng.integers(0, 256, (48, 64)),
             "rgba8": rng.integers(0, 256, (48, 64, 4)), "rgb16": rng.integers(0, 65536, (48, 64, 3))}
    pre = Preprocessor((48, 64), INPUT, Intrinsics(40.0, 40.0, 32.0, 24.0))
    for name, pixels in kinds.items():
        path = tmp_path / f"{name}.png"
        cv2.imwrite(str(path), pixels.astype(np.uint16 if name.endswith("16") else np.uint8))
        expected = pre(decoded(path)[0])[0].transpose(1, 2, 0)  # (32, 48, 3)
        np.testing.assert_array_equal(read_frame(path, fit_transform((48, 64), INPUT)), expected, err_msg=name)


def test_sample_without_augmentation_is_what_the_runtime_feeds(toy):
    index, ds = make(toy)
    sample = ds[7]  # sequence 1, pair 2
    seq = index.sequences[1]
    pre, a, b = runtime_frames(seq, 2)
    assert torch.equal(sample["img1"], torch.from_numpy(a[0])) and torch.equal(sample["img2"], torch.from_numpy(b[0]))
    assert torch.allclose(sample["intrinsics"], torch.from_numpy(pre.layer[0]), atol=1e-6)
    assert sample["flow"].shape == (2, *INPUT) and sample["flow"].dtype == torch.float32
    stored = np.load(seq.flows[2])  # (48, 64, 2): resampled like the frames, values times the scale 0.75
    assert torch.allclose(sample["flow"], torch.from_numpy(pre.crop.apply(stored) * 0.75).permute(2, 0, 1))
    assert torch.equal(sample["target"], torch.from_numpy(seq.targets[2]))
    assert sample["target"].dtype == torch.float64 and sample["motion"].dtype == torch.float32


def test_dis_cache_is_the_runtime_dis_and_is_reused(toy, tmp_path):
    params = DISParams(preset="fast")
    index, ds = make(toy, TrainingFlow.DIS, tmp=tmp_path / "cache", params=params)
    seq = index.sequences[0]
    _, a, b = runtime_frames(seq, 3)
    expected = DISFlow(params)(grey_u8(a), grey_u8(b))[0]
    assert torch.equal(ds[3]["flow"], torch.from_numpy(expected))
    folder = dis_cache.cache_folder(tmp_path / "cache", params, INPUT)
    assert folder.name == "dis-fast-fsx-vix-32x48"
    files = sorted(folder.rglob("*.npy"))
    assert len(files) == index.pairs
    stamps = [f.stat().st_mtime_ns for f in files]
    messages = []
    dis_cache.precompute(index, params, INPUT, tmp_path / "cache", log=messages.append)
    assert messages == [] and [f.stat().st_mtime_ns for f in files] == stamps
    other = dis_cache.cache_folder(tmp_path / "cache", DISParams(preset="medium"), INPUT)
    assert other != folder
    frame = seq.images[2]  # a regenerated frame makes its sequence stale
    os.utime(frame, ns=(frame.stat().st_atime_ns, frame.stat().st_mtime_ns + 10**9))
    dis_cache.precompute(index, params, INPUT, tmp_path / "cache", log=messages.append)
    assert len(messages) == 2 and "0000_toy: 5 pairs" in messages[1]
    # DIS after an (empty) augmentation, on the frames the network sees, is the same flow.
    _, online = make(toy, TrainingFlow.DIS_ONLINE, params=params)
    assert torch.equal(online[3]["flow"], ds[3]["flow"])


def test_augmented_samples_depend_on_seed_epoch_and_index_only(toy):
    _, ds = make(toy, augment=AugmentConfig())
    first = ds[4]
    ds[0], ds[9]  # other draws in between change nothing
    again = ds[4]
    assert all(torch.equal(first[k], again[k]) for k in first)
    ds.set_epoch(1)
    assert not torch.equal(ds[4]["img1"], first["img1"])
    ds.set_epoch(0)
    assert torch.equal(ds[4]["flow"], first["flow"])
    assert np.isfinite(first["intrinsics"].numpy()).all()
