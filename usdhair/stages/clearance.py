"""Clearance (beyond the paper): whatever growth to the scalp grazed is pushed back out of the
head, each root staying where it landed on the scalp, by the same spline repulsion as §3.6
(:func:`usdhair.stages.repulsion.repulse_guides`)."""

from __future__ import annotations

from ..guides import Guides
from ..params import RepulsionParams
from .headsdf import HeadSDF
from .repulsion import repulse_guides


def clear_head(guides: Guides, sdf: HeadSDF, params: RepulsionParams, *, segment_length: float,
               order: int) -> tuple[Guides, dict]:
    """The guides with every point but the root outside the head; the stage's counts."""
    out, rep = repulse_guides(guides, sdf, params, segment_length=segment_length, order=order, keep_first=True)
    return out, rep.summary()
