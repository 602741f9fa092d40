"""The evaluation's error type."""

from __future__ import annotations


class EvaluationError(ValueError):
    """Trajectories that cannot be compared (no common timestamps, too few poses, degenerate alignment).

    The message is one line, fit for a CLI ``error:`` line.
    """
