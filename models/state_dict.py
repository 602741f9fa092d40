"""A state dict against the keys and shapes a model expects: the one strict diff, and the one key listing.

Every strict loader (Sea-RAFT, DINOv3, MVOFormer, the training starts, the export of training checkpoints
in PoseNetwork's names) asks ``diff_state_dict`` and words its refusal with ``StateDictDiff.describe``, so
a wrong file reads the same whichever loader refused it:
``missing 1: a.weight; unexpected 2: x, y; mis-shaped 1: b.bias (3,) != (4,)``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

from torch import Tensor

LIMIT = 4  # keys named per problem in one error line; the rest are counted, so the line stays short

Shape = tuple[int, ...]


def listing(keys: Iterable[str], limit: int = LIMIT) -> str:
    """``a, b, c, d (+3 more)``: the first ``limit`` keys in their order and how many more there are."""
    keys = list(keys)
    return ", ".join(keys[:limit]) + (f" (+{len(keys) - limit} more)" if len(keys) > limit else "")


def shape_of(value: object) -> Shape | str:
    """A tensor's shape, or the type name of anything else (a list stored where a tensor belongs)."""
    return tuple(value.shape) if isinstance(value, Tensor) else type(value).__name__


@dataclass(frozen=True)
class StateDictDiff:
    """What keeps a state dict from loading strictly; empty (falsy) when nothing does."""

    missing: tuple[str, ...] = ()  # expected keys the state dict lacks, in the expected order
    unexpected: tuple[str, ...] = ()  # its keys the model does not have, in its order
    misshaped: tuple[tuple[str, Shape | str, Shape], ...] = ()  # (key, its shape or type name, expected shape)
    wrong_dtype: tuple[tuple[str, object], ...] = ()  # (key, its dtype), where the loader checks dtypes

    def __bool__(self) -> bool:
        return bool(self.missing or self.unexpected or self.misshaped or self.wrong_dtype)

    def describe(self, limit: int = LIMIT) -> str:
        """The problems in one line, each as ``<what> <count>: <first keys>``."""
        problems = (("missing", self.missing), ("unexpected", self.unexpected),
                    ("mis-shaped", [f"{k} {got} != {want}" for k, got, want in self.misshaped]),
                    ("wrong dtype", [f"{k} {dtype}" for k, dtype in self.wrong_dtype]))
        return "; ".join(f"{what} {len(items)}: {listing(items, limit)}" for what, items in problems if items)


def diff_state_dict(state: Mapping[str, object], expected: Mapping[str, Shape | Tensor],
                    dtype_ok: Callable[[str, Tensor], bool] | None = None) -> StateDictDiff:
    """How ``state`` differs from ``expected`` (key -> shape, or the model's own tensors).

    A value that is not a tensor counts as mis-shaped (shown by its type name). ``dtype_ok(key, tensor)``,
    when given, is asked for every tensor of an expected key; those it refuses are ``wrong_dtype``.
    """
    want = {k: shape_of(v) if isinstance(v, Tensor) else tuple(v) for k, v in expected.items()}
    present = [k for k in want if k in state]
    return StateDictDiff(
        missing=tuple(k for k in want if k not in state),
        unexpected=tuple(k for k in state if k not in want),
        misshaped=tuple((k, shape_of(state[k]), want[k]) for k in present if shape_of(state[k]) != want[k]),
        wrong_dtype=tuple((k, state[k].dtype) for k in present if dtype_ok is not None
                          and isinstance(state[k], Tensor) and not dtype_ok(k, state[k])),
    )
