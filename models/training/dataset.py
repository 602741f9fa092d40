"""The training samples: pairs of frames with flow, intrinsics layer and motion target, at the input size.

Per sample (sequence s, pair j): frames j and j + 1 prepared as the runtime does (``frames``), the flow
(stored .npy resampled with the frames, or cached DIS at the input size, or DIS computed after the
augmentation), the official augmentation (``augment``) and the intrinsics layer of the final crop.
The random draws of sample ``index`` in ``epoch`` come from ``numpy`` seeded by (seed, epoch, index):
independent of worker processes and of the order samples are drawn in.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from torch import Tensor
from torch.utils.data import Dataset

from mvoformer.models.training.augment import augment_pair
from mvoformer.models.training.config import AugmentConfig, TrainingFlow
from mvoformer.models.training.frames import fit_flow, fit_intrinsics, fit_transform, grey, read_frame
from mvoformer.models.training.layout import DatasetIndex, TrainingDataError
from mvoformer.runtime.dis_flow import DISFlow, DISParams
from mvoformer.runtime.camera import Intrinsics
from mvoformer.runtime.preprocess import intrinsics_layer


def sample_rng(seed: int, epoch: int, index: int) -> np.random.Generator:
    return np.random.default_rng([seed, epoch, index])


class PairDataset(Dataset):
    """dataset[i] -> dict of tensors for the i-th item of ``index.items()``:

    ``img1``, ``img2`` (3, H, W) float32 RGB [0, 255]; ``flow`` (2, H, W) float32 pixels, t-1 -> t;
    ``intrinsics`` (2, H, W) float32 (the official intrinsics layer); ``target`` (6,) float64 (the loss
    target); ``motion`` (6,) float32 (the ground-truth motion, NED camera frame). (H, W) = input_size.
    ``set_epoch`` selects the augmentation draws; call it before each epoch's DataLoader iterator.
    """

    def __init__(self, index: DatasetIndex, input_size: tuple[int, int], flow: TrainingFlow,
                 augment: AugmentConfig, seed: int, dis: DISParams = DISParams(),
                 dis_flows: Sequence[Sequence[Path]] | None = None) -> None:
        self.index, self.items = index, index.items()
        self.input_size = tuple(input_size)
        self.flow, self.augment, self.seed, self.epoch = TrainingFlow(flow), augment, seed, 0
        self.dis_params = dis
        self._dis: DISFlow | None = None  # built lazily: cv2 objects do not pickle into workers
        if self.flow is TrainingFlow.DIS and (dis_flows is None or len(dis_flows) != len(index.sequences)):
            raise ValueError("PairDataset: flow = 'dis' needs the cached flow files of every sequence")
        self.dis_flows = dis_flows
        self.fits = [fit_transform(s.size, self.input_size) for s in index.sequences]

    def __len__(self) -> int:
        return len(self.items)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __getitem__(self, i: int) -> dict[str, Tensor]:
        s, j = self.items[i]
        seq, fit = self.index.sequences[s], self.fits[s]
        img1, img2 = read_frame(seq.images[j], fit), read_frame(seq.images[j + 1], fit)  # (H, W, 3)
        flow = self._stored_flow(s, j)  # (H, W, 2) or None
        k = fit_intrinsics(seq.intrinsics, fit)
        t1, t2 = _chw(img1), _chw(img2)
        tf = None if flow is None else _chw(flow)
        if self.augment.enabled:
            rng = sample_rng(self.seed, self.epoch, i)
            t1, t2, tf, k = augment_pair(t1, t2, tf, k, self.augment, rng, self.input_size)
        if tf is None:  # DIS on the frames exactly as the network gets them
            tf = torch.from_numpy(self.dis_flow(_hwc(t1), _hwc(t2)))
        h, w = self.input_size
        layer = torch.from_numpy(intrinsics_layer(h, w, Intrinsics(*k)))  # (2, H, W)
        return {"img1": t1.contiguous(), "img2": t2.contiguous(), "flow": tf.contiguous(), "intrinsics": layer,
                "target": torch.from_numpy(seq.targets[j].copy()), "motion": torch.from_numpy(seq.motions[j].copy())}

    def dis_flow(self, frame1: np.ndarray, frame2: np.ndarray) -> np.ndarray:
        """(H, W, 3) RGB float frames -> (2, H, W) float32 DIS flow."""
        if self._dis is None:
            self._dis = DISFlow(self.dis_params)
        return self._dis(grey(frame1), grey(frame2))[0]

    def _stored_flow(self, s: int, j: int) -> np.ndarray | None:
        if self.flow is TrainingFlow.DIS_ONLINE:
            return None
        if self.flow is TrainingFlow.DIS:
            path = self.dis_flows[s][j]
            flow = np.load(path)
            if flow.shape != (*self.input_size, 2):
                raise TrainingDataError(f"{path}: cached DIS flow is {flow.shape}, not {(*self.input_size, 2)}")
            return flow
        return fit_flow(np.load(self.index.sequences[s].flows[j]), self.fits[s])

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_dis"] = None
        return state


def _chw(array: np.ndarray) -> Tensor:
    return torch.from_numpy(np.ascontiguousarray(array.transpose(2, 0, 1)))  # (C, H, W)


def _hwc(tensor: Tensor) -> np.ndarray:
    return tensor.permute(1, 2, 0).numpy()  # (H, W, C)
