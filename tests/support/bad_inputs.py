"""Scaffolding of the commands' bad-input tests: small textured frames, videos and folders, the one-line error
check, and a snapshot of a folder's files (to assert that a refused command changed nothing)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def assert_error(result, *fragments):
    """Exit 2, no traceback, and the last stderr line the only ``error:`` line, holding every fragment."""
    assert result.exit_code == 2, (result.stdout, result.stderr)
    assert "Traceback" not in result.output
    lines = result.stderr.strip().splitlines()
    errors = [line for line in lines if line.startswith("error: ")]
    assert errors == [lines[-1]], result.stderr
    for fragment in fragments:
        assert fragment in lines[-1], lines[-1]
    return result


def textured(i: int, size: tuple[int, int] = (120, 160)) -> np.ndarray:
    """Frame ``i`` of a pan over one smooth random texture, (h, w, 3) uint8."""
    rng = np.random.default_rng(0)
    base = cv2.resize(rng.integers(0, 255, (40, 60, 3), dtype=np.uint8), (260, 200), interpolation=cv2.INTER_CUBIC)
    return np.ascontiguousarray(base[20 + i:20 + i + size[0], 30 + 2 * i:30 + 2 * i + size[1]])


def mjpg_video(path: Path, n: int) -> Path:
    """An MJPG .avi of ``n`` textured 160x120 frames at 10 fps."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (160, 120))
    for i in range(n):
        writer.write(textured(i))
    writer.release()
    return path


def image_folder(folder: Path, n: int = 6, size: tuple[int, int] = (120, 160)) -> Path:
    """``n`` textured frames named 000000.png, ... (names that count frames: index / fps timestamps)."""
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        cv2.imwrite(str(folder / f"{i:06d}.png"), textured(i, size))
    return folder


def snapshot(folder: Path) -> dict[str, bytes | None]:
    """{relative path: bytes (None for a folder or a link's target folder)} of everything under ``folder``."""
    return {str(p.relative_to(folder)): p.read_bytes() if p.is_file() else None for p in sorted(folder.rglob("*"))}
