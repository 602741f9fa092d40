"""Readers for public dataset layouts: KITTI, TUM RGB-D, TartanAir, EuRoC."""

from __future__ import annotations

from pathlib import Path

from mvoformer.runtime.datasets.euroc import read_euroc_sequence
from mvoformer.runtime.datasets.kitti import read_kitti_sequence
from mvoformer.runtime.datasets.sequence import DatasetError, DatasetKind, DatasetSequence
from mvoformer.runtime.datasets.tartanair import read_tartanair_sequence
from mvoformer.runtime.datasets.tum import read_tum_sequence

__all__ = ["DatasetError", "DatasetKind", "DatasetSequence", "detect_kind", "read_dataset"]


def detect_kind(path: str | Path) -> DatasetKind:
    """Tell the layout from the files present."""
    root = Path(path)
    if not root.is_dir():
        raise DatasetError(f"{root}: not a folder")
    if (root / "mav0").is_dir() or root.name == "mav0":
        return DatasetKind.EUROC
    if (root / "rgb.txt").exists():
        return DatasetKind.TUM
    if (root / "image_left").is_dir():
        return DatasetKind.TARTANAIR
    if (root / "image_2").is_dir() or (root / "image_0").is_dir():
        return DatasetKind.KITTI
    raise DatasetError(f"{root}: not a known layout (KITTI image_2/, TUM rgb.txt, TartanAir image_left/, "
                       "EuRoC mav0/); name the dataset kind")


def read_dataset(path: str | Path, kind: str | DatasetKind | None = None, gt: str | Path | None = None,
                 **options) -> DatasetSequence:
    """Read a sequence folder; ``kind=None`` detects the layout; ``gt`` overrides the ground-truth file.

    options: ``camera='fr1'|'fr2'|'fr3'`` for TUM RGB-D.
    """
    root = Path(path)
    if not root.exists():
        raise DatasetError(f"{root}: missing (dataset folder)")
    try:
        kind = detect_kind(root) if kind is None else DatasetKind(kind)
    except ValueError as e:
        if isinstance(e, DatasetError):
            raise
        names = ", ".join(k.value for k in DatasetKind)
        raise DatasetError(f"unknown dataset kind '{kind}' (one of {names})") from None
    gt_path = Path(gt) if gt is not None else None
    if kind is DatasetKind.KITTI:
        return read_kitti_sequence(root, gt_path)
    if kind is DatasetKind.TUM:
        return read_tum_sequence(root, gt_path, options.get("camera"))
    if kind is DatasetKind.TARTANAIR:
        return read_tartanair_sequence(root, gt_path)
    return read_euroc_sequence(root, gt_path)
