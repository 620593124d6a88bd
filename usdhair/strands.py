"""The record of dense strands grown from the guides (the groom preview).

A :class:`Strands` holds polylines (mm, world space, root first) flattened with their point
counts, and per strand: the ``k`` guides it follows and their weights (the primvars
``usdhair:guideIndices`` and ``usdhair:guideWeights``, ``k`` values per curve), the side of
the parting its root is on and where its root lies on the head (the skin binding groom tools
read). Records are immutable; :meth:`Strands.replace` returns a new one.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True, eq=False)
class Strands:
    """Strands and what each follows.

    Attributes
    ----------
    points : (P, 3) float64, mm, world space, every strand's points one after the other,
        root first.
    counts : (n,) int64, points per strand (each >= 2; they sum to P).
    guide_indices : (n, k) int64, the guides each strand follows (indices into the guides
        record, i.e. ``usdhair:guideId``), nearest first; -1 where fewer than k guides exist.
    guide_weights : (n, k) float64, their weights (>= 0, summing to 1 per strand; 0 for -1).
    side : (n,) int64, the parting side of the root (-1/+1; 0 without a parting).
    root_triangle : (n,) int64, the head triangle (of the head as authored) each root lies on.
    skinprim : (n,) int64, skinprimuv : (n, 2) float64, surface_uv : (n, 2) float64 or None:
        the skin binding (see :func:`usdhair.interop.skin_binding`); -1 / 0 until bound.
    """

    points: np.ndarray
    counts: np.ndarray
    guide_indices: np.ndarray
    guide_weights: np.ndarray
    side: np.ndarray
    root_triangle: np.ndarray
    skinprim: np.ndarray | None = None
    skinprimuv: np.ndarray | None = None
    surface_uv: np.ndarray | None = None

    def __post_init__(self) -> None:
        counts = _frozen(self.counts, np.int64)
        n = len(counts)
        if counts.ndim != 1 or (n and counts.min() < 2):
            raise ValueError("counts must be a 1-D array of values >= 2")
        points = _frozen(self.points, np.float64)
        if points.shape != (int(counts.sum()), 3):
            raise ValueError(f"points has shape {points.shape}, expected ({int(counts.sum())}, 3)")
        idx = _frozen(self.guide_indices, np.int64)
        w = _frozen(self.guide_weights, np.float64)
        if idx.ndim != 2 or idx.shape[0] != n or w.shape != idx.shape:
            raise ValueError(f"guide_indices {idx.shape} and guide_weights {w.shape} must both be ({n}, k)")
        values: dict[str, Any] = {"points": points, "counts": counts, "guide_indices": idx, "guide_weights": w}
        for name, dtype, shape in (("side", np.int64, (n,)), ("root_triangle", np.int64, (n,)),
                                   ("skinprim", np.int64, (n,)), ("skinprimuv", np.float64, (n, 2)),
                                   ("surface_uv", np.float64, (n, 2))):
            raw = getattr(self, name)
            if raw is None:
                if name == "surface_uv":
                    continue
                raw = np.full(shape, -1 if name == "skinprim" else 0, dtype=dtype)
            a = _frozen(raw, dtype)
            if a.shape != shape:
                raise ValueError(f"{name} has shape {a.shape}, expected {shape}")
            values[name] = a
        for name, value in values.items():
            object.__setattr__(self, name, value)

    def __len__(self) -> int:
        return len(self.counts)

    @property
    def k(self) -> int:
        """Guides per strand."""
        return int(self.guide_indices.shape[1])

    @property
    def offsets(self) -> np.ndarray:
        """(n,) index of each strand's root in :attr:`points`."""
        return np.concatenate([[0], np.cumsum(self.counts)[:-1]]).astype(np.int64) if len(self) else \
            np.zeros(0, dtype=np.int64)

    @property
    def roots(self) -> np.ndarray:
        """(n, 3) mm."""
        return self.points[self.offsets]

    @property
    def curves(self) -> list[np.ndarray]:
        """The strands as a list of (K_i, 3) arrays (views of :attr:`points`)."""
        return np.split(self.points, np.cumsum(self.counts)[:-1]) if len(self) else []

    def lengths(self) -> np.ndarray:
        """(n,) arc length of each strand (mm)."""
        seg = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        inner = np.ones(len(seg), dtype=bool)
        inner[np.cumsum(self.counts)[:-1] - 1] = False  # the step from one strand's tip to the next root
        owner = np.repeat(np.arange(len(self)), self.counts)[1:]
        return np.bincount(owner[inner], weights=seg[inner], minlength=len(self))

    def replace(self, **changes: Any) -> "Strands":
        """The same strands with some fields changed."""
        return dataclasses.replace(self, **changes)


def _frozen(values: Any, dtype) -> np.ndarray:
    """A read-only array: ``values`` itself when it already is one of ``dtype`` (a record made
    by :meth:`Strands.replace`, or from arrays frozen for it: millions of points are not
    copied), else a frozen copy."""
    if isinstance(values, np.ndarray) and values.dtype == dtype and not values.flags.writeable:
        return values
    a = np.array(values, dtype=dtype)
    a.setflags(write=False)
    return a
