#!/usr/bin/env python3
"""Benchmarks: quality on every bundled sample and speed against sculpt size.

    .venv/bin/python bench/run.py [--quality] [--speed] [--sizes 50000,200000,1000000]

Quality: ``usdhair process`` on each sample, guides compared with the ground truth (coverage,
precision, median direction error, reversed share, guide length percentiles). Speed: the
short groove style written as a shot at finer resolutions and run through ``usdhair process``
(USD read and write included, the head's distance field built: the cache is off), each size in
its own process; wall time, per stage and in all, and peak RSS (``--usdhair CHECKOUT`` runs another checkout's package, for before and
after). Prints Markdown tables.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: the pipeline's stages in the order they run, for the speed table's columns
STAGE_ORDER = ["read", "headsdf", "prepare", "curvature", "groups", "guides", "plausibility", "direction",
               "connection", "repulsion", "flowfield", "scalp", "clearance", "containment", "completion", "binding",
               "strands", "write"]
sys.path.insert(0, str(ROOT))


def _generator():
    spec = importlib.util.spec_from_file_location("usdhair_samples_generate", ROOT / "samples" / "generate.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def quality() -> list[dict]:
    import tempfile

    from usdhair.evaluate import guide_quality
    from usdhair.pipeline import process

    gen = _generator()
    rows = []
    for name in ("tiny_groove.usda", "short_groove.usdc", "long_groove.usdc"):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            res = process(ROOT / "samples" / name, output=Path(tmp) / "out.hair.usda")
            wall = time.perf_counter() - t0
        truth, _ = gen.load_truth(ROOT / "samples" / (name.split(".")[0] + ".truth.npz"))
        q = guide_quality(list(res.result.extracted.curves), truth)
        rows.append({"sample": name, "triangles": res.result.summary["hair_triangles"], **q, "wall_s": wall,
                     "splits": res.result.summary["plausibility"]["splits"],
                     "connections": res.result.summary["connection"]["connections"],
                     **_head_quality(res, truth), **{f"{k}_s": v for k, v in res.result.timings.items()}})
    return rows


def scalp_coverage(res, radius: float = 10.0) -> float:
    """Share of the scalp's area within ``radius`` mm of a guide root."""
    import numpy as np
    from scipy.spatial import cKDTree

    from usdhair.usd.reader import read_shot

    shot = read_shot(res.shot_summary["stage"])
    tri = shot.head.triangles[shot.head.face_mask_to_triangles(shot.scalp_faces)]
    p = shot.head.points[tri]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    d, _ = cKDTree(res.result.guides.roots).query(p.mean(axis=1))
    return float(area[d <= radius].sum() / area.sum())


def strategies() -> tuple[list[dict], list[dict]]:
    """Every strategy on every groove sample; the default (auto) on the real shells."""
    import tempfile

    import numpy as np

    from usdhair.evaluate import guide_quality
    from usdhair.pipeline import process

    gen = _generator()
    rows = []
    for name in ("tiny_groove.usda", "short_groove.usdc", "long_groove.usdc"):
        truth, _ = gen.load_truth(ROOT / "samples" / (name.split(".")[0] + ".truth.npz"))
        for strategy in ("shortest", "skeleton", "auto"):
            with tempfile.TemporaryDirectory() as tmp:
                res = process(ROOT / "samples" / name, output=Path(tmp) / "o.hair.usda",
                              sets={"guides.strategy": strategy})
            q = guide_quality(list(res.result.extracted.curves), truth)
            qa = guide_quality(list(res.result.guides.curves), truth)
            rows.append({"sample": name, "strategy": strategy, "chosen": res.result.summary["guides"]["chosen"],
                         "guides": len(res.result.extracted), "coverage": q["coverage"], "precision": q["precision"],
                         "dir": q["direction_median_deg"], "coverage_all": qa["coverage"],
                         "roots": res.result.summary["scalp"]["roots_on_scalp_share"],
                         "guides_s": res.result.timings["guides"], "total_s": sum(res.result.timings.values())})
    real = []
    data = ROOT.parent / "shared" / "data"
    if data.is_dir():
        with tempfile.TemporaryDirectory() as tmp:
            for name in sorted(gen.REAL_PAIRS):
                path = gen.write_real(data, Path(tmp), name)
                res = process(path, sets={"guides.strategy": "auto"})
                body = np.concatenate([c[1:] for c in res.result.guides.curves])
                real.append({"shot": name, "curvature_guides": len(res.result.extracted),
                             "guides": len(res.result.guides), "scalp_cov": scalp_coverage(res),
                             "roots": res.result.summary["scalp"]["roots_on_scalp_share"],
                             "inside": int((res.result.sdf.distance(body) < 0).sum()),
                             "total_s": sum(res.result.timings.values())})
    return rows, real


def _head_quality(res, truth) -> dict:
    """Roots on the scalp, penetration, and the flow field against the true strands."""
    import numpy as np

    from usdhair.curves import resample
    from usdhair.usd.reader import read_shot

    shot = read_shot(res.shot_summary["stage"])
    sdf, flow = res.result.sdf, res.result.flow
    scalp = np.concatenate([shot.head.face_mask_to_triangles(shot.scalp_faces),
                            np.zeros(len(sdf.triangles) - len(shot.head.triangles), dtype=bool)])
    from usdhair.geometry import MeshProximity

    roots = res.result.guides.roots
    _, d, _ = MeshProximity(sdf.points, sdf.triangles[scalp]).query(roots)
    body = np.concatenate([c[1:] for c in res.result.guides.curves])
    f = sdf.distance(body)
    pts = np.concatenate([resample(t, 1.0) for t in truth])
    tan = np.concatenate([np.gradient(resample(t, 1.0), axis=0) for t in truth])
    tan /= np.linalg.norm(tan, axis=1, keepdims=True)
    ang = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", flow.sample(pts), tan), -1, 1)))
    return {"roots_on_scalp": float(np.mean(d <= 1.0)), "points_inside": int((f < 0).sum()),
            "final_guides": len(res.result.guides), "traced": int(res.result.summary["completion"]["traced"]),
            "max_penetration_mm": float(max(0.0, -f.min())), "flow_angle_median_deg": float(np.median(ang)),
            "steered": int(res.result.guides.get("steered").sum())}


def _style_for(gen, triangles: int):
    """The short groove style at a resolution giving about ``triangles`` triangles."""
    base = gen.SHORT
    f = 1.0
    for _ in range(3):  # the fold's rings do not scale with the grid: correct twice
        style = gen.Style(f"short_{triangles}", base.grooves, base.psi_end, base.hang, base.along_step * f,
                          base.across_step * f)
        n = 2 * len(gen.build_hair(style)["quads"])
        f *= math.sqrt(n / triangles)
    return gen.Style(f"short_{triangles}", base.grooves, base.psi_end, base.hang, base.along_step * f,
                     base.across_step * f)


def large(triangles: int, package: Path | None = None) -> dict:
    """Write a shot of about ``triangles`` triangles and run ``usdhair process`` on it in a child
    process: its wall time, peak memory (RSS of the child) and the time of every stage
    (``package``: a checkout whose usdhair runs instead of this one)."""
    import os
    import tempfile

    gen = _generator()
    with tempfile.TemporaryDirectory() as tmp:
        style = _style_for(gen, triangles)
        path = gen.write_yup(style, Path(tmp), ".usdc")
        cmd = [sys.executable, "-m", "usdhair", "process", str(path), "--json"]
        # first runs: the head's distance field built, not read from the cache (usdhair/cache.py)
        env = {**os.environ, "USDHAIR_CACHE": "off"}
        if package is not None:
            env["PYTHONPATH"] = str(package)
        t0 = time.perf_counter()
        # from the package's folder: ``python -m`` puts the working directory first on sys.path
        out = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env, cwd=str(package or ROOT))
        wall = time.perf_counter() - t0
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
        data = json.loads(out.stdout)
    return {"triangles": data["summary"]["hair_triangles"], "guides": data["guides"], "wall_s": wall,
            "peak_rss_mib": peak, **{f"{k}_s": v for k, v in data.get("timings_s", {}).items()}}


def speed(sizes: list[int], package: Path | None = None) -> list[dict]:
    """:func:`large` at each size, smallest first: one child process each, and the children's
    peak RSS so far is then the latest one's."""
    return [large(n, package) for n in sorted(sizes)]


def _table(rows: list[dict], cols: list[tuple[str, str, str]]) -> str:
    head = "| " + " | ".join(c[1] for c in cols) + " |"
    sep = "|" + "|".join("---" for _ in cols) + "|"
    lines = [head, sep]
    for r in rows:
        lines.append("| " + " | ".join(format(r[c[0]], c[2]) if c[2] else str(r[c[0]]) for c in cols) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quality", action="store_true")
    ap.add_argument("--speed", action="store_true")
    ap.add_argument("--sizes", default="50000,200000,1000000")
    ap.add_argument("--strategies", action="store_true", help="only: every strategy on every sample")
    ap.add_argument("--large", type=int, metavar="TRIANGLES",
                    help="only: write a shot this large and time `usdhair process` on it, with peak memory")
    ap.add_argument("--usdhair", type=Path, metavar="CHECKOUT",
                    help="--speed and --large: run the usdhair package of this checkout instead of this one")
    args = ap.parse_args(argv)
    if args.strategies:
        rows, real = strategies()
        print("### Strategies on the groove samples (guides from curvature analysis; coverage also with completion)\n")
        print(_table(rows, [("sample", "sample", ""), ("strategy", "strategy", ""), ("chosen", "chosen", ""),
                            ("guides", "guides", "d"), ("coverage", "coverage", ".3f"),
                            ("precision", "precision", ".3f"), ("dir", "dir. err. median °", ".2f"),
                            ("coverage_all", "coverage with completion", ".3f"), ("roots", "roots on scalp", ".3f"),
                            ("guides_s", "guide stage s", ".2f"), ("total_s", "total s", ".2f")]))
        if real:
            print("\n### The real shells of ../shared/data (auto, completion on)\n")
            print(_table(real, [("shot", "shot", ""), ("curvature_guides", "curvature guides", "d"),
                                ("guides", "guides written", "d"), ("scalp_cov", "scalp area within 10 mm of a root", ".3f"),
                                ("roots", "roots on scalp", ".3f"), ("inside", "points inside head", "d"),
                                ("total_s", "total s", ".2f")]))
        return 0
    if args.large:
        r = large(args.large, args.usdhair)
        print("### A large sculpt through `usdhair process` (USD read and write included)\n")
        print(_table([r], [("triangles", "triangles", "d"), ("guides", "guides", "d"), ("wall_s", "wall s", ".1f"),
                           ("peak_rss_mib", "peak RSS MiB", ".0f")]))
        return 0
    both = not (args.quality or args.speed)
    if args.quality or both:
        rows = quality()
        print("### Quality on the bundled samples (tolerance 4 mm)\n")
        print(_table(rows, [("sample", "sample", ""), ("triangles", "triangles", "d"), ("guides", "guides", ".0f"),
                            ("length_p10", "len p10 mm", ".0f"), ("length_p50", "p50", ".0f"),
                            ("length_p90", "p90", ".0f"), ("coverage", "coverage", ".3f"),
                            ("precision", "precision", ".3f"), ("direction_median_deg", "dir. err. median °", ".2f"),
                            ("reversed_share", "reversed", ".3f"), ("splits", "splits", "d"),
                            ("connections", "connections", "d"), ("wall_s", "wall s", ".2f")]))
        print("\n### Fitting to the head on the bundled samples (§3.6–3.8)\n")
        print(_table(rows, [("sample", "sample", ""), ("final_guides", "guides written", "d"),
                            ("traced", "of which traced (completion)", "d"),
                            ("roots_on_scalp", "roots on scalp (≤ 1 mm)", ".3f"),
                            ("steered", "steered", "d"), ("points_inside", "points inside head", "d"),
                            ("max_penetration_mm", "max penetration mm", ".3f"),
                            ("flow_angle_median_deg", "flow vs truth median °", ".2f"),
                            ("headsdf_s", "headsdf s", ".2f"), ("repulsion_s", "repulsion s", ".2f"),
                            ("flowfield_s", "flowfield s", ".2f"), ("scalp_s", "scalp s", ".2f"),
                            ("clearance_s", "clearance s", ".2f"), ("completion_s", "completion s", ".2f"),
                            ("write_s", "write s", ".2f")]))
        print()
    if args.speed or both:
        rows = speed([int(s) for s in args.sizes.split(",")], args.usdhair)
        timed = [k[:-2] for k in rows[0] if k.endswith("_s") and k != "wall_s"]
        stages = [s for s in STAGE_ORDER if s in timed] + [s for s in timed if s not in STAGE_ORDER]
        print("### Speed against sculpt size (`usdhair process`, one child process per size)\n")
        print(_table(rows, [("triangles", "triangles", "d"), ("guides", "guides", "d"), ("wall_s", "wall s", ".2f"),
                            ("peak_rss_mib", "peak RSS MiB", ".0f")]
                     + [(f"{s}_s", f"{s} s", ".2f") for s in stages]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
