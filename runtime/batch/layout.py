"""What --out holds and how it is written: ``DIR/<name>/`` per sequence, ``DIR/report.json`` for all.

A sequence's folder is written whole or not at all: its files go to ``DIR/.<name>.partial/``, its
``summary.json`` last, and one rename makes it ``DIR/<name>/``. A folder with a summary of the same job
(`job_key`) is complete and kept by a rerun; anything else (a leftover ``.partial``, a summary of other
options) is run again and replaced.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import fields
from enum import Enum
from pathlib import Path

from mvoformer.runtime.errors import InputError
from mvoformer.runtime.run.options import RunOptions
from mvoformer.runtime.output_paths import check_writable

TRAJECTORY, MOTIONS, PLOT, SUMMARY = "trajectory.txt", "motions.txt", "plot.png", "summary.json"
REPORT = "report.json"
# Options that do not change what a run computes: a rerun with other ones keeps earlier outputs (a resumed
# batch may have another worker count, hence another thread count). Outputs are the batch's own.
NOT_IN_KEY = {"output", "motions", "plot", "threads", "device"}


def job_key(options: RunOptions, model_sha256: str) -> dict:
    """The options a sequence's outputs depend on, JSON-ready, with the model's manifest hash."""
    key = {}
    for f in fields(options):
        if f.name not in NOT_IN_KEY:
            value = getattr(options, f.name)
            key[f.name] = value.value if isinstance(value, Enum) else str(value) if isinstance(value, Path) else value
    key["model_manifest_sha256"] = model_sha256
    return key


class OutputFolder:
    """--out: created if missing, checked writable before any work."""

    def __init__(self, root: Path):
        self.root = Path(root)
        if self.root.exists() and not self.root.is_dir():
            raise InputError(f"--out {self.root} is a file, not a folder")
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise InputError(f"--out {self.root} cannot be created ({e.strerror or e})") from None
        check_writable(self.root / REPORT, "--out")

    def kept(self, name: str, key: dict) -> dict | None:
        """The summary of ``name``'s complete outputs of the same job, or None (then it is run)."""
        folder = self.root / name
        try:
            record = json.loads((folder / SUMMARY).read_text())
        except (OSError, ValueError):
            return None
        complete = record.get("status") == "done" and record.get("job") == key and all(
            (folder / f).is_file() for f in record.get("files", {}).values() if f)
        return record if complete else None

    def commit(self, name: str, record: dict, files: dict[str, bytes]) -> None:
        """Write ``name``'s files, the summary last, and rename the folder into place."""
        partial = self.root / f".{name}.partial"
        shutil.rmtree(partial, ignore_errors=True)
        partial.mkdir()
        for file, data in files.items():
            (partial / file).write_bytes(data)
        (partial / SUMMARY).write_text(json.dumps(record, indent=2) + "\n")
        final = self.root / name
        if final.exists():  # outputs of other options, or incomplete: replaced
            shutil.rmtree(final)
        os.replace(partial, final)

    def discard_partial(self, name: str) -> None:
        """A leftover of a run stopped while writing ``name``."""
        shutil.rmtree(self.root / f".{name}.partial", ignore_errors=True)

    def write_report(self, report: dict) -> Path:
        """``report.json``, replaced in one rename (a reader never sees half a report)."""
        path, tmp = self.root / REPORT, self.root / f".{REPORT}.partial"
        tmp.write_text(json.dumps(report, indent=2) + "\n")
        os.replace(tmp, path)
        return path
