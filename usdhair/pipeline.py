"""The pipeline: read a shot, run the stages in order, write the layer.

This module only orders the stages (each lives in :mod:`usdhair.stages` and works on NumPy
arrays and the one :class:`~usdhair.guides.Guides` record); it times and reports them through
``logging`` and an optional progress callback, and gathers their counts into the run's
summary (``usdhair process --json``). A run that ends with no guide raises
:class:`ProcessingError` saying which stage removed everything and what to try.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping

import numpy as np

from .errors import ProcessingError
from .guides import Guides
from .limits import MemoryBudget
from .params import PipelineParams, load_params, with_sculpt_settings
from .strands import Strands

log = logging.getLogger(__name__)

#: progress(stage_name, index, total) is called before each stage.
Progress = Callable[[str, int, int], None]

STAGES = ("headsdf", "prepare", "curvature", "groups", "guides", "plausibility", "direction", "connection",
          "repulsion", "flowfield", "scalp", "clearance", "containment", "completion", "binding")
#: stages that run only when asked for, after the others
OPTIONAL_STAGES = ("strands",)


class _Timer:
    def __init__(self, progress: Progress | None, optional: int = 0) -> None:
        self.timings: dict[str, float] = {}
        self.progress = progress
        self.total = len(STAGES) + optional  # the optional stages that will run

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        if self.progress is not None:
            self.progress(name, STAGES.index(name) if name in STAGES else len(self.timings), self.total)
        t0 = time.perf_counter()
        yield
        # a stage run twice (containment, before and after completion) counts both runs
        took = time.perf_counter() - t0
        self.timings[name] = self.timings.get(name, 0.0) + took
        log.info("%-13s %7.3f s", name, took)


@dataclass
class Sculpt:
    """What the extraction stages need of a shot (mm, world space)."""

    points: np.ndarray
    triangles: np.ndarray
    gravity: np.ndarray
    parting_points: np.ndarray | None = None


@dataclass
class RunResult:
    """What :func:`run` made.

    Attributes
    ----------
    guides : the final guides (the record the writer writes).
    extracted : the guides from curvature analysis, after §3.5 (before the head stages).
    summary : counts per stage (deterministic); timings : seconds per stage.
    grids : ``{"flow": Vec3SGrid, "headSdf": FloatGrid}`` in mm world space.
    sdf, flow : the head's distance field and the flow field written (``flowfield.written``),
        for sampling.
    params : the parameters used.
    strands : the groom preview's strands (``strands.count`` > 0), or None.
    """

    guides: Guides
    extracted: Guides
    summary: dict[str, Any]
    timings: dict[str, float]
    grids: dict[str, Any] = field(default_factory=dict)
    sdf: Any = None
    flow: Any = None
    params: PipelineParams = field(default_factory=PipelineParams)
    strands: Strands | None = None


def extract(sculpt: Sculpt, p: PipelineParams, timer: _Timer, summary: dict, *, sdf=None, scalp=None) -> tuple[Guides, Any]:
    """§3.1–3.5 (and the preparation before them): guides from curvature analysis, and the
    sculpt's own strand directions (for the flow field)."""
    from .stages.connection import connect_guides, graft_roots
    from .stages.curvature import kept_triangles, vertex_curvature
    from .stages.direction import orient_guides, sculpt_reach
    from .stages.flowfield import SculptLines
    from .stages.groups import strand_groups
    from .stages.guides import extend_along_grooves, extend_roots_to_parting, generate_guides
    from .stages.plausibility import plausible_guides
    from .stages.prepare import prepare_sculpt

    outward = sdf.outward if sdf is not None else None
    with timer.stage("prepare"):
        prep = prepare_sculpt(sculpt.points, sculpt.triangles, p.prepare,
                              outward=outward or (lambda q: q - q.mean(axis=0)))
    summary["prepare"] = prep.summary
    with timer.stage("curvature"):
        curv = vertex_curvature(prep.points, prep.triangles, p.curvature,
                                outward=outward if p.curvature.outer_only else None,
                                off_head=sdf.distance if sdf is not None else None)
        kept = kept_triangles(curv.measure(p.curvature.measure), prep.triangles, threshold=p.curvature.threshold,
                              mask=curv.outer, rule=p.curvature.kept, points=prep.points, averaging=curv.averaging)
        along, strength = curv.along()
        visible = curv.outer if curv.outer is not None else np.ones(len(prep.points), dtype=bool)
        lines = SculptLines(prep.points[visible], along[visible], strength[visible])
    summary["curvature"] = {"kept_triangles": int(kept.sum()), "kept_share": round(float(kept.mean()), 6),
                            "outer_vertices_share": round(float(visible.mean()), 6)}
    with timer.stage("groups"):
        groups = strand_groups(prep.points, prep.triangles, kept, p.groups)
    summary["groups"] = {"found": groups.before, "after_size_filter": groups.after_size,
                         "after_width_filter": groups.count}
    with timer.stage("guides"):
        raw = generate_guides(prep.points, prep.triangles, groups, p.guides, curvature=curv,
                              threshold=p.curvature.threshold, parting_points=sculpt.parting_points)
        raw, extended = extend_along_grooves(raw, prep.points, prep.triangles, curv.measure(p.curvature.measure),
                                             along, outer=curv.outer, threshold=p.curvature.threshold,
                                             length=p.guides.extend, parting_points=sculpt.parting_points,
                                             proximity=prep.proximity)
    summary["guides"] = {"strategy": p.guides.strategy, "count": len(raw), "extended_mm": extended,
                         "chosen": str(raw.kind[0]) if len(raw) else "none"}
    with timer.stage("plausibility"):
        pieces, summary["plausibility"] = plausible_guides(raw, sculpt.gravity, p.plausibility)
    with timer.stage("direction"):
        reach = sculpt_reach(prep.points, scalp.distance) if (scalp is not None and p.direction.method == "flow") else None
        oriented, summary["direction"] = orient_guides(
            pieces, sculpt.gravity, p.direction, parting_points=sculpt.parting_points,
            scalp_distance=scalp.distance if scalp is not None else None, reach=reach)
    with timer.stage("connection"):
        joined, summary["connection"] = connect_guides(
            oriented, p.connection, segment_length=p.plausibility.segment_length, order=p.guides.spline_order,
            smoothing=p.guides.smoothing, flow_direction=_line_sampler(lines) if p.connection.method == "flow" else None,
            lines=lines)
        if scalp is not None:
            joined, grafts = graft_roots(joined, p.connection, scalp_distance=scalp.distance, lines=lines,
                                         segment_length=p.plausibility.segment_length)
            summary["connection"].update(grafts)
    if p.guides.extend > 0 and sculpt.parting_points is not None:
        from .curves import resample

        joined, summary["connection"]["extended_to_parting_mm"] = extend_roots_to_parting(
            joined, prep.points, prep.triangles, sculpt.parting_points, reach=p.guides.extend, stop=PARTING_STOP,
            proximity=prep.proximity)
        joined = joined.replace(curves=[resample(c, p.plausibility.segment_length) for c in joined.curves])
    summary["guides_out"] = len(joined)
    return joined, (prep, lines, reach)


#: roots carried towards the parting stop this far from its painted line (mm)
PARTING_STOP = 2.5


def _line_sampler(lines):
    def sample(q: np.ndarray) -> np.ndarray:
        return lines.directions[lines.tree.query(q)[1]]
    return sample


def attach(guides: Guides, sculpt: Sculpt, prep, lines, shot, p: PipelineParams, timer: _Timer, summary: dict,
           sdf, scalp, budget: MemoryBudget, reach=None) -> tuple[Guides, Any]:
    """§3.6–3.8 and beyond: repulsion, flow field, growth to the scalp, clearance, completion; the
    guides and the flow field to write."""
    from .interop import parting_plane
    from .stages.clearance import clear_head
    from .stages.completion import combing_field, complete_coverage
    from .stages.containment import contain_guides, first_outside
    from .stages.flowfield import flow_field, hair_voxels
    from .stages.repulsion import repulse_guides
    from .stages.scalp import connect_to_scalp
    from .geometry import is_closed
    from .stages.volume import HairVolume, sheet_depth

    seg, order = p.plausibility.segment_length, p.guides.spline_order
    with timer.stage("repulsion"):
        guides, rep = repulse_guides(guides, sdf, p.repulsion, segment_length=seg, order=order)
    summary["repulsion"] = rep.summary()
    with timer.stage("flowfield"):
        if len(guides):
            curves = list(guides.curves)
            vox = hair_voxels(prep.points, prep.triangles, voxel_size=p.flowfield.voxel_size, closed=prep.closed,
                              budget=budget)
            # far from every guide, hair is combed along gravity (up for rising hair)
            comb = sculpt.gravity * (-1.0 if p.direction.flow == "rising" else 1.0)
            flow = flow_field(prep.points, prep.triangles, curves, p.flowfield, closed=prep.closed,
                              budget=budget, lines=lines, voxels=vox, comb=comb, proximity=prep.proximity)
            # Traced through the sculpt's own directions, guides ran worse (tuning seeds: their
            # flow p90 higher on 17 of 22); written, those directions are the better field
            # (the VDB's median error lower on 18 of 22, its p90 on 19, the guides the same).
            wvs = p.flowfield.written_voxel
            # The written field at 2 mm instead of 3: the VDB's median better on 21 of 22
            # tuning shots (p10 7.13° -> 6.71°), the guides the same. Where the sculpt shows
            # no strand it takes the traced field, filtered already: its own Shepard sum and
            # median over 3.4 times the voxels tripled the stage's time for the same figures.
            own_voxels = wvs != p.flowfield.voxel_size
            written = flow if p.flowfield.written_source == p.flowfield.source else flow_field(
                prep.points, prep.triangles, curves, dataclasses.replace(p.flowfield, voxel_size=wvs),
                closed=prep.closed, budget=budget, lines=lines, source=p.flowfield.written_source,
                voxels=hair_voxels(prep.points, prep.triangles, voxel_size=wvs, closed=prep.closed,
                                   budget=budget) if own_voxels else vox,
                # where hair hangs off the head away from every guide, it runs down (for
                # ``rising`` hair the guides' sign holds everywhere)
                hangs=reach.held if (reach is not None and p.direction.flow == "falling") else None,
                down=sculpt.gravity, guide_field=flow if own_voxels else None, comb=comb, proximity=prep.proximity)
        else:
            # no guide to interpolate: comb the sculpt along gravity instead
            flow = written = combing_field(prep.points, prep.triangles, sculpt.gravity, closed=prep.closed,
                                           voxel_size=p.flowfield.voxel_size, flow=p.direction.flow)
    summary["flowfield"] = {"voxels": int(len(flow.index)), "known_voxels": int(flow.known.sum()),
                            "median_replaced": flow.median_replaced, "sculpt_closed": bool(prep.closed),
                            "source": p.flowfield.source if len(guides) else "combing (no guides)",
                            "written": p.flowfield.written_source if len(guides) else "combing (no guides)",
                            "written_median_replaced": written.median_replaced,
                            "written_voxels": int(len(written.index)), "written_voxel_size": float(written.voxel_size)}
    # beyond the scalp an open shell's hair is its sheet, as deep as the hair stands on the head
    # (both volumes: containment and growth hold guides to it, completion's traces stop at it);
    # timed with the scalp stage, whose growth first asks it (two exact closest-point queries
    # of every sculpt vertex: 0.8 s on zoo001's 467k)
    with timer.stage("scalp"):
        depth = sheet_depth(sculpt.points, sdf, scalp, p.containment.sheet_depth) if not prep.closed else None
    summary["sheet_depth_mm"] = None if depth is None else round(depth, 3)
    volume = HairVolume(prep.points, prep.triangles, closed=prep.closed, head=sdf, proximity=prep.proximity,
                        sheet_depth=depth, scalp=scalp)
    # containment holds guides to the sculpt as the artist authored it (what the hair volume
    # is): preparation's remesh moves the surface a little, and beside a hem, where two
    # folds lie almost equally far, the nearest of them can change with it
    same = (prep.triangles.shape == sculpt.triangles.shape and np.array_equal(prep.triangles, sculpt.triangles)
            and np.array_equal(prep.points, sculpt.points))
    authored = volume if same else HairVolume(sculpt.points, sculpt.triangles, closed=is_closed(sculpt.triangles),
                                              head=sdf, sheet_depth=depth, scalp=scalp)
    ungrown = guides
    with timer.stage("scalp"):
        plane = parting_plane(sculpt.parting_points, sculpt.gravity) if p.direction.flow == "falling" else None
        # held to the hair volume that containment holds the guides to
        growth = dict(sdf=sdf, flow=flow, scalp=scalp, params=p.scalp, segment_length=seg,
                      push_offset=p.repulsion.push_offset, parting_plane=plane,
                      volume=authored if p.containment.enabled else None, margin=p.containment.margin)
        guides, conn = connect_to_scalp(guides, **growth)

    def clear(g: Guides) -> Guides:
        return clear_head(g, sdf, p.repulsion, segment_length=seg, order=order)[0]
    with timer.stage("clearance"):
        guides, summary["clearance"] = clear_head(guides, sdf, p.repulsion, segment_length=seg, order=order)
    rescued, cuts = 0, None
    if p.containment.enabled and len(guides):
        # a guide whose growth the scalp stage kept, but that leaves the hair once resampled
        # and cleared off the head, is grown again inside it before containment cuts it
        # (tuning shot zoo001: nine guides of a swept fringe, 6.6 % of its grooves, shared one
        # root path whose second point lay 0.17 mm past the margin, beside the hairline)
        with timer.stage("containment"):
            cuts = first_outside(list(guides.curves), authored, p.containment.margin)
        leaving = np.flatnonzero(cuts >= 0)
        if len(leaving):
            with timer.stage("scalp"):
                again, regrowth = connect_to_scalp(ungrown.select(leaving), **growth, in_hair=True)
            with timer.stage("clearance"):
                again = clear(again)
            with timer.stage("containment"):
                # (a guide not grown again is the one containment judged already)
                inside = regrowth.regrown & (first_outside(list(again.curves), authored, p.containment.margin) < 0)
            guides = guides.put(leaving[inside], again.select(np.flatnonzero(inside)))
            cuts[leaving[inside]] = -1
            rescued = int(inside.sum())
    with timer.stage("containment"):
        guides, summary["containment"] = contain_guides(guides, authored, p.containment, cuts=cuts)
    contained = len(guides)
    with timer.stage("completion"):
        guides, summary["completion"] = complete_coverage(
            guides, flow=flow, sdf=sdf, volume=volume, scalp=scalp, params=p.completion, step=p.scalp.step, segment_length=seg,
            push_offset=p.repulsion.push_offset, attach_distance=p.scalp.attach_distance, clear=clear,
            lines=lines, down=sculpt.gravity if p.direction.flow == "falling" else None)
    with timer.stage("containment"):
        # what completion traced and cleared (after the guides it was given) is held to the
        # same bound; the guides before it are contained already
        traced, after = contain_guides(guides.select(np.arange(contained, len(guides))), authored,
                                       p.containment)
        guides = Guides.concat([guides.select(np.arange(contained)), traced])
    summary["containment"] = {k: v + after[k] for k, v in summary["containment"].items()}
    rd = scalp.distance(guides.roots) if len(guides) else np.zeros(0)
    summary["scalp"] = {**conn.summary(), "regrown_for_containment": rescued,
                        "roots_on_scalp": int(np.sum(rd <= p.scalp.attach_distance)),
                        "roots_on_scalp_share": round(float(np.mean(rd <= p.scalp.attach_distance)) if len(rd) else 0.0, 6)}
    return guides.replace(rootOnScalp=(rd <= p.scalp.attach_distance).astype(np.int64), rootDistance=rd), written


def bind(guides: Guides, shot, sculpt: Sculpt, timer: _Timer, sdf) -> Guides:
    """What groom tools read on each guide: the skin binding, surface UVs, the parting side."""
    from .interop import parting_side, skin_binding

    with timer.stage("binding"):
        # the head's distance field keeps the head as authored (its own triangles, in order)
        skin = skin_binding(guides.roots, shot.head, shot.head_st, proximity=sdf.authored)
        attrs = {"skinprim": skin.face, "skinprimuv": skin.uv}
        if skin.st is not None:
            attrs["surface_uv_coordinate"] = skin.st
        # a guide's side is where most of it lies: its root may sit just across the part
        attrs["region"] = parting_side(np.array([c.mean(axis=0) for c in guides.curves]), sculpt.parting_points,
                                       sculpt.gravity)
        # every documented primvar is written, set or not
        for name in ("connected", "byParting", "rootOnScalp", "steered", "repelled"):
            attrs[name] = guides.get(name)
    return guides.replace(**attrs)


def grow(guides: Guides, shot, sculpt: Sculpt, prep, sdf, scalp, flow, p: PipelineParams, timer: _Timer,
         summary: dict) -> Strands:
    """The groom preview (beyond the paper): dense strands grown from the guides, bound to the
    head as the guides are."""
    from .interop import skin_binding
    from .stages.strands import SculptSurface, grow_strands

    with timer.stage("strands"):
        # rising hair ignores the parting, as its guides do
        parting = sculpt.parting_points if p.direction.flow == "falling" else None
        strands, summary["strands"] = grow_strands(guides, sdf=sdf, scalp=scalp, flow=flow,
                                                   surface=lambda: SculptSurface(prep.points, prep.triangles, sdf=sdf),
                                                   params=p.strands, gravity=sculpt.gravity, parting_points=parting,
                                                   push_offset=p.repulsion.push_offset)
        # every root was sampled on one of the head's own triangles: no search needed
        skin = skin_binding(strands.roots, shot.head, shot.head_st, triangle=strands.root_triangle)
        strands = strands.replace(skinprim=skin.face, skinprimuv=skin.uv, surface_uv=skin.st)
    return strands


def run(shot, p: PipelineParams, *, progress: Progress | None = None, budget: MemoryBudget | None = None) -> RunResult:
    """Every stage on a shot read by :func:`usdhair.usd.reader.read_shot`.

    BLAS runs on one thread: its multi-threaded reductions sum in an order that depends on
    the thread count, which moved guide points by 0.1 mm between a workstation and a Dask
    worker (which sets OMP_NUM_THREADS=1); the same input must give the same bytes anywhere.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        return _run(shot, p, progress=progress, budget=budget)


def _run(shot, p: PipelineParams, *, progress: Progress | None, budget: MemoryBudget | None) -> RunResult:
    from .stages.headsdf import HeadSDF
    from .stages.scalp import Scalp

    budget = budget or MemoryBudget()
    timer = _Timer(progress, optional=int(p.strands.count > 0))
    parting = shot.hair.points[shot.parting] if shot.parting is not None else None
    sculpt = Sculpt(shot.hair.points, shot.hair.triangles, shot.gravity, parting)
    summary: dict[str, Any] = {"hair_triangles": int(len(shot.hair.triangles))}
    with timer.stage("headsdf"):
        sdf = HeadSDF(shot.head.points, shot.head.triangles, region=shot.hair.bounds(), params=p.repulsion,
                      budget=budget, name=shot.head_path)
        scalp = Scalp.build(sdf, shot.head.face_mask_to_triangles(shot.scalp_faces), p.scalp.max_triangle_area)
    summary["headsdf"] = {"holes_closed": sdf.holes_closed, "active_voxels": int(sdf.grid.activeVoxelCount())}
    extracted, (prep, lines, reach) = extract(sculpt, p, timer, summary, sdf=sdf, scalp=scalp)
    if not len(extracted):
        reason = why_empty(summary, p)
        if not p.completion.enabled:
            raise ProcessingError(reason)
        # nothing from curvature analysis: the scalp is covered by traced guides alone
        log.warning("%s; tracing guides from the scalp instead", reason)
        summary["curvature_guides"] = reason
    guides, flow = attach(extracted, sculpt, prep, lines, shot, p, timer, summary, sdf, scalp, budget, reach=reach)
    if not len(guides):
        raise ProcessingError((summary.get("curvature_guides") or "no guides survived fitting to the head")
                              + "; tracing from the scalp through the flow field found no guide either")
    guides = bind(guides, shot, sculpt, timer, sdf)
    strands = grow(guides, shot, sculpt, prep, sdf, scalp, flow, p, timer, summary) if p.strands.count > 0 else None
    summary["largest_allocation"] = {"what": budget.largest[0], "mib": round(budget.largest[1], 1)}
    grids = {"flow": flow.to_grid("flow"), "headSdf": sdf.grid}
    return RunResult(guides, extracted, summary, timer.timings, grids, sdf, flow, p, strands)


def why_empty(summary: Mapping[str, Any], p: PipelineParams) -> str:
    """Which stage removed every guide, and what to try."""
    c, g = summary["curvature"], summary["groups"]
    t = p.curvature.threshold
    # a triangle is kept below the threshold: a higher one keeps more, whatever its sign
    more, fewer = (t / 3, t * 3) if t < 0 else (t * 3, t / 3) if t > 0 else (1e-3, -1e-3)
    if c["kept_triangles"] == 0 or c["kept_share"] < 0.01:
        return (f"no guides: curvature kept {100 * c['kept_share']:.2f}% of the triangles; is the sculpt too "
                f"smooth or too coarse? try --set curvature.threshold={more:g} or "
                f"--set curvature.measure=mean")
    if g["found"] == 0 or g["after_size_filter"] == 0:
        return (f"no guides: none of the {g['found']} groups of kept triangles is {p.groups.min_obb_diagonal:g} mm "
                f"long; try a smaller --set groups.min_obb_diagonal")
    if g["after_width_filter"] == 0:
        return (f"no guides: all {g['after_size_filter']} groups are wider than {p.groups.max_boundary_distance:g} mm "
                f"(the grooves merge into sheets); try --set curvature.threshold={fewer:g}, "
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
    """What :func:`process` did: the output paths and the run."""

    output: Path
    vdb: Path | None
    guides_path: str
    result: RunResult
    shot_summary: dict[str, Any]
    strands_path: str | None = None
    strands_layer: Path | None = None


def _preload_kernels() -> None:
    """Import :mod:`usdhair.kernels` in a thread while the shot is read: loading Numba and the
    compiled loops takes 0.4 s, and reading the stage overlaps 0.3 s of it (measured; much
    of the loading is in LLVM, outside the GIL). A failure is left to the stage that imports
    the module next, which reports it."""
    import sys
    import threading

    if "usdhair.kernels" in sys.modules:
        return

    def load() -> None:
        try:
            from . import kernels  # noqa: F401
        except Exception:  # noqa: BLE001 - re-raised by the importing stage
            pass
    threading.Thread(target=load, name="usdhair-kernels", daemon=True).start()


def process(shot_path: str | Path, *, output: str | Path | None = None, config: str | Path | None = None,
            sets: Mapping[str, Any] | None = None, params: PipelineParams | None = None, hair: str | None = None,
            head: str | None = None, frame: float | None = None, guides_path: str | None = None,
            strands_path: str | None = None, overlay_only: bool = False, progress: Progress | None = None,
            memory_limit_mib: float | None = None) -> ProcessResult:
    """Read a shot, extract guides, fit them to the head, write the layer and the VDB file.

    Parameters
    ----------
    shot_path : the input USD file (never modified).
    output : the layer to write (default ``<shot>.hair.usda`` beside the input).
    config, sets : a TOML file and ``{"stage.key": value}`` overrides (see
        :func:`usdhair.params.load_params`); ``params`` replaces the defaults and the TOML file.
    hair, head, frame, guides_path, strands_path, overlay_only : as the CLI flags.
    memory_limit_mib : the most one grid may take (default: the memory available).
    """
    from .usd.reader import read_shot
    from .usd.writer import check_output_path, default_output, guides_prim_path, strands_prim_path, write_output

    _preload_kernels()
    budget = MemoryBudget(memory_limit_mib)
    t0 = time.perf_counter()
    shot = read_shot(shot_path, hair=hair, head=head, frame=frame)
    out = check_output_path(output or default_output(shot.path), shot.path)
    guides_prim_path(shot, guides_path)  # a bad path is an error now, not after the whole run
    if params is None:
        base, explicit = load_params(config, sets or {})
    else:
        explicit = dict(sets or {})
        base = params.replace(explicit) if explicit else params
    if base.strands.count > 0:
        strands_prim_path(shot, strands_path, guides_path)  # as the guides' path: before the run
    # strands_path only when given: the request of a run without it hashes as it always has
    provenance = request_signature(shot_path, base, hair=hair, head=head, frame=frame, guides_path=guides_path,
                                   overlay_only=overlay_only, **({"strands_path": strands_path} if strands_path else {}))
    p = with_sculpt_settings(base, {"direction.flow": shot.flow, "direction.parting_influence": shot.parting_influence},
                             explicit)
    read_time = time.perf_counter() - t0
    res = run(shot, p, progress=progress, budget=budget)
    res.timings = {"read": read_time, **res.timings}
    t1 = time.perf_counter()
    written = write_output(shot, res.guides, output=out, grids=res.grids, params=p, guides_path=guides_path,
                           overlay_only=overlay_only, summary=res.summary, provenance=provenance,
                           strands=res.strands, strands_path=strands_path)
    res.timings["write"] = time.perf_counter() - t1
    return ProcessResult(written.layer, written.vdb, written.guides_path, res, shot.summary(), written.strands_path,
                         written.strands_layer)
