#!/usr/bin/env python3
"""The sculpt zoo: seeded sculpted-hair shots with ground truth, to measure guides honestly.

Each seed gives one shot (two for a *pair* seed: the same sculpt at 50k and at 1M
triangles). Features are drawn per seed, in strata: within a block of seeds (1–20 for
tuning, 101–140 for validation, 901–999 for tests) every value of every feature below is
given to the same number of seeds (± 1), in an order shuffled per feature, so that each value
appears in at least 3 of the 40 validation shots. Nothing here is shaped so that a method
succeeds: the features are the things real sculpts do.

Features (``features(seed)``):

* ``head``: the procedural head or a real one from ``../shared/data`` (see
  :mod:`zoolib.heads`: real size, canonical frame, the scalp by one geometric rule); the
  sculpt is modelled on a smoothed copy, the stage gets the original.
* ``shell``: ``closed`` (grooved outer shell, inner shell, hem) or ``open`` (one sheet).
* ``hem``: ``fold`` (grooves run into the fold, no cap), ``curl`` (the hem curls under, the
  grooves go on round its outside), ``fade`` (a soft hairline: the grooves fade out).
* ``layout``: ``whorl`` (crown whorl), ``centre_part``, ``side_part`` (painted parting line),
  ``ponytail`` (pulled back to a tie point, with a grooved tube), ``fringe_forward`` (a whorl
  whose front hair falls forward over the forehead), ``swept_fringe`` (a side part with a
  fringe lobe swept across the forehead, lying over the side grooves).
* ``length``: ``short`` (to the hairline), ``bob`` (the back and sides hang 60–110 mm below
  the widest line of the head), ``long`` (150–260 mm, to the shoulders at most).
* ``shape``: ``straight``, ``wavy`` (waves of 1–4 mm, 40–80 mm long) or ``curly`` (4–6 mm,
  25–35 mm; the amplitude is lowered where the wave would turn tighter than the groove's
  half-width or three mesh edges: no groove turns tighter than its own width); ``interrupted`` (grooves break off for 6–15 mm and resume); ``merge`` (grooves
  that converge or emerge join their neighbour in a Y instead of ending free).
* grooves: depth 1–4 mm and width 4–15 mm (never under 3.6 mesh edges), varying along each
  groove (±25 %) and between grooves; ``jitter``: 0.1–0.3 mm of noise on every vertex.
* ``triangles``: 30k to 2M (raised where a long style's area would need edges over 3.5 mm:
  a sculpt has the polygons its grooves need); ``faces``: ``tri``, ``quad`` or ``ngon`` (quads with some
  hexagons and triangles); ``triangulation``: ``even`` or ``uneven`` (vertices slid within
  the surface by up to 30 % of an edge).
* stage conventions: ``up`` Y or Z, ``units`` mm, cm or m, ``xform`` (none, a translate, or a
  rotate and a 0.5 scale on the ancestor), ``scalp`` (GeomSubset or primvar), ``parting``
  (primvar or GeomSubset), ``discovery`` (HairSculptAPI with its head relationship, or names).

Truth (``<name>.truth.npz``, world millimetres of the stage, root first; a zip of ``.npy``
arrays and ``meta.json``):

* ``visible_points`` (P, 3), ``visible_counts`` (V,), ``visible_strand`` (V,): polylines,
  0.5 mm apart, where a strand's groove is visible: at least 0.5 mm deep relative to its
  crests, on faces turned away from the head (round a curled hem's outside too), and not
  covered by another piece (a fringe lobe over side hair, the main shell over a ponytail's
  start). A strand may have several visible pieces (interruptions).
* ``whole_points``, ``whole_counts`` (S,): per strand, a straight segment from its root on the
  scalp (the scalp point nearest the groove's start) to the groove's start, then the groove
  line including where it fades, and round the hem where the groove goes on there.
* ``strand_layer`` (S,): a strand of a higher layer lies over any strand of a lower one where
  they overlap (the swept fringe is layer 1, everything else 0).
* ``head_points`` (N, 3), ``head_counts``, ``head_indices``: the head as authored (world mm);
  ``scalp_faces`` (F,) bool.
* ``meta.json``: the features, the stage's prim paths and units, the groove spacing.

Usage::

    python samples/zoo.py --seeds 1,2,3 --out /tmp/zoo [--data ../shared/data] [--max-triangles N]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from zoolib.heads import HEAD_NAMES, directions, hairline_height, load_head  # noqa: E402
from zoolib.sculpt import (SAMPLE, GrooveSet, GrooveStyle, Piece, build_grooves, hem_tail,  # noqa: E402
                           main_piece, ponytail, smoothstep, tube_grooves, tube_piece)
from zoolib.stage import Conventions, to_world, write_stage, write_truth  # noqa: E402
from zoolib.strands import Layout, even_strands, hairline_seeds  # noqa: E402
from zoolib.surface import PHI, BaseSurface, chart_point, chart_polar, mesh_chart, smooth_periodic  # noqa: E402

DEFAULT_DATA = HERE.parent.parent / "shared" / "data"

FEATURES: dict[str, tuple] = {
    "head": HEAD_NAMES,
    "shell": ("closed", "open"),
    "hem": ("fold", "curl", "fade"),
    "layout": ("whorl", "centre_part", "side_part", "ponytail", "fringe_forward", "swept_fringe"),
    "length": ("short", "bob", "long"),
    "shape": ("straight", "wavy", "curly"),
    "interrupted": (False, True),
    "merge": (False, True),
    "jitter": (0.1, 0.2, 0.3),
    "triangles": (30000, 50000, 100000, 200000, 500000, 1000000, 2000000),
    "faces": ("tri", "quad", "ngon"),
    "triangulation": ("even", "uneven"),
    "up": ("Y", "Z"),
    "units": ("mm", "cm", "m"),
    "xform": ("none", "translate", "rotate_scale"),
    "scalp": ("subset", "primvar"),
    "parting": ("primvar", "subset"),
    "discovery": ("schema", "names"),
}
BLOCKS = {"tuning": (1, 20), "validation": (101, 140), "tests": (901, 999)}
#: seeds whose sculpt is also made at a second resolution, per block (index in the block)
PAIR_EVERY = 10
PAIR_TRIANGLES = (50000, 1000000)
#: mm; the triangle count is raised where the hair's area would need longer edges
MAX_EDGE = 3.5


def _block(seed: int) -> tuple[str, int, int] | None:
    for name, (lo, hi) in BLOCKS.items():
        if lo <= seed <= hi:
            return name, seed - lo, hi - lo + 1
    return None


def features(seed: int, overrides: dict | None = None) -> dict:
    """The features of a seed's shot (deterministic; see the module docstring)."""
    blk = _block(seed)
    out: dict = {"seed": seed}
    for k, (name, values) in enumerate(FEATURES.items()):
        if blk is None:
            out[name] = values[np.random.default_rng([seed, k]).integers(len(values))]
            continue
        bname, i, n = blk
        perm = np.random.default_rng([sum(map(ord, bname)), k]).permutation(n)
        out[name] = values[int(perm[i]) % len(values)]
    out["pair"] = blk is not None and blk[1] % PAIR_EVERY == PAIR_EVERY // 2
    # combinations that a sculpt cannot have
    if out["layout"] == "ponytail":
        out["length"] = "short"
    if out["pair"]:
        out["triangles"] = PAIR_TRIANGLES[0]
    for key in ("interrupted", "merge", "pair"):
        out[key] = bool(out[key])
    out["jitter"] = float(out["jitter"])
    out["triangles"] = int(out["triangles"])
    out.update(overrides or {})
    return out


def shot_names(seed: int, feats: dict) -> list[tuple[str, int]]:
    """(name, triangles) of the shots a seed gives."""
    name = f"zoo{seed:03d}"
    if feats.get("pair"):
        return [(name, PAIR_TRIANGLES[0]), (name + "_hires", PAIR_TRIANGLES[1])]
    return [(name, feats["triangles"])]


# --------------------------------------------------------------------------- the shell
def _hairline_psi(head, extra_mm: float = 0.0) -> np.ndarray:
    """Per degree of azimuth, the polar angle of the hairline (+ ``extra_mm`` below it) on
    the smoothed head."""
    psi = np.linspace(0.0, math.pi, 3000)
    P, F = np.meshgrid(psi, PHI, indexing="ij")
    d = directions(P, F).reshape(-1, 3)
    y = (head.radial(d) * d[:, 1]).reshape(P.shape)
    target = head.eye_y + hairline_height(PHI) - extra_mm
    return psi[np.argmax(y < target[None, :], axis=0)]


def _level_psi(head, height: float) -> np.ndarray:
    psi = np.linspace(0.0, math.pi, 3000)
    P, F = np.meshgrid(psi, PHI, indexing="ij")
    d = directions(P, F).reshape(-1, 3)
    y = (head.radial(d) * d[:, 1]).reshape(P.shape)
    return psi[np.argmax(y < height, axis=0)]


@dataclass
class ShellSpec:
    gap: float
    thickness: float
    curl_radius: float
    hem: str
    closed: bool
    part: np.ndarray | None  # (2, 2) chart segment
    part_depth: float
    part_width: float


def _height_fn(spec: ShellSpec, psi_end: np.ndarray):
    end = _periodic(psi_end)

    def boundary_mm(c: np.ndarray) -> np.ndarray:
        psi, phi = chart_polar(c)
        return (end(phi) - psi) * 95.0

    def thickness(c: np.ndarray) -> np.ndarray:
        t = np.full(len(np.atleast_2d(c)), spec.thickness)
        if spec.hem == "curl" and spec.closed:
            grow = smoothstep(1.0 - boundary_mm(c) / 30.0)
            t = t + (2 * spec.curl_radius - spec.thickness) * grow
        return t

    def height(c: np.ndarray) -> np.ndarray:
        c = np.atleast_2d(c)
        h = spec.gap + thickness(c)
        if spec.part is not None:
            a, b = spec.part
            ab = b - a
            t = np.clip(((c - a) @ ab) / (ab @ ab), 0.0, 1.0)
            d = np.linalg.norm(c - (a + t[:, None] * ab), axis=1) * 100.0
            h = h - spec.part_depth * np.cos(0.5 * math.pi * np.clip(d / spec.part_width, 0, 1)) ** 2
        return h
    return height, thickness, boundary_mm


def _periodic(values):
    from zoolib.surface import periodic

    return periodic(values)


def region(head, f: dict, rng: np.random.Generator, spec: ShellSpec):
    """The main piece's base surface: its boundary from the hairline and the length."""
    hl = _hairline_psi(head) + 4.0 / 95.0
    end = hl.copy()
    front = np.abs(PHI) < math.radians(55)
    if f["layout"] in ("fringe_forward",):
        brow = _level_psi(head, head.eye_y + rng.uniform(18.0, 30.0))
        w = smoothstep((math.radians(60) - np.abs(PHI)) / math.radians(25))
        end = hl * (1 - w) + brow * w
    height, thickness, boundary_mm = _height_fn(spec, end)
    surface = BaseSurface(head, height, smooth_periodic(end, 3.0))
    if f["length"] in ("bob", "long"):
        L = rng.uniform(60.0, 110.0) if f["length"] == "bob" else rng.uniform(150.0, 260.0)
        psi_w = surface._psi_w
        k = surface._k_w
        hang = psi_w + _floor_limited(head, surface, L) / k
        a = np.abs(PHI)
        w = smoothstep((a - math.radians(50)) / math.radians(30))
        end = end * (1 - w) + np.maximum(hang, end) * w
        end = smooth_periodic(end, 4.0)
        height, thickness, boundary_mm = _height_fn(spec, end)
        surface = BaseSurface(head, height, end, hang=True)
    return surface, thickness, boundary_mm


def _floor_limited(head, surface: BaseSurface, L: float) -> np.ndarray:
    """Per azimuth, the hang length: ``L`` unless the head (shoulders) lies under the curtain."""
    top = surface._top
    rho_c = np.hypot(top[:, 0], top[:, 2])
    hp = head.points
    az = np.arctan2(hp[:, 0], hp[:, 2])
    rho = np.hypot(hp[:, 0], hp[:, 2])
    out = np.full(360, L)
    for j, phi in enumerate(PHI):
        near = (np.abs(np.angle(np.exp(1j * (az - phi)))) < math.radians(6)) & (rho > rho_c[j] - 12.0) \
            & (hp[:, 1] < top[j, 1] - 20.0)
        if near.any():
            out[j] = min(L, max(20.0, top[j, 1] - hp[near, 1].max() - 15.0))
    return smooth_periodic(out, 3.0)


def layout_for(f: dict, head, rng: np.random.Generator) -> tuple[Layout, np.ndarray | None]:
    """The flow layout and the parting segment (chart), if any."""
    hl = _hairline_psi(head)
    if f["layout"] in ("whorl", "fringe_forward"):
        origin = np.array([rng.uniform(-0.08, 0.08), -rng.uniform(0.15, 0.35)])
        return Layout("whorl", origin, twist=rng.choice([-1, 1]) * rng.uniform(0.3, 0.9)), None
    if f["layout"] == "ponytail":
        return Layout("tie", np.array([rng.uniform(-0.05, 0.05), -rng.uniform(0.75, 1.15)]), sink_radius=0.14), None
    x = 0.0 if f["layout"] == "centre_part" else rng.choice([-1, 1]) * rng.uniform(0.2, 0.32)
    phi0 = math.atan2(x, 1.0)
    psi_front = float(np.interp(math.degrees(phi0), np.degrees(PHI), hl)) - 0.02
    a = np.array([x, math.sqrt(max(psi_front ** 2 - x ** 2, 0.01))])
    b = np.array([0.9 * x, -rng.uniform(0.1, 0.25)])
    return Layout("part", a, b), np.stack([a, b])


# --------------------------------------------------------------------------- the shot
def build(seed: int, out_dir: Path, data_dir: Path | None = None, overrides: dict | None = None,
          log=print) -> list[Path]:
    """Write the seed's shot(s) and truth into ``out_dir``; returns the stage paths."""
    f = features(seed, overrides)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, tris in shot_names(seed, f):
        t0 = time.perf_counter()
        g = dict(f, triangles=tris, name=name)
        paths.append(_build_one(g, out_dir, data_dir or DEFAULT_DATA))
        log(f"{paths[-1]} ({tris} triangles target) in {time.perf_counter() - t0:.1f} s")
    return paths


def _rng(f: dict, part: str) -> np.random.Generator:
    return np.random.default_rng([f["seed"], sum(map(ord, part))])


def _build_one(f: dict, out_dir: Path, data_dir: Path) -> Path:
    head = load_head(f["head"], data_dir)
    r_shape = _rng(f, "shape")
    closed = f["shell"] == "closed"
    layout, part = layout_for(f, head, r_shape)
    spec = ShellSpec(gap=r_shape.uniform(2.0, 3.0), thickness=r_shape.uniform(5.0, 10.0),
                     curl_radius=r_shape.uniform(6.0, 10.0), hem=f["hem"], closed=closed, part=part,
                     part_depth=0.0, part_width=r_shape.uniform(5.0, 9.0))
    if part is not None:
        spec.part_depth = min(spec.thickness - 1.5, r_shape.uniform(2.5, 5.0)) if closed else r_shape.uniform(2.0, 4.0)
    surface, thickness, boundary_mm = region(head, f, r_shape, spec)
    # resolution: the edge length that gives the target triangle count
    area = _area(surface)
    edge, mesh_edge = mesh_edges(f, area, f["triangles"])
    # grooves the resolution can show (a groove is at least 3.6 edges wide)
    g_edge = groove_edge(f, area)
    r_gr = _rng(f, "grooves")
    quads = f["faces"] != "tri"
    w_lo = max(2.0, 1.8 * g_edge)
    hw = sorted(r_gr.uniform(max(w_lo, 2.0), 7.5, 2))
    hw = (hw[0], max(hw[1], hw[0] + 0.5))
    dmax = min(4.0, 0.9 * hw[0] + 0.5)
    d = sorted(r_gr.uniform(1.0, dmax, 2))
    amp, lam = 0.0, 50.0
    if f["shape"] == "wavy":
        amp, lam = r_gr.uniform(1.0, 4.0), r_gr.uniform(40.0, 80.0)
    elif f["shape"] == "curly":
        amp, lam = r_gr.uniform(4.0, 6.0), r_gr.uniform(25.0, 35.0)
    # a groove cannot turn tighter than its own width, nor than the mesh can show: the wave's
    # tightest radius λ²/(4π²A) is kept above the widest half-width and three edges
    amp = min(amp, lam ** 2 / (4 * math.pi ** 2 * max(hw[1], 3.0 * g_edge)))
    gstyle = GrooveStyle(depth=(d[0], max(d[1], d[0] + 0.3)), half_width=hw, wave_amplitude=amp, wave_length=lam,
                         interrupted=f["interrupted"], merge=f["merge"], hem=f["hem"],
                         fade_length=r_gr.uniform(15.0, 30.0))
    spacing = 2.0 * 0.5 * (hw[0] + hw[1]) * r_gr.uniform(1.0, 1.2)
    if layout.kind == "whorl":
        layout.source_radius = 1.2 * spacing / 95.0
    seeds = hairline_seeds(surface, spacing) if layout.kind == "tie" else None
    strands = even_strands(surface, layout, spacing=spacing, rng=_rng(f, "strands"), hairline_seeds=seeds)
    grooves = build_grooves(surface, strands, gstyle, r_gr, boundary_mm)
    for g in grooves:
        hem_tail(surface, g, thickness, closed, f["hem"])
    gset = GrooveSet(grooves)
    r_mesh = _rng(f, "mesh")
    chart, tris = mesh_chart(surface, edge, rng=r_mesh, uneven=f["triangulation"] == "uneven")
    main, hem_info = main_piece(surface, chart, tris, gset, closed=closed, thickness=thickness, hem=f["hem"],
                                edge=mesh_edge, quads=quads)
    pieces = [main]
    all_grooves = list(grooves)
    if f["layout"] == "ponytail":
        tube, tg = _ponytail(surface, layout, spec, f, mesh_edge, r_shape, head)
        pieces.append(tube)
        all_grooves += tg
    if f["layout"] == "swept_fringe":
        lobe, lg = _fringe(surface, spec, part, gstyle, spacing, mesh_edge, f, head, r_shape, quads)
        pieces.append(lobe)
        all_grooves += lg
    points, faces, normals = _assemble(pieces)
    if f["faces"] == "ngon":
        faces = _ngons(points, faces, r_mesh)
    points = points + r_mesh.normal(0.0, f["jitter"], len(points))[:, None] * normals
    parting_w = parting_f = None
    if part is not None:
        parting_w, parting_f = _paint_parting(surface, part, gset, points, faces)
    conv = Conventions(up=f["up"], units=f["units"], xform=f["xform"], scalp=f["scalp"], parting=f["parting"],
                       discovery=f["discovery"])
    stage_path = out_dir / f"{f['name']}.usdc"
    authored = write_stage(stage_path, conv, hair_points=points, hair_faces=faces, head_points=head.points,
                           head_faces=head.faces, scalp=head.scalp, parting_weight=parting_w,
                           parting_faces=parting_f, rng=_rng(f, "stage"))
    truth = _truth(all_grooves, head, pieces, points, faces, conv)
    meta = {"features": f, "stage": stage_path.name, **authored, "groove_spacing_mm": spacing,
            "edge_mm": mesh_edge, "hair_triangles": int(sum(len(x) * (x.shape[1] - 2) for x in faces)),
            "strands": len(all_grooves), "closed": closed}
    write_truth(out_dir / f"{f['name']}.truth.npz", truth, meta)
    return stage_path


def mesh_edges(f: dict, area: float, triangles: int) -> tuple[float, float]:
    """The edge length (mm) of the chart's triangles that gives about ``triangles`` triangles
    over a base surface of ``area`` mm² for the shot's features ``f``, and the sculpt's mesh
    edge (half of it where triangles are split into quads)."""
    quads = f["faces"] != "tri"
    pieces_factor = (2.0 if f["shell"] == "closed" else 1.0) * (1.15 if f["layout"] in ("ponytail", "swept_fringe") else 1.0)
    per_tri = triangles / (6.0 if quads else 1.0)
    edge = math.sqrt(4 * area * pieces_factor / (math.sqrt(3) * per_tri))
    # a sculpt has the polygons its grooves need: never edges longer than MAX_EDGE
    edge = min(edge, MAX_EDGE * (2.0 if quads else 1.0))
    return edge, (0.5 * edge if quads else edge)


def groove_edge(f: dict, area: float) -> float:
    """The mesh edge (mm) a shot's grooves are sized for: its own, or for either shot of a
    resolution pair the coarser one's (a pair is one sculpt at two resolutions: sized for each
    resolution, the finer shot had other, narrower and more grooves, 66 strands where its
    coarse twin had 37)."""
    return mesh_edges(f, area, PAIR_TRIANGLES[0] if f.get("pair") else f["triangles"])[1]


def _area(surface: BaseSurface) -> float:
    from zoolib.surface import polar_grid

    c, t = polar_grid(surface.psi_end, rings=60)
    p = surface(c)
    return float(0.5 * np.linalg.norm(np.cross(p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]]), axis=1).sum())


def _assemble(pieces: list[Piece]) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
    pts, nrm, by = [], [], {}
    off = 0
    for p in pieces:
        pts.append(p.points)
        nrm.append(p.normals)
        for f in p.faces:
            by.setdefault(f.shape[1], []).append(f + off)
        off += len(p.points)
    return np.concatenate(pts), [np.concatenate(by[k]) for k in sorted(by)], np.concatenate(nrm)


def _ngons(points: np.ndarray, faces: list[np.ndarray], rng: np.random.Generator) -> list[np.ndarray]:
    """Quads, some pairs merged into hexagons (their shared edge removed), some split in two."""
    quads = next((f for f in faces if f.shape[1] == 4), None)
    if quads is None:
        return faces
    others = [f for f in faces if f.shape[1] != 4]
    n = len(quads)
    e = np.concatenate([quads[:, [i, (i + 1) % 4]] for i in range(4)])
    owner = np.tile(np.arange(n), 4)
    slot = np.repeat(np.arange(4), n)
    key = np.minimum(e[:, 0], e[:, 1]) * len(points) + np.maximum(e[:, 0], e[:, 1])
    order = np.argsort(key, kind="stable")
    ks = key[order]
    same = np.flatnonzero(ks[1:] == ks[:-1])
    pairs = np.stack([order[same], order[same + 1]], axis=1)
    rng.shuffle(pairs)
    used = np.zeros(n, dtype=bool)
    hexes = []
    budget = int(0.12 * n)
    for a, b in pairs:
        qa, qb = owner[a], owner[b]
        if used[qa] or used[qb] or qa == qb:
            continue
        sa, sb = slot[a], slot[b]
        A, B = quads[qa], quads[qb]
        # A's edge (sa, sa+1) is B's (sb+1, sb): walk A from sa+1 round to sa, then B's other two
        ra = [A[(sa + 1 + k) % 4] for k in range(4)]
        rb = [B[(sb + 2 + k) % 4] for k in range(2)]
        hexes.append(ra + rb)
        used[qa] = used[qb] = True
        if len(hexes) >= budget:
            break
    rest = quads[~used]
    split = rng.random(len(rest)) < 0.08
    tri = np.concatenate([rest[split][:, [0, 1, 2]], rest[split][:, [0, 2, 3]]])
    out = others + [tri, rest[~split]]
    if hexes:
        out.append(np.array(hexes, dtype=np.int64))
    by = {}
    for fa in out:
        if len(fa):
            by.setdefault(fa.shape[1], []).append(fa)
    return [np.concatenate(by[k]) for k in sorted(by)]


def _ponytail(surface: BaseSurface, layout: Layout, spec: ShellSpec, f: dict, edge: float,
              rng: np.random.Generator, head) -> tuple[Piece, list]:
    c = layout.origin[None]
    p, n, _, _ = surface.frame(c)
    H = float(surface.height(c)[0])
    spacing = rng.uniform(8.0, 12.0)
    tube = ponytail(p[0], n[0], length=rng.uniform(150.0, 260.0), r_tie=rng.uniform(11.0, 15.0),
                    r_max=rng.uniform(17.0, 23.0), r_end=rng.uniform(4.0, 7.0), spacing=spacing,
                    depth=(1.0, min(3.0, 0.45 * spacing)), rng=rng, bury=0.5 * H)
    piece = tube_piece(tube, edge, quads=f["faces"] != "tri")
    # each tube groove starts where it leaves the main shell (outside its outer base)
    from zoolib.sculpt import tube_point

    starts = []
    L = len(tube.centre) - 1
    for th in tube.groove_theta:
        u = np.arange(0.0, L, 0.5)
        q, _ = tube_point(tube, u, np.full(len(u), th), np.zeros(len(u)))
        r = np.linalg.norm(q, axis=1)
        d = q / r[:, None]
        shell = head.radial(d) + surface.height(np.zeros((len(u), 2)) + layout.origin)
        outside = r > shell + 1.0
        starts.append(float(u[np.argmax(outside)]) if outside.any() else L)
    return piece, tube_grooves(tube, np.array(starts))


def _fringe(main: BaseSurface, spec: ShellSpec, part: np.ndarray, gstyle: GrooveStyle, spacing: float,
            edge: float, f: dict, head, rng: np.random.Generator, quads: bool) -> tuple[Piece, list]:
    """A fringe lobe (layer 1) from the front of the side part, swept across the forehead to
    the far temple, lying on the main piece where it covers it and on the forehead below."""
    from zoolib.surface import BandSurface, periodic

    side = 1.0 if part[0, 0] >= 0 else -1.0
    phi_a = math.atan2(part[0, 0], part[0, 1]) + side * math.radians(12.0)
    phi_b = -side * math.radians(rng.uniform(75.0, 100.0))
    brow = periodic(_level_psi(head, head.eye_y + rng.uniform(20.0, 32.0)))
    top = float(np.hypot(*part[0])) - 0.05
    T_f = rng.uniform(5.0, 8.0)
    main_end = main.end

    def tau(phi):
        return np.clip(np.angle(np.exp(1j * (phi - phi_a))) / (phi_b - phi_a), 0.0, 1.0)

    def mid(phi):
        return top + 0.45 * tau(phi) ** 1.3 + 0.5 * (brow(phi) + 0.12 * tau(phi) - top) * 0.9

    def half(phi):
        # the lobe is widest over the forehead and tapers to rounded ends
        t = tau(phi)
        return np.maximum(0.03, 0.5 * np.maximum(brow(phi) - top, 0.35) * np.sin(math.pi * t) ** 0.5)

    def psi_lo(phi):
        return mid(phi) - half(phi)

    def psi_hi(phi):
        return mid(phi) + half(phi)

    def height(c):
        c = np.atleast_2d(c)
        psi, phi = chart_polar(c)
        w = smoothstep((main_end(phi) - psi) * 95.0 / 10.0 + 0.5)
        return (main.height(c) + 0.8) * w + spec.gap * (1 - w) + T_f

    lobe = BandSurface(head, height, main.psi_end, phi_a=phi_a, phi_b=phi_b, psi_lo=psi_lo, psi_hi=psi_hi)

    def sweep(c):
        psi, phi = chart_polar(c)
        beta = np.radians(15.0 + 55.0 * tau(phi))
        e_phi = np.stack([np.cos(phi), -np.sin(phi)], axis=1) * np.sign(phi_b - phi_a)
        e_psi = np.stack([np.sin(phi), np.cos(phi)], axis=1)
        return np.cos(beta)[:, None] * e_phi + np.sin(beta)[:, None] * e_psi

    layout = Layout("field", np.zeros(2), fn=sweep)
    phis = phi_a + np.linspace(0.03, 0.6, 200) * (phi_b - phi_a)
    seeds_c = chart_point(psi_lo(phis) + 0.02, phis)
    p = lobe(seeds_c)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    seeds_c = seeds_c[np.searchsorted(s, np.arange(0.0, s[-1], spacing)).clip(0, len(p) - 1)]
    strands = even_strands(lobe, layout, spacing=spacing, rng=_rng(f, "fringe"), hairline_seeds=seeds_c)
    for st in strands:
        st.layer, st.piece = 1, "fringe"
    fstyle = GrooveStyle(**{**gstyle.__dict__, "hem": "fold", "interrupted": False})
    grooves = build_grooves(lobe, strands, fstyle, rng, lambda c: -lobe.region_value(c) * 95.0)
    thick = lambda c: np.full(len(np.atleast_2d(c)), T_f)  # noqa: E731
    for g in grooves:
        hem_tail(lobe, g, thick, True, "fold")
    chart, tris = mesh_chart(lobe, edge, rng=_rng(f, "fringe-mesh"))
    piece, _ = main_piece(lobe, chart, tris, GrooveSet(grooves), closed=True, thickness=thick, hem="fold",
                          edge=edge, quads=quads)
    piece.name, piece.layer = "fringe", 1
    return piece, grooves


def _paint_parting(surface: BaseSurface, part: np.ndarray, gset: GrooveSet, points: np.ndarray,
                   faces: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Vertex weights (exp(−(d/3 mm)²): > 0.5 within 2.5 mm of the parting line) and the faces
    with a vertex within 2.5 mm."""
    a, b = part
    t = np.linspace(0.0, 1.0, 400)
    c = a + t[:, None] * (b - a)
    base, n, _, _ = surface.frame(c)
    line = base + gset.profile(base)[:, None] * n
    from scipy.spatial import cKDTree

    d, _ = cKDTree(line).query(points)
    w = np.exp(-(d / 3.0) ** 2)
    idx = []
    start = 0
    for fa in faces:
        hit = np.any(d[fa] < 2.5, axis=1)
        idx.append(start + np.flatnonzero(hit))
        start += len(fa)
    return w, np.concatenate(idx)


# --------------------------------------------------------------------------- truth
def _truth(grooves, head, pieces: list[Piece], points: np.ndarray, faces: list[np.ndarray], conv) -> dict:
    import igl

    head_tris = head.triangles
    hv = np.ascontiguousarray(head.points, dtype=np.float64)
    tree = igl.AABB()
    tree.init(hv, head_tris)
    scalp_tris = head_tris[head.scalp[head.tri_face]]
    stree = igl.AABB()
    stree.init(hv, scalp_tris)
    # other pieces, for occlusion
    piece_of_vertex = np.concatenate([np.full(len(p.points), k) for k, p in enumerate(pieces)])
    tri_all = np.concatenate([np.concatenate([f[:, [0, j, j + 1]] for j in range(1, f.shape[1] - 1)]) for f in faces])
    tri_piece = piece_of_vertex[tri_all[:, 0]]
    names = [p.name for p in pieces]
    vis_pts, vis_counts, vis_strand, whole_pts, whole_counts, layers = [], [], [], [], [], []
    for si, g in enumerate(grooves):
        pos = g.base - g.depth[:, None] * g.normal
        depth, nrm = g.depth, g.normal
        if g.hem_tail is not None:
            pos = np.concatenate([pos, g.hem_tail])
            depth = np.concatenate([depth, g.hem_depth])
            nrm = np.concatenate([nrm, g.hem_normal])
        _, _, cl = tree.squared_distance(hv, head_tris, pos)
        away = ((pos - cl) * nrm).sum(axis=1) > 0.0
        others = tri_all[tri_piece != names.index(g.piece)]
        hidden = np.zeros(len(pos), dtype=bool)
        if len(others):
            ot = igl.AABB()
            ot.init(np.ascontiguousarray(points), np.ascontiguousarray(others))
            hit, t, _ = ot.intersect_ray_first(np.ascontiguousarray(points), np.ascontiguousarray(others),
                                               pos + 0.3 * nrm, nrm * 80.0)
            hidden = (np.asarray(hit) >= 0) & np.isfinite(np.asarray(t))
        vis = (depth >= 0.5) & away & ~hidden
        for run in _runs(vis):
            if len(run) >= 2:
                vis_pts.append(pos[run])
                vis_counts.append(len(run))
                vis_strand.append(si)
        _, _, root = stree.squared_distance(hv, scalp_tris, pos[:1])
        seg_len = float(np.linalg.norm(pos[0] - root[0]))
        k = max(2, int(math.ceil(seg_len / SAMPLE)) + 1)
        seg = root[0] + np.linspace(0.0, 1.0, k)[:-1, None] * (pos[0] - root[0])
        whole = np.concatenate([seg, pos])
        whole_pts.append(whole)
        whole_counts.append(len(whole))
        layers.append(g.layer)
    tri_head = head.triangles
    to_w = lambda p: to_world(p, conv)  # noqa: E731
    return {
        "visible_points": to_w(np.concatenate(vis_pts)) if vis_pts else np.zeros((0, 3)),
        "visible_counts": np.array(vis_counts, dtype=np.int64),
        "visible_strand": np.array(vis_strand, dtype=np.int64),
        "whole_points": to_w(np.concatenate(whole_pts)),
        "whole_counts": np.array(whole_counts, dtype=np.int64),
        "strand_layer": np.array(layers, dtype=np.int64),
        "head_points": to_w(head.points),
        "head_counts": np.array([len(f) for f in head.faces], dtype=np.int64),
        "head_indices": np.array([i for f in head.faces for i in f], dtype=np.int64),
        "scalp_faces": head.scalp.astype(bool),
        "head_triangles": tri_head,
    }


def _runs(mask: np.ndarray) -> list[np.ndarray]:
    idx = np.flatnonzero(mask)
    if len(idx) == 0:
        return []
    return np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)


def load_truth(path: str | Path) -> dict:
    """The truth arrays (and ``meta``) of a shot; polylines split into lists."""
    import zipfile

    out: dict = {}
    with zipfile.ZipFile(path) as z:
        for name in z.namelist():
            if name.endswith(".npy"):
                import io

                out[name[:-4]] = np.lib.format.read_array(io.BytesIO(z.read(name)))
        out["meta"] = json.loads(z.read("meta.json"))
    out["visible"] = np.split(out["visible_points"], np.cumsum(out["visible_counts"])[:-1]) \
        if len(out["visible_counts"]) else []
    out["whole"] = np.split(out["whole_points"], np.cumsum(out["whole_counts"])[:-1])
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", required=True, help="comma-separated seeds, ranges as A-B")
    parser.add_argument("--out", type=Path, default=Path("zoo-out"))
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--max-triangles", type=int, help="cap the triangle count (tests, quick looks)")
    parser.add_argument("--features", action="store_true", help="print the features and exit")
    args = parser.parse_args(argv)
    seeds = parse_seeds(args.seeds)
    for s in seeds:
        f = features(s)
        if args.features:
            print(json.dumps(f, sort_keys=True))
            continue
        over = {"triangles": min(f["triangles"], args.max_triangles), "pair": False} if args.max_triangles else None
        build(s, args.out, args.data, over)
    return 0


def parse_seeds(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        part = part.strip()
        if "-" in part:
            a, b = part.split("-")
            out += list(range(int(a), int(b) + 1))
        elif part:
            out.append(int(part))
    return out


if __name__ == "__main__":
    raise SystemExit(main())
