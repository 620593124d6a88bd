"""The one record of guide curves that every stage takes and returns, and the writer writes.

A :class:`Guides` holds the polylines (mm, world space, root first), the *kind* of each guide
(the strategy that made its path: ``shortest``, ``skeleton``, ``groove``, or ``field`` for
guides traced through the flow field) and per-guide attributes, which become the primvars of
the written curves. Attributes have a declared type and default (:data:`ATTRIBUTES`), so that
records from different stages concatenate without hand-written patching, and a stage that
knows nothing of an attribute keeps it as it was.

Records are immutable: stages return new ones (:meth:`Guides.replace`, :meth:`Guides.select`,
:meth:`Guides.concat`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

#: per-guide attribute -> (dtype, default, written as a primvar named ...)
#: ``usdhair:*`` names are usdhair's own; the others are the names groom tools read.
ATTRIBUTES: dict[str, tuple[str, Any, str]] = {
    "group": ("int64", -1, ""),                  # provenance: the strand group the path came from
    "connected": ("int64", 0, "usdhair:connected"),
    "byParting": ("int64", 0, "usdhair:byParting"),
    "rootOnScalp": ("int64", 0, "usdhair:rootOnScalp"),
    "steered": ("int64", 0, "usdhair:steered"),
    "repelled": ("int64", 0, "usdhair:repelled"),
    "region": ("int64", 0, "usdhair:region"),
    "rootDistance": ("float64", np.nan, ""),     # mm from the root to the scalp
    "skinprim": ("int64", -1, "skinprim"),
    "skinprimuv": ("float64x2", 0.0, "skinprimuv"),
    "surface_uv_coordinate": ("float64x2", 0.0, "surface_uv_coordinate"),
}


def _empty(name: str, n: int) -> np.ndarray:
    dtype, default, _ = ATTRIBUTES[name]
    if dtype == "float64x2":
        return np.full((n, 2), default, dtype=np.float64)
    return np.full(n, default, dtype=dtype)


@dataclass(frozen=True, eq=False)
class Guides:
    """Guide curves and what is known of each.

    Attributes
    ----------
    curves : tuple of (K_i, 3) float64 arrays, mm, world space, root first, K_i >= 2.
    kind : (n,) str, the strategy that made each guide's path.
    attrs : name -> (n,) (or (n, 2)) array, every name one of :data:`ATTRIBUTES`.
    """

    curves: tuple[np.ndarray, ...] = ()
    kind: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype="<U16"))
    attrs: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        curves = tuple(np.asarray(c, dtype=np.float64) for c in self.curves)
        object.__setattr__(self, "curves", curves)
        n = len(curves)
        kind = np.asarray(self.kind).astype("<U16")
        if kind.shape != (n,):
            raise ValueError(f"kind has shape {kind.shape}, expected ({n},)")
        object.__setattr__(self, "kind", kind)
        attrs = {}
        for name, values in self.attrs.items():
            if name not in ATTRIBUTES:
                raise ValueError(f"unknown guide attribute {name!r}; known: {', '.join(sorted(ATTRIBUTES))}")
            a = np.array(values, dtype=np.float64 if ATTRIBUTES[name][0] == "float64x2" else ATTRIBUTES[name][0])
            if len(a) != n:
                raise ValueError(f"attribute {name} has {len(a)} values for {n} guides")
            a.setflags(write=False)
            attrs[name] = a
        object.__setattr__(self, "attrs", attrs)

    # ------------------------------------------------------------------ construction
    @classmethod
    def make(cls, curves: Sequence[np.ndarray], kind: str | Sequence[str], **attrs: Any) -> "Guides":
        """New guides; ``kind`` is one name for all or one per curve."""
        n = len(curves)
        k = np.full(n, kind, dtype="<U16") if isinstance(kind, str) else np.asarray(kind, dtype="<U16")
        return cls(tuple(curves), k, attrs)

    def __len__(self) -> int:
        return len(self.curves)

    def get(self, name: str) -> np.ndarray:
        """An attribute's values (its default for every guide when never set)."""
        if name in self.attrs:
            return self.attrs[name]
        return _empty(name, len(self))

    def replace(self, curves: Sequence[np.ndarray] | None = None, **attrs: Any) -> "Guides":
        """The same guides with new curves (same count) and/or attributes."""
        new = dict(self.attrs)
        new.update(attrs)
        return Guides(self.curves if curves is None else tuple(curves), self.kind, new)

    def select(self, index: np.ndarray | Sequence[int]) -> "Guides":
        """A subset (boolean mask or indices), in the order given."""
        idx = np.asarray(index)
        if idx.dtype == bool:
            idx = np.flatnonzero(idx)
        elif not idx.size:
            idx = idx.astype(np.int64)  # an empty list reads as floats
        return Guides(tuple(self.curves[i] for i in idx), self.kind[idx],
                      {k: v[idx] for k, v in self.attrs.items()})

    def put(self, index: np.ndarray | Sequence[int], other: "Guides") -> "Guides":
        """These guides with the rows ``index`` (indices) replaced by ``other``'s, in order."""
        idx = np.asarray(index, dtype=np.int64).reshape(-1)
        if len(idx) != len(other):
            raise ValueError(f"{len(idx)} rows to replace but {len(other)} guides to put there")
        order = np.arange(len(self))
        order[idx] = len(self) + np.arange(len(other))
        return Guides.concat([self, other]).select(order)

    @staticmethod
    def concat(parts: Iterable["Guides"]) -> "Guides":
        """Guides of several records one after the other; attributes one record lacks take
        their defaults there."""
        parts = list(parts)
        names = sorted({k for p in parts for k in p.attrs})
        curves = tuple(c for p in parts for c in p.curves)
        kind = np.concatenate([p.kind for p in parts]) if parts else np.zeros(0, dtype="<U16")
        attrs = {k: np.concatenate([p.get(k) for p in parts]) for k in names}
        return Guides(curves, kind, attrs)

    # ------------------------------------------------------------------ views
    @property
    def roots(self) -> np.ndarray:
        return np.array([c[0] for c in self.curves]).reshape(-1, 3)

    @property
    def points(self) -> np.ndarray:
        return np.concatenate(self.curves) if self.curves else np.zeros((0, 3))

    @property
    def counts(self) -> np.ndarray:
        return np.array([len(c) for c in self.curves], dtype=np.int64)

    def primvars(self) -> dict[str, np.ndarray]:
        """Per-guide values to write, by primvar name (``guideId`` and ``strategy`` included;
        provenance-only attributes excluded)."""
        out = {"usdhair:guideId": np.arange(len(self), dtype=np.int64), "usdhair:strategy": self.kind.astype(str)}
        for name in sorted(self.attrs):
            written = ATTRIBUTES[name][2]
            if written:
                out[written] = self.attrs[name]
        return out
