"""Parameters of every pipeline stage, in millimetres.

Defaults are the paper's thresholds, except where the sculpt zoo's tuning seeds (1–20,
``bench/zoo.py``) chose another value or a method beyond the paper: ``curvature.measure``,
``threshold``, ``scale``, ``outer_only`` and ``kept``; ``guides.strategy``, ``branches`` and
``extend``; ``direction.method``; ``connection.method`` and ``trace``; ``scalp.rate``. The
README's table gives the paper's value beside each.

One frozen dataclass per stage; :class:`PipelineParams` holds them all. Parameters come from,
in increasing precedence: the defaults below, a TOML file (``--config``), the per-sculpt
attributes on the hair prim (``usdhair:flow``, ``usdhair:partingInfluence``) and
``--set stage.key=value`` on the command line. :meth:`PipelineParams.to_dict` is what the
output layer records in its ``customLayerData``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import sys
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Iterable, Mapping

from .errors import ParamError

log = logging.getLogger(__name__)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised only on Python 3.10
    import tomli as tomllib


def _require(cond: bool, stage: str, key: str, what: str, value: Any) -> None:
    if not cond:
        raise ParamError(f"{stage}.{key} = {value!r}: {what}")


def _choice(stage: str, key: str, value: str, allowed: Iterable[str]) -> None:
    allowed = tuple(allowed)
    _require(value in allowed, stage, key, f"must be one of {', '.join(allowed)}", value)


def _positive(stage: str, obj: Any, *keys: str) -> None:
    for key in keys:
        value = getattr(obj, key)
        _require(math.isfinite(value) and value > 0, stage, key, "must be a finite number > 0", value)


@dataclass(frozen=True)
class PrepareParams:
    """Mesh preparation before the analysis (pymeshlab).

    merge_distance : vertices closer than this are merged (mm).
    coarse_edge : a sculpt whose mean edge is longer is subdivided (Loop) until it is not
        (mm; 0 never): curvature needs a few vertices across a groove.
    fine_edge : a sculpt whose mean edge is shorter is simplified to about this edge (mm;
        0 never).
    """

    merge_distance: float = 0.001
    coarse_edge: float = 2.5
    fine_edge: float = 0.0

    def __post_init__(self) -> None:
        _positive("prepare", self, "merge_distance")
        for key in ("coarse_edge", "fine_edge"):
            v = getattr(self, key)
            _require(math.isfinite(v) and v >= 0, "prepare", key, "must be >= 0 (mm; 0 = never)", v)


@dataclass(frozen=True)
class CurvatureParams:
    """§3.1 curvature analysis.

    measure : which curvature decides that a triangle follows a strand groove: ``gaussian``
        (the paper's, mm⁻²), ``mean`` or ``min_principal`` (mm⁻¹; the curvature across a
        groove: concave is negative).
    threshold : a triangle is kept when the measure at all three of its vertices is below it.
    scale : radius (mm) over which the curvature is estimated, so that it measures the sculpt's
        grooves and not its triangles or noise (0: per vertex, as the paper).
    outer_only : keep only faces turned away from the head (beyond the paper: inner shells,
        a curl's underside and the far side of a hem never join grooves into one group).
    kept : ``all`` (a triangle is kept when its three vertices pass, the paper's) or
        ``majority`` (beyond the paper: a vertex also passes when most of its neighbours do,
        and a triangle is kept when two of its vertices pass; a groove a few triangles wide
        then stays one group instead of breaking into fragments at every noisy vertex).
    relief : beyond the paper, radius (mm) over which the base shape the grooves are carved
        into (a ponytail's tube, a bun, the head's dome) is measured and its bending across
        the groove taken off the minimum curvature, so that a groove on a 12 mm tail is about
        as concave as on the crown (0: off, the surface's own curvature; see
        :func:`usdhair.stages.curvature.base_tensors`). Not the default: on the tuning seeds
        it covered the tails (zoo005 0.748 -> 0.793) but widened grooves elsewhere.
    hanging_relief : beyond the paper, the relief's radius (mm) where the sculpt hangs away
        from the head bent like a tube (a ponytail's tail, a bun): more than 25-35 mm off the
        head, its base bending across the groove by more than 1/40-1/25 mm⁻¹ (both ramped; see
        :data:`usdhair.stages.curvature.HANGING`); the shells lying on the head keep their own
        curvature. 0: nowhere. ``relief`` > 0 takes it off everywhere instead.
    hanging_scale : beyond the paper, where the hanging relief applies (by its weight), the
        minimum curvature is measured at this finer scale (mm): a tail's grooves narrow where
        its strands bunch, at the tie and towards the tip, and ``scale`` flattens them. 0, or
        not under ``scale``: ``scale`` everywhere.
    """

    measure: str = "min_principal"
    threshold: float = -0.03
    scale: float = 1.5
    outer_only: bool = True
    kept: str = "majority"
    relief: float = 0.0
    hanging_relief: float = 12.0
    hanging_scale: float = 1.0

    def __post_init__(self) -> None:
        _choice("curvature", "measure", self.measure, ("gaussian", "mean", "min_principal"))
        _choice("curvature", "kept", self.kept, ("all", "majority"))
        _require(math.isfinite(self.threshold), "curvature", "threshold", "must be finite", self.threshold)
        _require(math.isfinite(self.scale) and self.scale >= 0, "curvature", "scale", "must be >= 0 (mm)", self.scale)
        _require(math.isfinite(self.relief) and self.relief >= 0, "curvature", "relief", "must be >= 0 (mm; 0: off)",
                 self.relief)
        _require(math.isfinite(self.hanging_relief) and self.hanging_relief >= 0, "curvature", "hanging_relief",
                 "must be >= 0 (mm; 0: nowhere)", self.hanging_relief)
        _require(math.isfinite(self.hanging_scale) and self.hanging_scale >= 0, "curvature", "hanging_scale",
                 "must be >= 0 (mm; 0: the scale everywhere)", self.hanging_scale)


@dataclass(frozen=True)
class GroupsParams:
    """§3.1 connectivity groups: size and width filters (mm)."""

    min_obb_diagonal: float = 15.0
    max_boundary_distance: float = 20.0

    def __post_init__(self) -> None:
        _positive("groups", self, "min_obb_diagonal", "max_boundary_distance")


@dataclass(frozen=True)
class GuidesParams:
    """§3.2 guide generation.

    strategy : ``shortest`` (shortest path between group extremities), ``skeleton`` (bones of
        each group's curve skeleton by mesh contraction) or ``auto`` (both; the one with more
        guides wins, the paper's rule).
    spline_order : order of the fitted NURBS (paper: 6, i.e. degree 5).
    smoothing : RMS distance (mm) the fitted spline may keep from the noisy path vertices.
    centring : mm; > 0 makes the path between the extremities follow the middle of its group
        (beyond the paper, see :mod:`usdhair.stages.guides`); 0 is the paper's shortest path.
    branches : beyond the paper, a group that branches (grooves merging, a whorl) gives a
        guide per branch, not one for its longest path.
    min_branch_length : shorter branches give no guide (mm).
    extend : beyond the paper, each guide is carried on along its groove at both ends while the
        groove goes on fading, at most this far (mm; 0: not at all), and a root this close to
        the painted parting on to it. See :func:`usdhair.stages.guides.extend_along_grooves`.
        60 mm won on the tuning seeds (coverage higher on 22 of 22) but broke two hard rules
        on the holdout seeds (a stray point on zoo150, 5.9 % of zoo154's guides reversed).
    groove_step, groove_gap : the ``groove`` strategy's step along a valley, and the longest
        stretch where the groove fades that a trace bridges (mm; see
        :mod:`usdhair.stages.grooves`). A longer bridge catches more of a broken groove's
        pieces, and more of its neighbours' (a trace cut short by a fade is joined to its next
        piece later, in :mod:`usdhair.stages.connection`): 12 against 20 on the tuning seeds,
        with the trace led by the sculpt's strand direction, precision higher on 21 of 22 and
        coverage even (better on 10, worse on 10).
    groove_min_length : a ``groove`` trace that ran in its valley for less than this (mm) is
        dropped (a seed on a noisy crest runs out of valley at once).
    """

    strategy: str = "groove"
    spline_order: int = 6
    smoothing: float = 0.2
    centring: float = 1.0
    branches: bool = True
    min_branch_length: float = 15.0
    extend: float = 20.0
    groove_step: float = 0.75
    groove_gap: float = 12.0
    groove_min_length: float = 15.0

    def __post_init__(self) -> None:
        _choice("guides", "strategy", self.strategy, ("shortest", "skeleton", "auto", "groove"))
        _positive("guides", self, "groove_step", "groove_gap", "groove_min_length")
        _require(2 <= self.spline_order <= 6, "guides", "spline_order", "must be 2..6", self.spline_order)
        _require(math.isfinite(self.smoothing) and self.smoothing >= 0, "guides", "smoothing",
                 "must be >= 0 (mm)", self.smoothing)
        _require(math.isfinite(self.centring) and self.centring >= 0, "guides", "centring",
                 "must be >= 0 (mm)", self.centring)
        _positive("guides", self, "min_branch_length")
        _require(math.isfinite(self.extend) and self.extend >= 0, "guides", "extend", "must be >= 0 (mm)", self.extend)


@dataclass(frozen=True)
class PlausibilityParams:
    """§3.3 resampling and U-shape splitting (mm)."""

    segment_length: float = 2.0
    min_extrema_distance: float = 10.0
    min_guide_length: float = 10.0

    def __post_init__(self) -> None:
        _positive("plausibility", self, "segment_length", "min_extrema_distance", "min_guide_length")


@dataclass(frozen=True)
class DirectionParams:
    """§3.4 root/tip choice. ``flow`` and ``parting_influence`` (mm) may come from the hair prim.

    method : ``paper`` (the end nearest the parting, else the highest end) or ``flow`` (from
        the whole flow: parting, scalp, ties and gravity as evidence, neighbours agreeing; see
        :mod:`usdhair.stages.direction`).
    """

    flow: str = "falling"
    parting_influence: float = 110.0
    method: str = "flow"

    def __post_init__(self) -> None:
        _choice("direction", "flow", self.flow, ("falling", "rising"))
        _choice("direction", "method", self.method, ("paper", "flow"))
        _positive("direction", self, "parting_influence")


@dataclass(frozen=True)
class ConnectionParams:
    """§3.5 connection of guides: end distance (mm), points per end, circle-fit RMS (mm).

    method : ``circle`` (the paper's: a plane-then-circle fit of the 20 end points) or
        ``flow`` (beyond the paper: the ends continue each other, tangents within
        ``max_angle`` degrees of each other, of the gap and of the flow there, the root at most
        ``max_offset`` mm (+ 10 % of the gap) to the side of the tip's line; what joins the
        fragments of a wavy, noisy or interrupted groove). 60° by default (30° before): the
        groove tracer stops where a step turns it by more than 35°, and a groove that bends or
        jogs there, or at a height extremum the plausibility stage cut, leaves two pieces
        whose end chords disagree by 40-70° (zoo122: 39° across a cut over the crown, 46-77°
        from a mid-strand root to the nearest tip); each such piece grew its own root to the
        scalp from mid-strand (19 of zoo122's 99 groove guides; 10 of 83 at 60°).
        On the tuning seeds, against 30°: precision better on 17 of 22 (median 0.851 ->
        0.869), the guides' flow p90 on 16; 45° less (0.853), 75° about as 60° (0.870). A
        chain this test joined keeps its pieces' points (one spline through it rounded a
        60° join off the groove: coverage worse on 12 of 22 with the spline, better on 16
        without it than with it).
    graft_distance : beyond the paper, a root more than this far (mm) from the scalp and this
        close to another guide running the same way (within ``graft_angle`` degrees) is carried
        back along that guide to its root (0: off; see
        :func:`~usdhair.stages.connection.graft_roots`); beyond ``graft_line_angle`` degrees
        only where the sculpt shows a strand line along that guide at the junction (within
        the same angle of it).
    trace : beyond the paper, with ``flow``: a tip and a root the straight test refuses still
        join where a walk along the sculpt's strand lines from the tip passes within this many
        mm of the root, heading its way (0: off; see
        :func:`~usdhair.stages.connection.trace_joins`).
    graft_walk : beyond the paper, a root off the scalp that no graft took walks back against
        the other guides' flow, over the sculpt, for up to this many mm; where the walk passes
        within 4 mm of another guide's last 12 mm, running its way (within 30°), it is grafted
        there, the walk between (0: off, as ``graft_distance`` 0 also turns it off; see
        :func:`~usdhair.stages.connection.graft_roots`):
        a wavy or interrupted groove's fragment whose join the tests above refused, which grew
        straight through the hair from the middle of its strand.
    """

    max_end_distance: float = 30.0
    end_points: int = 10
    max_rms: float = 1.0
    method: str = "flow"
    max_angle: float = 60.0
    max_offset: float = 2.5
    graft_distance: float = 3.0
    graft_angle: float = 60.0
    graft_line_angle: float = 30.0
    trace: float = 2.0
    graft_walk: float = 30.0

    def __post_init__(self) -> None:
        _positive("connection", self, "max_end_distance", "max_rms", "max_angle", "max_offset")
        _require(self.graft_walk >= 0, "connection", "graft_walk", "must be >= 0 (0: off)", self.graft_walk)
        _require(self.graft_distance >= 0, "connection", "graft_distance", "must be >= 0 (0: off)", self.graft_distance)
        _require(0 < self.graft_angle <= 180, "connection", "graft_angle", "must be in ]0, 180] (degrees)",
                 self.graft_angle)
        _require(0 < self.graft_line_angle <= 180, "connection", "graft_line_angle",
                 "must be in ]0, 180] (degrees)", self.graft_line_angle)
        _require(self.trace >= 0, "connection", "trace", "must be >= 0 (0: off)", self.trace)
        _choice("connection", "method", self.method, ("circle", "flow"))
        _require(self.end_points >= 3, "connection", "end_points", "must be >= 3", self.end_points)


@dataclass(frozen=True)
class RepulsionParams:
    """§3.6 head SDF and repulsion: voxel (mm), narrow band half-width (voxels), push (mm)."""

    voxel_size: float = 1.0
    half_width: float = 3.0
    push_offset: float = 0.2

    def __post_init__(self) -> None:
        _positive("repulsion", self, "voxel_size", "half_width", "push_offset")


@dataclass(frozen=True)
class FlowfieldParams:
    """§3.7 hair-flow field: voxel size (mm), Shepard power and neighbours (0 = all), median
    radius (mm) and angle (degrees).

    source : the field coverage completion traces guides through: ``guides`` (the paper's:
        Shepard interpolation of the guides' directions), ``sculpt`` (beyond the paper:
        wherever the sculpt shows strands, the direction of its grooves and crests, signed by
        the guides; the guides' interpolation elsewhere) or ``blend`` (beyond the paper: the
        guides' field after its median filter, turned onto the sculpt's strand line wherever
        the sculpt shows one within 45° of it and 6 mm of the voxel: the guides give the sign
        and the course, the sculpt the waves and curls).
    written : the field written as the flow VDB (and that strands follow where their guides
        diverge): ``guides``, ``sculpt`` or ``blend`` as for ``source``, or ``source`` (the
        same field).
    line_weight : in a ``sculpt`` field, the voxels guides pass through take the mean of the
        guide's direction (Eq. 1) and the sculpt's strand line there (signed like it, where
        the sculpt shows one within 45° of it), with this weight on the line (0 = Eq. 1).
    written_voxel_size : voxel (mm) of the field written, where it is not the traced one: a
        ``sculpt`` field at this size takes the traced field's directions (at ``voxel_size``,
        median-filtered already) wherever the sculpt shows no strand. 0: ``voxel_size``, with
        its own interpolation and median.
    comb_distance : beyond the paper: farther than this (mm) from every voxel a guide passes
        through, the interpolated field turns towards gravity combed along the sculpt (its part
        in the tangent plane of the nearest sculpt face, weighed by its size: on a flat crown
        the guides lead), up to wholly at twice this distance: there the guides' interpolation
        only carries over the direction of guides far away (a smooth shell with a few grooves on
        its crown, whose long hair hangs down the back). 0: off.
    """

    voxel_size: float = 3.0
    shepard_power: float = 4.0
    shepard_neighbours: int = 0
    median_radius: float = 30.0
    median_angle: float = 18.0
    source: str = "guides"
    written: str = "sculpt"
    line_weight: float = 0.5
    written_voxel_size: float = 2.0
    comb_distance: float = 30.0

    def __post_init__(self) -> None:
        _require(math.isfinite(self.comb_distance) and self.comb_distance >= 0.0, "flowfield", "comb_distance",
                 "must be >= 0 (mm; 0: off)", self.comb_distance)
        _require(0.0 <= self.line_weight <= 1.0, "flowfield", "line_weight", "must be in [0, 1]", self.line_weight)
        _require(self.written_voxel_size >= 0.0, "flowfield", "written_voxel_size",
                 "must be >= 0 mm (0: voxel_size)", self.written_voxel_size)
        _choice("flowfield", "source", self.source, ("guides", "sculpt", "blend"))
        _choice("flowfield", "written", self.written, ("guides", "sculpt", "blend", "source"))
        _positive("flowfield", self, "voxel_size", "shepard_power", "median_radius", "median_angle")
        _require(self.shepard_neighbours >= 0, "flowfield", "shepard_neighbours",
                 "must be >= 0 (0 = exact Shepard over all known voxels)", self.shepard_neighbours)

    @property
    def written_source(self) -> str:
        """``guides`` or ``sculpt``: the source of the field written."""
        return self.source if self.written == "source" else self.written

    @property
    def written_voxel(self) -> float:
        """mm: the voxel of the field written (``written_voxel_size``, 0 meaning ``voxel_size``)."""
        return self.written_voxel_size or self.voxel_size


@dataclass(frozen=True)
class ScalpParams:
    """§3.8 scalp connection: subdivision area (mm²), blend rate t, step δ (mm), longest growth
    before steering to the scalp (mm), and how close to a scalp triangle a root counts as on
    the scalp (mm)."""

    max_triangle_area: float = 8.0
    rate: float = 1.0
    step: float = 2.0
    max_growth: float = 200.0
    attach_distance: float = 1.0

    def __post_init__(self) -> None:
        _positive("scalp", self, "max_triangle_area", "rate", "step", "max_growth", "attach_distance")
        _require(self.rate <= 1.0, "scalp", "rate", "must be in ]0, 1]", self.rate)


@dataclass(frozen=True)
class CompletionParams:
    """Coverage completion (beyond the paper, its Fig. 21c): guides traced from the scalp
    through the flow field where no root lies within ``radius`` mm.

    enabled : off, a sculpt where curvature analysis finds nothing fails instead.
    spacing : blue-noise spacing of the scalp seeds (mm).
    max_length, min_length : traced guides stop at the first, are dropped under the second (mm).
    min_cut_length : a traced guide that an overhang ended (see below), or in a closed sculpt
        a hem's rim soon after it got under the top side (see
        :func:`usdhair.stages.completion.trace_from_scalp`), is dropped under this (mm): it rose
        some 10 mm from the scalp under a curl or into a hem's fold, and the stub runs against
        the strands there (one that a turn away from the head ended is not: on a short real
        shell, makehuman_short02, that dropped roots its scalp needs).
    exit_angle : at the hair's boundary a trace ends where the flow leaves the hair at more
        than this angle (degrees) to its surface, instead of sliding along it.
    max_outward_angle : a trace in the hair ends where its step turns away from the head by
        more than this (degrees): hair lies along the head, and a trace that leaves it is
        rising out of a hem or into a curl, where the interpolated flow is not the hair's (raise
        it for spiky styles).
    overhang : a trace ends where the nearest sculpt surface faces the head from more than
        this (mm) farther off it than the sculpt lies over the scalp at the roots (the
        median): under a curl or a hem's fold, where the interpolated flow runs against the
        sculpted strands.
    loop_radius : a trace that comes back within this (mm) of its own path, more than 30 mm
        of it later, is cut where the loop began (0: never): sculpted hair does not come back
        to where it was, and such a trace went round a vortex of the interpolated flow (a
        crown, a tie), running against the strands from there on.
    hang_angle : beyond ``max_outward_angle``, a step within this angle (degrees) of straight
        down goes on however far it turns away from the head where the sculpt reaches 40 mm
        below it (:data:`usdhair.stages.completion.HANG_DEPTH`), and so does the rest of that
        trace down to 10 mm above where the sculpt ends below it: hair that hangs off the head
        (long hair down the back, below the occiput and the neck) falls away from it (0: every
        step is held to ``max_outward_angle``).
    """

    enabled: bool = True
    radius: float = 10.0
    spacing: float = 6.0
    max_length: float = 400.0
    min_length: float = 20.0
    min_cut_length: float = 40.0
    exit_angle: float = 45.0
    max_outward_angle: float = 30.0
    overhang: float = 4.0
    loop_radius: float = 2.0
    hang_angle: float = 45.0

    def __post_init__(self) -> None:
        _positive("completion", self, "radius", "spacing", "max_length", "min_length", "min_cut_length", "overhang")
        _require(0.0 <= self.hang_angle <= 90.0, "completion", "hang_angle", "must be in [0, 90] (degrees)",
                 self.hang_angle)
        _require(math.isfinite(self.loop_radius) and self.loop_radius >= 0, "completion", "loop_radius",
                 "must be >= 0 (mm; 0 = never)", self.loop_radius)
        for key in ("exit_angle", "max_outward_angle"):
            value = getattr(self, key)
            _require(0.0 < value <= 90.0, "completion", key, "must be in ]0, 90] (degrees)", value)


@dataclass(frozen=True)
class ContainmentParams:
    """Containment (beyond the paper): guides are cut where they first leave the hair volume.

    enabled : off keeps every guide as grown and traced.
    margin : how far outside the hair volume (mm) a guide point may lie before it is cut.
    min_length : a guide cut shorter than this (mm) is dropped.
    sheet_depth : beyond the scalp an open shell's hair is the sheet itself (long hair, a bob's
        flare): a point there lying more than this many times the sculpt's median height over
        the scalp under the shell is outside the hair volume (the air between a hanging sheet
        and the neck), and growth to the scalp climbs back up the sheet instead of crossing
        that air (see :class:`usdhair.stages.volume.HairVolume` and
        :func:`usdhair.stages.scalp.grow`; traced guides stop there too; 0: the whole layer
        between head and shell, as before). On validation the farthest guide point off a long
        or bob sheet went from 28-40 mm to 14-21 mm.
    """

    enabled: bool = True
    margin: float = 4.5
    min_length: float = 20.0
    sheet_depth: float = 1.5

    def __post_init__(self) -> None:
        _positive("containment", self, "margin", "min_length")
        _require(math.isfinite(self.sheet_depth) and self.sheet_depth >= 0, "containment", "sheet_depth",
                 "must be >= 0 (times the sculpt's median height over the scalp; 0: off)", self.sheet_depth)


@dataclass(frozen=True)
class OutputParams:
    """How the guides are written.

    width : curve width at the root (mm).
    tip_width : width at the tip as a share of ``width`` (1 = constant).
    curve_type : ``linear`` polylines, cubic ``bspline`` or ``catmullRom`` BasisCurves with
        pinned ends, or ``nurbs`` (order-6 NurbsCurves, knots and all).
    point_count : 0 keeps the spacing of ``plausibility.segment_length``; N > 1 resamples every
        guide to N points (groom tools often want a fixed count of CVs).
    purpose : ``default``, ``guide`` (hidden from renders, shown in viewports as guides) or
        ``auto`` (``guide`` when strands are written, so that renders show the strands and
        not the guides, else ``default``).
    """

    width: float = 0.5
    tip_width: float = 0.2
    curve_type: str = "linear"
    point_count: int = 0
    purpose: str = "auto"

    def __post_init__(self) -> None:
        _positive("output", self, "width")
        _require(0 < self.tip_width <= 1, "output", "tip_width", "must be in ]0, 1]", self.tip_width)
        _choice("output", "curve_type", self.curve_type, ("linear", "bspline", "catmullRom", "nurbs"))
        _require(self.point_count == 0 or self.point_count >= 4, "output", "point_count",
                 "must be 0 (keep the spacing) or at least 4", self.point_count)
        _choice("output", "purpose", self.purpose, ("default", "guide", "auto"))

    def guides_purpose(self, strands: bool) -> str:
        """The purpose the guides get: ``auto`` is ``guide`` beside strands, else ``default``."""
        if self.purpose == "auto":
            return "guide" if strands else "default"
        return self.purpose


@dataclass(frozen=True)
class StrandsParams:
    """The groom preview (beyond the paper, its future work): dense strands grown from the
    guides, written beside them (see :mod:`usdhair.stages.strands`).

    count : strands to grow (0: none); their roots are blue noise on the scalp.
    seed : the roots, the jitter and the lengths are the same for the same seed.
    point_count : points per strand.
    neighbours : k, the guides each strand follows (the nearest roots on its side of the
        parting, weighted by inverse distance).
    max_divergence : where the k guides' directions differ by more than this (degrees), the
        strand follows the flow field instead.
    clump : 0–1, how far each strand is drawn towards its nearest guide at the tip.
    fill : 0–1, strands spread from their guides' depth towards the sculpt's outer surface:
        each is lifted a random share, up to this, of the way up to it (0: at the guides').
    length_jitter : 0–1, each strand is shortened by up to this share of its length.
    extend : mm, past its guides' tips a strand goes on along the flow field by up to this,
        ending at the sculpt's surface or tips (a guide may end inside the hair: a traced
        guide at a hem's fold or under a curl); 0: strands end where their guides end.
    jitter : mm, each strand drifts up to this far (at its tip) in a direction of its own.
    root_width, tip_width : curve width at the root and at the tip (mm).
    """

    count: int = 0
    seed: int = 0
    point_count: int = 32
    neighbours: int = 4
    max_divergence: float = 30.0
    clump: float = 0.0
    fill: float = 1.0
    length_jitter: float = 0.1
    extend: float = 40.0
    jitter: float = 0.5
    root_width: float = 0.1
    tip_width: float = 0.02

    def __post_init__(self) -> None:
        _require(0 <= self.count <= MAX_STRANDS, "strands", "count", f"must be 0 (none) to {MAX_STRANDS}",
                 self.count)
        _require(self.seed >= 0, "strands", "seed", "must be >= 0", self.seed)
        _require(4 <= self.point_count <= 256, "strands", "point_count", "must be 4..256", self.point_count)
        _require(1 <= self.neighbours <= 16, "strands", "neighbours", "must be 1..16", self.neighbours)
        _require(math.isfinite(self.max_divergence) and 0 < self.max_divergence <= 180, "strands",
                 "max_divergence", "must be in ]0, 180] (degrees)", self.max_divergence)
        for key in ("clump", "fill", "length_jitter"):
            v = getattr(self, key)
            _require(math.isfinite(v) and 0 <= v <= 1, "strands", key, "must be in [0, 1]", v)
        for key in ("jitter", "extend"):
            v = getattr(self, key)
            _require(math.isfinite(v) and v >= 0, "strands", key, "must be >= 0 (mm)", v)
        _positive("strands", self, "root_width", "tip_width")
        _require(self.tip_width <= self.root_width, "strands", "tip_width",
                 f"must be at most strands.root_width ({self.root_width:g} mm)", self.tip_width)


#: the most strands one run may grow (0.8 GB of points at 32 points each)
MAX_STRANDS = 1_000_000


@dataclass(frozen=True)
class PipelineParams:
    """Every stage's parameters; see the stage dataclasses for meanings and units."""

    prepare: PrepareParams = field(default_factory=PrepareParams)
    curvature: CurvatureParams = field(default_factory=CurvatureParams)
    groups: GroupsParams = field(default_factory=GroupsParams)
    guides: GuidesParams = field(default_factory=GuidesParams)
    plausibility: PlausibilityParams = field(default_factory=PlausibilityParams)
    direction: DirectionParams = field(default_factory=DirectionParams)
    connection: ConnectionParams = field(default_factory=ConnectionParams)
    repulsion: RepulsionParams = field(default_factory=RepulsionParams)
    flowfield: FlowfieldParams = field(default_factory=FlowfieldParams)
    scalp: ScalpParams = field(default_factory=ScalpParams)
    completion: CompletionParams = field(default_factory=CompletionParams)
    containment: ContainmentParams = field(default_factory=ContainmentParams)
    strands: StrandsParams = field(default_factory=StrandsParams)
    output: OutputParams = field(default_factory=OutputParams)

    # ------------------------------------------------------------------ introspection
    @classmethod
    def valid_keys(cls) -> list[str]:
        """All ``stage.key`` names, sorted."""
        keys = []
        for stage in fields(cls):
            for f in fields(stage.default_factory()):  # type: ignore[misc]
                keys.append(f"{stage.name}.{f.name}")
        return sorted(keys)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Nested plain dict ``{stage: {key: value}}`` (TOML- and customLayerData-friendly)."""
        return {s.name: dataclasses.asdict(getattr(self, s.name)) for s in fields(self)}

    # ------------------------------------------------------------------ construction
    def replace(self, values: Mapping[str, Any]) -> "PipelineParams":
        """Return a copy with ``{"stage.key": value}`` applied (values already typed or strings)."""
        per_stage: dict[str, dict[str, Any]] = {}
        for dotted, raw in values.items():
            stage, key, ftype = _lookup(dotted)
            per_stage.setdefault(stage, {})[key] = _coerce(dotted, raw, ftype)
        changes = {s: dataclasses.replace(getattr(self, s), **kv) for s, kv in per_stage.items()}
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_toml(cls, path: str | Path) -> "PipelineParams":
        """Read ``[stage]`` tables of ``key = value`` from a TOML file."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ParamError(f"config file {path} does not exist") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ParamError(f"config file {path} cannot be read: {exc}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ParamError(f"config file {path} is not valid TOML: {exc}") from None
        flat: dict[str, Any] = {}
        for stage, table in data.items():
            if not isinstance(table, dict):
                raise ParamError(f"config file {path}: '{stage}' must be a table like [{stage}]; "
                                 f"valid keys: {', '.join(cls.valid_keys())}")
            for key, value in table.items():
                flat[_renamed(f"{stage}.{key}")] = value
        return cls().replace(flat)


#: keys that moved, old name -> new name (still accepted, with a warning)
RENAMED = {"guides.complete": "completion.enabled", "guides.complete_radius": "completion.radius",
           "guides.field_spacing": "completion.spacing", "guides.field_max_length": "completion.max_length",
           "guides.field_min_length": "completion.min_length"}


def _renamed(dotted: str) -> str:
    new = RENAMED.get(dotted)
    if new is None:
        return dotted
    log.warning("parameter %s is now %s; please use the new name", dotted, new)
    return new


def parse_set_options(items: Iterable[str]) -> dict[str, str]:
    """Parse ``--set stage.key=value`` strings into ``{"stage.key": "value"}``."""
    out: dict[str, str] = {}
    for item in items:
        dotted, sep, value = item.partition("=")
        dotted = _renamed(dotted.strip())
        if not sep or not dotted:
            raise ParamError(f"--set {item!r}: expected stage.key=value, e.g. curvature.threshold=0.002")
        _lookup(dotted)
        out[dotted] = value.strip()
    return out


def load_params(config: str | Path | None = None, sets: Iterable[str] | Mapping[str, Any] = (),
                sculpt: Mapping[str, Any] | None = None) -> tuple[PipelineParams, dict[str, Any]]:
    """The parameters of a run, in increasing precedence: defaults, the TOML ``config``, the
    hair prim's per-sculpt settings (``sculpt``: ``{"stage.key": value}``, None values
    ignored) and ``sets`` (``--set`` strings or a mapping). The one loader the CLI, batch and
    the Python API use.

    Returns
    -------
    params, and the explicitly set keys with their values.
    """
    params = PipelineParams.from_toml(config) if config else PipelineParams()
    if isinstance(sets, Mapping):
        explicit = {_renamed(k): v for k, v in sets.items()}
        for k in explicit:
            _lookup(k)
    else:
        explicit = parse_set_options(sets)
    params = with_sculpt_settings(params, sculpt or {}, explicit)
    return (params.replace(explicit) if explicit else params), explicit


def with_sculpt_settings(params: PipelineParams, sculpt: Mapping[str, Any],
                         explicit: Mapping[str, Any] = ()) -> PipelineParams:
    """The hair prim's per-sculpt settings (``{"stage.key": value}``, None values ignored)
    applied, unless ``--set`` gave the same keys."""
    from_prim = {k: v for k, v in sculpt.items() if v is not None and k not in explicit}
    return params.replace(from_prim) if from_prim else params


def _lookup(dotted: str) -> tuple[str, str, type]:
    stage, _, key = dotted.partition(".")
    stage_fields = {f.name: f for f in fields(PipelineParams)}
    if stage in stage_fields and key:
        for f in fields(stage_fields[stage].default_factory()):  # type: ignore[misc]
            if f.name == key:
                return stage, key, _field_type(f)
    raise ParamError(f"unknown parameter '{dotted}'; valid keys: {', '.join(PipelineParams.valid_keys())}")


def _field_type(f: dataclasses.Field) -> type:
    names = {"float": float, "int": int, "str": str, "bool": bool}
    return names[f.type] if isinstance(f.type, str) else f.type


def _coerce(dotted: str, raw: Any, ftype: type) -> Any:
    if isinstance(raw, str) and ftype is not str:
        text = raw.strip()
        try:
            if ftype is bool:
                lowered = text.lower()
                if lowered not in ("true", "false", "1", "0", "yes", "no", "on", "off"):
                    raise ValueError(text)
                return lowered in ("true", "1", "yes", "on")
            if ftype is int:
                return int(text)
            return float(text)
        except ValueError:
            raise ParamError(f"{dotted} = {raw!r}: expected a {ftype.__name__}") from None
    if ftype is float and isinstance(raw, (int, float)) and not isinstance(raw, bool):
        return float(raw)
    if ftype is int and isinstance(raw, int) and not isinstance(raw, bool):
        return raw
    if isinstance(raw, ftype) and not (ftype is not bool and isinstance(raw, bool)):
        return raw
    raise ParamError(f"{dotted} = {raw!r}: expected a {ftype.__name__}")
