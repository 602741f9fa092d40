"""The geometric back end: bundle adjustment over flow tracks behind any motion source (``--backend ba``).

`make_stage` gives the trajectory stage for a `Backend`: `stage.BundleAdjustment` (GTSAM) or the
pass-through (``none``: the official chaining, bit for bit). Where GTSAM cannot be imported, ``ba`` says so
in one warning and runs as ``none``.
"""

from __future__ import annotations

import logging
import math
from enum import Enum

from mvoformer.runtime.errors import InputError
from mvoformer.runtime.stage import PassThrough, TrajectoryStage

log = logging.getLogger("mvoformer")


class Backend(str, Enum):
    BA = "ba"  # sliding-window bundle adjustment over flow tracks (GTSAM)
    NONE = "none"  # the motion source's motions chained as they are (the official path)


def gtsam_missing() -> str | None:
    """Why GTSAM cannot be used here, or None when it can."""
    try:
        import gtsam  # noqa: F401
    except ImportError as error:  # a platform without a wheel, or a broken install
        return f"{type(error).__name__}: {error}"
    return None


MAX_VIEW = 4.0  # the finest tracking view `--track-view` takes (times the network's input)


def check_view(view: float, backend: Backend | str, option: str = "--track-view") -> None:
    """A tracking view a run can use: finite, 1 to MAX_VIEW, and a back end that tracks points."""
    if not (math.isfinite(view) and 1.0 <= view <= MAX_VIEW):
        raise InputError(f"{option} must be a factor from 1 to {MAX_VIEW:g} (1: the network's input), got {view:g}")
    if view > 1.0 and Backend(backend) is Backend.NONE:
        raise InputError(f"{option} sets where the back end tracks points: it needs --backend ba")


def make_stage(backend: Backend | str, config=None, view: float = 1.0) -> TrajectoryStage:
    """The trajectory stage for ``backend``; ``config``: a `stage.BackendConfig` for ``ba`` (else the
    default one, its tracks on a view ``view`` times finer than the network's input: `BackendConfig.view`)."""
    backend = Backend(backend)
    if backend is Backend.NONE:
        return PassThrough()
    reason = gtsam_missing()
    if reason is not None:
        log.warning("--backend ba needs GTSAM, which does not import here (%s): running with --backend none "
                    "(pip install gtsam)", reason)
        return PassThrough()
    from mvoformer.runtime.backend.stage import BackendConfig, BundleAdjustment

    return BundleAdjustment(config if config is not None else BackendConfig(view=view))
