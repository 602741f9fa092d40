"""Trajectory evaluation as evo computes it: alignment, ATE, RPE, KITTI metrics (numpy only)."""

from mvoformer.runtime.evaluation.alignment import Alignment, Similarity, align, umeyama
from mvoformer.runtime.evaluation.association import Association, associate, match_timestamps
from mvoformer.runtime.evaluation.errors import EvaluationError
from mvoformer.runtime.evaluation.evaluate import Comparison, DeltaUnit, EvaluationConfig, compare, evaluate
from mvoformer.runtime.evaluation.report import format_table

__all__ = [
    "Alignment", "Association", "Comparison", "DeltaUnit", "EvaluationConfig", "EvaluationError", "Similarity",
    "align", "associate", "compare", "evaluate", "format_table", "match_timestamps", "umeyama",
]
