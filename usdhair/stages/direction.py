"""§3.4 Direction analysis: choose each guide's root and put it first.

* ``falling`` hair with a parting: a guide with an end within ``parting_influence`` mm of the
  painted parting line is rooted at its end nearest the line;
* every other ``falling`` guide is rooted at its highest end (against gravity);
* ``rising`` hair ignores the parting and is rooted at its lowest end.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def orient_guides(polylines: list[np.ndarray], gravity: np.ndarray, *, parting_points: np.ndarray | None = None,
                  flow: str = "falling", parting_influence: float = 110.0) -> tuple[list[np.ndarray], np.ndarray]:
    """Reorder each guide so that its root is its first point.

    Parameters
    ----------
    polylines : (K_i, 3) mm.
    gravity : (3,) unit vector.
    parting_points : (P, 3) mm, points of the painted parting line, or None.
    flow : ``falling`` or ``rising``.
    parting_influence : mm.

    Returns
    -------
    oriented : new arrays, root first.
    by_parting : (len(polylines),) bool, guides whose root the parting chose.
    """
    g = np.asarray(gravity, dtype=np.float64)
    n = len(polylines)
    by_parting = np.zeros(n, dtype=bool)
    if n == 0:
        return [], by_parting
    ends = np.array([[p[0], p[-1]] for p in polylines])           # (n, 2, 3)
    height = -(ends @ g)                                           # (n, 2)
    if flow == "rising":
        root_first = height[:, 0] <= height[:, 1]
    else:
        root_first = height[:, 0] >= height[:, 1]
        if parting_points is not None and len(parting_points):
            d, _ = cKDTree(np.asarray(parting_points, dtype=np.float64)).query(ends.reshape(-1, 3))
            d = d.reshape(n, 2)
            by_parting = d.min(axis=1) < parting_influence
            root_first = np.where(by_parting, d[:, 0] <= d[:, 1], root_first)
    oriented = [np.array(p, dtype=np.float64) if first else np.array(p[::-1], dtype=np.float64)
                for p, first in zip(polylines, root_first)]
    return oriented, by_parting
