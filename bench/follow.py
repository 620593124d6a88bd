#!/usr/bin/env python3
"""How far the groove tracer follows a sculpted groove: traces seeded on the zoo's truth.

    .venv/bin/python bench/follow.py --out bench/out/zoo zoo009 zoo016 [--min-piece 30] [--usdhair DIR]

For each shot (``<name>.usdc`` and ``<name>.truth.npz`` in ``--out``, as ``bench/zoo.py``
leaves them), the sculpt is prepared and its curvature measured as the default run does; one
trace per visible truth piece longer than ``--min-piece`` mm is then seeded a third of the
way along it, on the surface, in the truth's own direction, and traced by
:func:`usdhair.stages.grooves.trace_valleys` alone (no other trace to merge with). Printed per
shot: how far the traces followed their piece before the first point more than 2 mm from it
(median and 25th percentile, mm), the truth still ahead of the seeds (median), the share of
traces that followed at least 80 % of it, and the share that went on more than 3 mm past
where they left it (into another groove, or past the piece's visible end).

This measures the tracer apart from everything after it (seeding, fitting, connection,
direction), which the zoo's metrics mix in: the tilt-free snap was found with it (on the
tuning shot zoo009 the median followed 13.2 mm before, 19.7 mm after; zoo008 7.3 and 13.8).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

ROOT = Path(__file__).resolve().parent


def _bench_zoo():
    spec = importlib.util.spec_from_file_location("usdhair_bench_zoo", ROOT / "zoo.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def follow(out: Path, name: str, min_piece: float) -> dict:
    from usdhair.curves import resampled_with_tangents
    from usdhair.limits import MemoryBudget
    from usdhair.params import PipelineParams
    from usdhair.stages import grooves
    from usdhair.stages.curvature import vertex_curvature
    from usdhair.stages.headsdf import HeadSDF
    from usdhair.stages.prepare import prepare_sculpt
    from usdhair.usd.reader import read_shot

    shot = read_shot(out / f"{name}.usdc")
    truth, _ = _bench_zoo().load_truth(out / f"{name}.truth.npz")
    p = PipelineParams()
    sdf = HeadSDF(shot.head.points, shot.head.triangles, region=shot.hair.bounds(), params=p.repulsion,
                  budget=MemoryBudget(), name=shot.head_path)
    prep = prepare_sculpt(shot.hair.points, shot.hair.triangles, p.prepare, outward=sdf.outward)
    curv = vertex_curvature(prep.points, prep.triangles, p.curvature,
                            outward=sdf.outward if p.curvature.outer_only else None)
    parting = shot.hair.points[shot.parting] if shot.parting is not None else None
    q = grooves.SurfaceQuery(curv, parting, threshold=p.curvature.threshold)
    step = 0.5
    vp, vt, vown = resampled_with_tangents(truth.visible, step)
    counts = np.bincount(vown, minlength=len(truth.visible))
    starts = np.r_[0, np.cumsum(counts)[:-1]]
    pieces = [i for i in range(len(counts)) if (counts[i] - 1) * step > min_piece]
    if not pieces:
        return {"name": name, "traces": 0}
    seed_at = np.array([starts[i] + counts[i] // 3 for i in pieces])
    x0, _, _ = q.project(vp[seed_at])
    paths, _ = grooves.trace_valleys(q, x0, vt[seed_at], threshold=p.curvature.threshold, step=p.guides.groove_step,
                                     max_gap=p.guides.groove_gap, max_length=600.0, taken=grooves._Taken(),
                                     ids=np.arange(len(x0)))
    followed, ahead, total = [], [], []
    for k, i in enumerate(pieces):
        piece = vp[starts[i]:starts[i] + counts[i]]
        d, _ = cKDTree(piece).query(paths[k])
        arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(paths[k], axis=0), axis=1))]
        off = np.flatnonzero(d > 2.0)
        followed.append(arc[off[0]] if len(off) else arc[-1])
        total.append(arc[-1])
        ahead.append((counts[i] - 1 - (seed_at[k] - starts[i])) * step)
    followed, ahead, total = map(np.asarray, (followed, ahead, total))
    return {"name": name, "traces": len(pieces), "followed_mm_median": float(np.median(followed)),
            "followed_mm_p25": float(np.percentile(followed, 25)), "ahead_mm_median": float(np.median(ahead)),
            "followed_80pct_share": float(np.mean(followed >= 0.8 * ahead)),
            "went_on_share": float(np.mean(total > followed + 3.0))}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("names", nargs="+", help="shot names in --out (e.g. zoo009)")
    parser.add_argument("--out", type=Path, default=Path("bench/out/zoo"))
    parser.add_argument("--min-piece", type=float, default=30.0, help="shortest visible truth piece seeded (mm)")
    parser.add_argument("--usdhair", type=Path, help="trace with the usdhair package of this checkout (e.g. an "
                        "older commit's worktree) instead of the installed one")
    args = parser.parse_args(argv)
    if args.usdhair is not None:
        sys.path.insert(0, str(args.usdhair.resolve()))
    print("| shot | traces | followed mm (median, p25) | truth ahead mm | followed 80 % | went on |")
    print("|---|---|---|---|---|---|")
    for name in args.names:
        if not (args.out / f"{name}.usdc").exists():
            print(f"{args.out / name}.usdc: no such shot (run bench/zoo.py --out {args.out} first)", file=sys.stderr)
            return 2
        r = follow(args.out, name, args.min_piece)
        if not r["traces"]:
            print(f"| {name} | 0 | | | | |")
            continue
        print(f"| {name} | {r['traces']} | {r['followed_mm_median']:.1f}, {r['followed_mm_p25']:.1f} | "
              f"{r['ahead_mm_median']:.1f} | {r['followed_80pct_share']:.2f} | {r['went_on_share']:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
