"""The pipeline: read a shot, run the stages in the paper's order, write the layer.

Each stage is timed and reported through ``logging`` and an optional progress callback;
counts per stage form the run's summary (``usdhair process --json``). A run that ends with no
guide raises :class:`ProcessingError` saying which stage removed everything and what to try.
"""

from __future__ import annotations

import logging
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping

import numpy as np

from .errors import ProcessingError
from .params import PipelineParams
from .stages.connection import connect_guides
from .stages.curvature import kept_triangles, vertex_curvature
from .stages.direction import orient_guides
from .stages.groups import strand_groups
from .stages.guides import generate_guides
from .stages.plausibility import plausible_guides

log = logging.getLogger(__name__)

#: progress(stage_name, index, total) is called before each stage.
Progress = Callable[[str, int, int], None]

STAGES = ("curvature", "groups", "guides", "plausibility", "direction", "connection")
HEAD_STAGES = ("headsdf", "repulsion", "flowfield", "scalp", "clearance", "completion")


@dataclass
class GuideResult:
    """Guides extracted from a sculpt.

    Attributes
    ----------
    curves : (K_i, 3) polylines in mm, world space, root first, ``segment_length`` apart.
    primvars : per-guide arrays (``guideId``, ``strategy``, ``connected``, ``byParting``).
    summary : counts per stage (deterministic).
    timings : seconds per stage.
    params : the parameters used (after per-sculpt attributes).
    extracted : after :func:`process`, the guides as §3.5 left them, before the head stages.
    """

    curves: list[np.ndarray]
    primvars: dict[str, np.ndarray]
    summary: dict[str, Any]
    timings: dict[str, float] = field(default_factory=dict)
    params: PipelineParams = field(default_factory=PipelineParams)
    extracted: list[np.ndarray] | None = None


class _Timer:
    def __init__(self, progress: Progress | None, total: int) -> None:
        self.timings: dict[str, float] = {}
        self.progress = progress
        self.total = total

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        if self.progress is not None:
            self.progress(name, len(self.timings), self.total)
        t0 = time.perf_counter()
        yield
        self.timings[name] = time.perf_counter() - t0
        log.info("%-13s %7.3f s", name, self.timings[name])


def sculpt_params(params: PipelineParams, *, flow: str | None, parting_influence: float | None,
                  explicit: Mapping[str, Any] = ()) -> PipelineParams:
    """Apply the hair prim's per-sculpt attributes unless ``--set`` gave the same keys."""
    changes: dict[str, Any] = {}
    if flow is not None and "direction.flow" not in explicit:
        changes["direction.flow"] = flow
    if parting_influence is not None and "direction.parting_influence" not in explicit:
        changes["direction.parting_influence"] = parting_influence
    return params.replace(changes) if changes else params


def extract_guides(points: np.ndarray, triangles: np.ndarray, *, gravity: np.ndarray,
                   parting_points: np.ndarray | None = None, params: PipelineParams | None = None,
                   progress: Progress | None = None) -> GuideResult:
    """Run §3.1–3.5 on a hair mesh.

    Parameters
    ----------
    points : (N, 3) mm, world space.
    triangles : (M, 3).
    gravity : (3,) unit vector.
    parting_points : (P, 3) mm points of the painted parting, or None.
    params : pipeline parameters (defaults: the paper's).
    """
    p = params or PipelineParams()
    timer = _Timer(progress, len(STAGES))
    summary: dict[str, Any] = {"hair_triangles": int(len(triangles))}
    with timer.stage("curvature"):
        curv = vertex_curvature(points, triangles)
        kept = kept_triangles(curv.measure(p.curvature.measure), triangles, threshold=p.curvature.threshold)
    summary["curvature"] = {"kept_triangles": int(kept.sum()), "kept_share": round(float(kept.mean()), 6)}
    with timer.stage("groups"):
        groups = strand_groups(points, triangles, kept, min_obb_diagonal=p.groups.min_obb_diagonal,
                               max_boundary_distance=p.groups.max_boundary_distance)
    summary["groups"] = {"found": groups.before, "after_size_filter": groups.after_size,
                         "after_width_filter": groups.count}
    with timer.stage("guides"):
        raw = generate_guides(points, triangles, groups, strategy=p.guides.strategy,
                              order=p.guides.spline_order, smoothing=p.guides.smoothing,
                              centring=p.guides.centring)
        dense = [g.spline.evaluate(np.linspace(0, 1, max(16, int(g.spline.length_estimate() * 2)))) for g in raw]
    summary["guides"] = {"strategy": p.guides.strategy, "count": len(raw),
                         "chosen": raw[0].strategy if raw else "none"}
    with timer.stage("plausibility"):
        pieces, source, splits = plausible_guides(
            dense, gravity, segment_length=p.plausibility.segment_length,
            min_extrema_distance=p.plausibility.min_extrema_distance,
            min_guide_length=p.plausibility.min_guide_length)
    summary["plausibility"] = {"splits": splits, "pieces": len(pieces)}
    with timer.stage("direction"):
        oriented, by_parting = orient_guides(
            pieces, gravity, parting_points=parting_points, flow=p.direction.flow,
            parting_influence=p.direction.parting_influence)
    summary["direction"] = {"rooted_by_parting": int(by_parting.sum()),
                            "rooted_by_gravity": int((~by_parting).sum()), "flow": p.direction.flow}
    with timer.stage("connection"):
        conn = connect_guides(oriented, max_end_distance=p.connection.max_end_distance,
                              end_points=p.connection.end_points, max_rms=p.connection.max_rms,
                              segment_length=p.plausibility.segment_length, order=p.guides.spline_order,
                              smoothing=p.guides.smoothing)
    summary["connection"] = {"candidates": conn.candidates, "connections": conn.links}
    curves = conn.guides
    summary["guides_out"] = len(curves)
    if not curves:
        raise ProcessingError(_why_empty(summary, p))
    strategy_of = np.array([raw[source[m[0]]].strategy for m in conn.members])
    primvars = {
        "guideId": np.arange(len(curves), dtype=np.int64),
        "strategy": strategy_of,
        "connected": conn.connected.astype(np.int64),
        "byParting": np.array([bool(by_parting[m[0]]) for m in conn.members], dtype=np.int64),
    }
    return GuideResult(curves, primvars, summary, timer.timings, p)


@dataclass
class HeadResult:
    """Guides fitted to the head (§3.6–3.8).

    Attributes
    ----------
    curves : (K_i, 3) polylines, mm, root on the scalp first.
    primvars : per-guide ``rootOnScalp``, ``steered``, ``repelled``.
    summary, timings : per stage.
    grids : ``{"flow": Vec3SGrid, "headSdf": FloatGrid}`` in mm world space.
    sdf, flow : the fields, for sampling.
    traced : guides added at the end by coverage completion (the last ``traced`` curves).
    """

    curves: list[np.ndarray]
    primvars: dict[str, np.ndarray]
    summary: dict[str, Any]
    timings: dict[str, float]
    grids: dict[str, Any]
    sdf: Any = None
    flow: Any = None
    traced: int = 0


def attach_to_head(curves: list[np.ndarray], *, head_points: np.ndarray, head_triangles: np.ndarray,
                   scalp_triangles: np.ndarray, hair_points: np.ndarray, hair_triangles: np.ndarray,
                   params: PipelineParams | None = None, progress: Progress | None = None,
                   parting_points: np.ndarray | None = None, gravity: np.ndarray | None = None) -> HeadResult:
    """Run §3.6–3.8: repulsion from the head SDF, the flow field, growth to the scalp.

    Parameters
    ----------
    curves : (K_i, 3) guides in mm, root first (from :func:`extract_guides`).
    head_points, head_triangles : the head mesh, mm (may be open).
    scalp_triangles : (M,) bool over ``head_triangles``.
    hair_points, hair_triangles : the sculpt (voxelised for the flow field).
    parting_points, gravity : with both, growth keeps each guide on its side of the part.
    """
    from .stages.flowfield import flow_field
    from .stages.groups import boundary_vertices
    from .stages.headsdf import HeadSDF
    from .stages.repulsion import repulse_guides
    from .stages.scalp import connect_to_scalp, scalp_point_cloud

    p = params or PipelineParams()
    timer = _Timer(progress, len(HEAD_STAGES))
    summary: dict[str, Any] = {}
    with timer.stage("headsdf"):
        sdf = HeadSDF(head_points, head_triangles, voxel_size=p.repulsion.voxel_size,
                      half_width=p.repulsion.half_width)
        # The patches that close the head's holes are never scalp.
        scalp_closed = np.concatenate([np.asarray(scalp_triangles, dtype=bool),
                                       np.zeros(len(sdf.triangles) - len(head_triangles), dtype=bool)])
    summary["headsdf"] = {"holes_closed": sdf.holes_closed, "active_voxels": int(sdf.grid.activeVoxelCount())}
    with timer.stage("repulsion"):
        rep = repulse_guides(curves, sdf, push_offset=p.repulsion.push_offset,
                             segment_length=p.plausibility.segment_length, order=p.guides.spline_order)
    summary["repulsion"] = {"guides_moved": int(rep.moved.sum()), "control_points_moved": rep.control_points_moved,
                            "points_projected": rep.points_projected,
                            "max_penetration_mm": round(rep.max_penetration_before, 4)}
    with timer.stage("flowfield"):
        closed = len(boundary_vertices(hair_triangles)) == 0
        if rep.guides:
            flow = flow_field(hair_points, hair_triangles, rep.guides, closed=closed,
                              voxel_size=p.flowfield.voxel_size, shepard_power=p.flowfield.shepard_power,
                              shepard_neighbours=p.flowfield.shepard_neighbours,
                              median_radius=p.flowfield.median_radius, median_angle=p.flowfield.median_angle)
        else:
            # no guide to interpolate: comb the sculpt along gravity instead
            from .stages.tracing import combing_field

            flow = combing_field(hair_points, hair_triangles, gravity if gravity is not None else np.array([0, -1.0, 0]),
                                 closed=closed, voxel_size=p.flowfield.voxel_size, flow=p.direction.flow)
    summary["flowfield"] = {"voxels": int(len(flow.index)), "known_voxels": int(flow.known.sum()),
                            "median_replaced": flow.median_replaced, "sculpt_closed": bool(closed),
                            "source": "guides" if rep.guides else "combing (no guides)"}
    with timer.stage("scalp"):
        from .interop import parting_plane

        cloud = scalp_point_cloud(sdf.points, sdf.triangles, scalp_closed, max_triangle_area=p.scalp.max_triangle_area)
        plane = parting_plane(parting_points, gravity) if (gravity is not None and p.direction.flow == "falling") else None
        sc = connect_to_scalp(rep.guides, sdf=sdf, flow=flow, scalp_points=cloud, scalp_triangle=scalp_closed,
                              rate=p.scalp.rate, step=p.scalp.step, max_growth=p.scalp.max_growth,
                              segment_length=p.plausibility.segment_length, push_offset=p.repulsion.push_offset,
                              parting_plane=plane)
    with timer.stage("clearance"):
        # Growth and steering may graze the head: push out whatever entered, roots excepted.
        final = repulse_guides(sc.guides, sdf, push_offset=p.repulsion.push_offset,
                               segment_length=p.plausibility.segment_length, order=p.guides.spline_order,
                               keep_first=True)
    guides_out = list(final.guides)
    on_scalp, steered, repelled = sc.on_scalp, sc.steered, rep.moved | final.moved
    added = 0
    with timer.stage("completion"):
        if p.guides.complete:
            from .stages.tracing import bare_seeds, trace_from_scalp

            seeds = bare_seeds(cloud, np.array([g[0] for g in guides_out]).reshape(-1, 3),
                               spacing=p.guides.field_spacing, radius=p.guides.complete_radius)
            traced = trace_from_scalp(seeds, flow=flow, sdf=sdf, step=p.scalp.step,
                                      max_length=p.guides.field_max_length, min_length=p.guides.field_min_length,
                                      push_offset=p.repulsion.push_offset, segment_length=p.plausibility.segment_length)
            # the same clearance as for grown guides: every point outside the head's field
            cleared = repulse_guides(traced.guides, sdf, push_offset=p.repulsion.push_offset,
                                     segment_length=p.plausibility.segment_length, order=p.guides.spline_order,
                                     keep_first=True).guides if traced.guides else []
            # a seed where the 1 mm field cannot resolve the scalp (an ear's thin rim) can leave
            # a stub inside: traced guides are extra coverage, such ones are dropped
            ok = [bool(np.all(sdf.distance(g[1:]) >= 0)) for g in cleared]
            dropped_inside = int(len(ok) - sum(ok))
            cleared = [g for g, keep in zip(cleared, ok) if keep]
            added = len(cleared)
            if added:
                guides_out += cleared
                # seeded on the subdivided scalp, kept where they are by the clearance
                on_scalp = np.concatenate([on_scalp, np.ones(added, dtype=bool)])
                steered = np.concatenate([steered, np.zeros(added, dtype=bool)])
                repelled = np.concatenate([repelled, np.zeros(added, dtype=bool)])
            summary["completion"] = {"bare_seeds": int(len(seeds)), "traced": added,
                                     "dropped_short": traced.dropped_short, "dropped_inside": dropped_inside}
        else:
            summary["completion"] = {"bare_seeds": 0, "traced": 0, "dropped_short": 0, "dropped_inside": 0}
    n = len(guides_out)
    summary["scalp"] = {"scalp_points": sc.scalp_points, "roots_on_scalp": int(on_scalp.sum()),
                        "roots_on_scalp_share": round(float(on_scalp.mean()) if n else 0.0, 6),
                        "steered": int(steered.sum()),
                        "growth_p50_mm": round(float(np.median(sc.grown_length)) if len(sc.grown_length) else 0.0, 3)}
    summary["clearance"] = {"guides_moved": int(final.moved.sum()), "points_inside_after": final.inside_after,
                            "guides_truncated": final.truncated}
    primvars = {"rootOnScalp": on_scalp.astype(np.int64), "steered": steered.astype(np.int64),
                "repelled": repelled.astype(np.int64)}
    grids = {"flow": flow.to_grid("flow"), "headSdf": sdf.grid}
    return HeadResult(guides_out, primvars, summary, timer.timings, grids, sdf, flow, added)


def _why_empty(summary: Mapping[str, Any], p: PipelineParams) -> str:
    c, g = summary["curvature"], summary["groups"]
    if c["kept_triangles"] == 0 or c["kept_share"] < 0.01:
        return (f"no guides: curvature kept {100 * c['kept_share']:.2f}% of the triangles; is the sculpt too "
                f"smooth or too coarse? try --set curvature.threshold={p.curvature.threshold * 3:g} or "
                f"--set curvature.measure=mean")
    if g["found"] == 0 or g["after_size_filter"] == 0:
        return (f"no guides: none of the {g['found']} groups of kept triangles is {p.groups.min_obb_diagonal:g} mm "
                f"long; try a smaller --set groups.min_obb_diagonal")
    if g["after_width_filter"] == 0:
        return (f"no guides: all {g['after_size_filter']} groups are wider than {p.groups.max_boundary_distance:g} mm "
                f"(the grooves merge into sheets); try --set curvature.threshold={p.curvature.threshold / 3:g}, "
                f"--set curvature.measure=mean or a larger groups.max_boundary_distance")
    return (f"no guides: {summary['guides']['count']} guide(s) were made but none is longer than "
            f"{p.plausibility.min_guide_length:g} mm after splitting; try a smaller plausibility.min_guide_length")


def request_signature(shot_path: str | Path, params: PipelineParams, **options: Any) -> dict[str, str]:
    """Hashes that say whether an output is up to date: of the input layer's bytes, and of the
    request (parameters before per-sculpt attributes, flags, usdhair version). Recorded in the
    output's customLayerData; ``usdhair batch`` skips a shot whose output has the same ones.
    Only the input's root layer is hashed: an edit to a layer it references is not seen."""
    import hashlib
    import json

    from . import __version__

    data = Path(shot_path).read_bytes()
    request = json.dumps({"params": params.to_dict(), "options": {k: options[k] for k in sorted(options)},
                          "version": __version__}, sort_keys=True, default=str)
    return {"input_sha256": hashlib.sha256(data).hexdigest(),
            "request_sha256": hashlib.sha256(request.encode()).hexdigest()}


@dataclass
class ProcessResult:
    """What :func:`process` did: the output paths and the extraction result."""

    output: Path
    vdb: Path | None
    guides_path: str
    result: GuideResult
    shot_summary: dict[str, Any]
    head: HeadResult | None = None


def process(shot_path: str | Path, *, output: str | Path | None = None, params: PipelineParams | None = None,
            sets: Mapping[str, Any] | None = None, hair: str | None = None, head: str | None = None,
            frame: float | None = None, guides_path: str | None = None, overlay_only: bool = False,
            progress: Progress | None = None) -> ProcessResult:
    """Read a shot, extract guides, fit them to the head, write the layer and the VDB file.

    Parameters
    ----------
    shot_path : the input USD file (never modified).
    output : the layer to write (default ``<shot>.hair.usda`` beside the input).
    params : base parameters (default: the paper's); ``sets`` (``{"stage.key": value}``) are
        applied on top and win over the hair prim's per-sculpt attributes.
    hair, head, frame, guides_path, overlay_only : as the CLI flags.
    """
    from .usd.reader import read_shot
    from .usd.writer import Guides, check_output_path, default_output, write_output

    base = params or PipelineParams()
    explicit = dict(sets or {})
    if explicit:
        base = base.replace(explicit)
    t0 = time.perf_counter()
    shot = read_shot(shot_path, hair=hair, head=head, frame=frame)
    out = check_output_path(output or default_output(shot.path), shot.path)
    provenance = request_signature(shot_path, base, hair=hair, head=head, frame=frame, guides_path=guides_path,
                                   overlay_only=overlay_only)
    read_time = time.perf_counter() - t0
    p = sculpt_params(base, flow=shot.flow, parting_influence=shot.parting_influence, explicit=explicit)
    parting_pts = shot.hair.points[shot.parting] if shot.parting is not None else None
    try:
        result = extract_guides(shot.hair.points, shot.hair.triangles, gravity=shot.gravity,
                                parting_points=parting_pts, params=p, progress=progress)
        empty_reason = None
    except ProcessingError as exc:
        if not p.guides.complete:
            raise
        # nothing from curvature analysis: the scalp is covered by traced guides alone
        log.warning("%s; tracing guides from the scalp instead", exc)
        empty_reason = str(exc)
        result = GuideResult([], {"guideId": np.zeros(0, dtype=np.int64), "strategy": np.zeros(0, dtype="<U8"),
                                  "connected": np.zeros(0, dtype=np.int64), "byParting": np.zeros(0, dtype=np.int64)},
                             {"hair_triangles": int(len(shot.hair.triangles)), "curvature_guides": empty_reason},
                             {}, p)
    head = attach_to_head(result.curves, head_points=shot.head.points, head_triangles=shot.head.triangles,
                          scalp_triangles=shot.head.face_mask_to_triangles(shot.scalp_faces),
                          hair_points=shot.hair.points, hair_triangles=shot.hair.triangles, params=p,
                          progress=progress, parting_points=parting_pts, gravity=shot.gravity)
    if not head.curves:
        raise ProcessingError((empty_reason or "no guides survived fitting to the head")
                              + "; tracing from the scalp through the flow field found no guide either")
    result.extracted = result.curves
    base_pv = result.primvars
    if head.traced:
        k = head.traced
        base_pv = {"strategy": np.concatenate([base_pv["strategy"].astype(object), np.array(["field"] * k, dtype=object)]),
                   "connected": np.concatenate([base_pv["connected"], np.zeros(k, dtype=np.int64)]),
                   "byParting": np.concatenate([base_pv["byParting"], np.zeros(k, dtype=np.int64)])}
    base_pv["guideId"] = np.arange(len(head.curves), dtype=np.int64)
    result.curves = head.curves
    result.primvars = {**base_pv, **head.primvars}
    result.summary = {**result.summary, **head.summary}
    result.timings = {"read": read_time, **result.timings, **head.timings}
    from .interop import parting_side, skin_binding

    roots = np.array([c[0] for c in result.curves])
    skin = skin_binding(roots, shot.head, head.sdf.proximity, shot.head_st)
    dcc = {"skinprim": skin.face, "skinprimuv": skin.uv}
    if skin.st is not None:
        dcc["surface_uv_coordinate"] = skin.st
    # a guide's side is where most of it lies: its root may sit just across the part
    result.primvars["region"] = parting_side(np.array([c.mean(axis=0) for c in result.curves]), parting_pts,
                                             shot.gravity)
    t1 = time.perf_counter()
    written = write_output(shot, Guides(result.curves, result.primvars, dcc), output=out, grids=head.grids,
                           params=p.to_dict(), guides_path=guides_path, overlay_only=overlay_only,
                           summary=result.summary, provenance=provenance)
    result.timings["write"] = time.perf_counter() - t1
    return ProcessResult(written.layer, written.vdb, written.guides_path, result, shot.summary(), head)

