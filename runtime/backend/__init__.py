"""The geometric back end: bundle adjustment over flow tracks behind any motion source (``--backend ba``).

`make_stage` gives the trajectory stage for a `Backend`: `stage.BundleAdjustment` (GTSAM) or the
pass-through (``none``: the official chaining, bit for bit). Where GTSAM cannot be imported, ``ba`` says so
in one warning and runs as ``none``.
"""

from __future__ import annotations

import logging
from enum import Enum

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


def make_stage(backend: Backend | str, config=None) -> TrajectoryStage:
    """The trajectory stage for ``backend``; ``config``: a `stage.BackendConfig` for ``ba``."""
    backend = Backend(backend)
    if backend is Backend.NONE:
        return PassThrough()
    reason = gtsam_missing()
    if reason is not None:
        log.warning("--backend ba needs GTSAM, which does not import here (%s): running with --backend none "
                    "(pip install gtsam)", reason)
        return PassThrough()
    from mvoformer.runtime.backend.stage import BackendConfig, BundleAdjustment

    return BundleAdjustment(config if config is not None else BackendConfig())
