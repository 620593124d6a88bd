#!/usr/bin/env python3
"""The sculpt-zoo benchmark: the default ``usdhair process`` on many varied shots, scored
against their ground truth with :mod:`usdhair.evaluate`.

    .venv/bin/python bench/zoo.py [--seeds 101-140] [--out bench/out/zoo] [--jobs 2]
                                  [--set stage.key=value ...] [--docs] [--max-triangles N]

Seeds 1–20 are for tuning, 101–140 (the default) the validation set; the tests use others.
Shots, truth and written layers stay in ``--out``; ``zoo.jsonl`` there has one JSON object
per shot (``seed``, ``name``, ``features``, ``triangles``, ``wall_s``, ``exit_code`` and
every metric; while it runs, ``zoo.partial.jsonl`` holds the rows so far), and ``summary.md``
per metric the worst shot, the 10 % point from the worst end and the median, how many shots
meet the fidelity target, and the shots that miss one.
``--docs`` also writes ``docs/zoo.md`` (that table, below the text kept from the file
already there) and ``docs/zoo.png`` (a contact sheet: each shot's guides over its sculpt,
coloured by kind). Shots already generated are reused;
``usdhair process`` runs in a subprocess per shot, so ``wall_s`` is what a user waits for
(USD read and write included, the head's distance field built: the cache is off); with
``--jobs 2`` two shots share the two cores.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "samples"))

#: the fidelity issue's targets: metric -> (test, value)
TARGETS = {
    "truth_coverage_2mm_aligned": (">=", 0.95),
    "curv_precision_2mm": (">=", 0.90),
    "flow_dir_err_deg_median": ("<=", 6.0),
    "flow_dir_err_deg_p90": ("<=", 20.0),
    "vdb_flow_dir_err_deg_median": ("<=", 6.0),
    "vdb_flow_dir_err_deg_p90": ("<=", 25.0),
    "dir_reversed_frac": ("<=", 0.01),
    "stray_points_5mm": ("<=", 0),
    "roots_on_scalp": (">=", 1.0),
    "points_inside_head": ("<=", 0),
    "resolution_guide_count_ratio": ("within", 0.10),
    "resolution_hausdorff_mm_median": ("<=", 2.0),
}
REPORTED = list(TARGETS) + ["truth_coverage_4mm", "vdb_flow_defined_share", "scalp_bare_15mm", "max_stray_mm",
                            "off_sheet_points_8mm", "max_off_sheet_mm", "wall_s"]


def meets(metric: str, value) -> bool:
    test, target = TARGETS[metric]
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return False
    if test == ">=":
        return value >= target - 1e-12
    if test == "<=":
        return value <= target + 1e-12
    return abs(value - 1.0) <= target + 1e-12


def worse_first(metric: str) -> bool:
    """True when larger values are worse."""
    test = TARGETS.get(metric, ("<=", 0))[0]
    return test in ("<=",)


def generate(seed: int, out: Path, data: Path, max_triangles: int | None) -> list[str]:
    import zoo

    feats = zoo.features(seed)
    over = None
    if max_triangles:
        over = {"triangles": min(feats["triangles"], max_triangles)}
        if feats["pair"]:
            over["pair"] = False
    names = [n for n, _ in zoo.shot_names(seed, zoo.features(seed, over))]
    if all((out / f"{n}.usdc").exists() and (out / f"{n}.truth.npz").exists() for n in names):
        return names
    zoo.build(seed, out, data, over, log=lambda *a: None)
    return names


def load_truth(path: Path):
    import zoo

    from usdhair.evaluate import Truth

    t = zoo.load_truth(path)
    counts = t["head_counts"]
    tri_face = np.repeat(np.arange(len(counts)), counts - 2)
    return Truth(t["visible"], t["whole"], t["strand_layer"], t["head_points"], t["head_triangles"],
                 t["scalp_faces"][tri_face]), t["meta"]


def run_shot(name: str, out: Path, sets: list[str], package: Path | None = None) -> dict:
    """Process one shot through the CLI and score it (``package``: a checkout whose usdhair
    runs the shot instead of this one, for before/after comparisons)."""
    from usdhair.evaluate import score_layer
    from usdhair.usd.reader import read_shot

    shot = out / f"{name}.usdc"
    layer = out / f"{name}.hair.usda"
    cmd = [sys.executable, "-m", "usdhair", "process", str(shot), "-o", str(layer), "--json", "-q"]
    for s in sets:
        cmd += ["--set", s]
    t0 = time.perf_counter()
    # first runs: the head's distance field built, not read from the cache (usdhair/cache.py)
    env = {**os.environ, "PYTHONHASHSEED": "0", "USDHAIR_CACHE": "off"}
    if package is not None:
        env["PYTHONPATH"] = str(package)
    # run from the package's folder: ``python -m`` puts the working directory first on
    # sys.path, so from this checkout it would import this checkout's usdhair instead
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=str(package or ROOT))
    wall = time.perf_counter() - t0
    truth, meta = load_truth(out / f"{name}.truth.npz")
    row = {"name": name, "seed": meta["features"]["seed"], "features": meta["features"],
           "triangles": meta["hair_triangles"], "wall_s": round(wall, 2), "exit_code": proc.returncode}
    if proc.returncode != 0:
        row["error"] = proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else "failed"
        return row
    info = json.loads(proc.stdout)
    row["timings_s"] = info.get("timings_s", {})
    row["peak_rss_mib"] = info.get("peak_rss_mib")
    hair = read_shot(shot).hair
    row.update(score_layer(str(layer), truth, hair_points=hair.points, hair_triangles=hair.triangles))
    return row


def _job(args):
    seed, out, data, max_tri, sets, package = args
    try:
        names = generate(seed, out, data, max_tri)
    except Exception as exc:  # a generator failure is a row, not the end of the benchmark
        import traceback

        return [{"name": f"zoo{seed:03d}", "seed": seed, "exit_code": -1, "triangles": 0, "wall_s": 0.0,
                 "features": {}, "error": f"generation failed: {type(exc).__name__}: {exc}",
                 "traceback": traceback.format_exc()}]
    return [run_shot(n, out, sets, package) for n in names]


def pair_metrics(rows: list[dict], out: Path) -> None:
    """Resolution metrics for each pair (name, name_hires), added to both rows."""
    from usdhair.evaluate import CURVATURE_KINDS, resolution_pair
    from usdhair.usd.writer import read_guides

    by = {r["name"]: r for r in rows}

    def curv(name):
        g = read_guides(out / f"{name}.hair.usda")
        xf, mm = g["parent_to_world"], g["mm_per_unit"]
        kinds = g["primvars"]["strategy"].astype(str)
        return [(c @ xf[:3, :3] + xf[3, :3]) * mm for c, k in zip(g["curves"], kinds) if k in CURVATURE_KINDS]
    for name, row in by.items():
        hi = by.get(name + "_hires")
        if hi is None or row.get("exit_code") or hi.get("exit_code"):
            continue
        m = resolution_pair(curv(name), curv(name + "_hires"))
        row.update(m)
        hi.update(m)


def summarise(rows: list[dict]) -> tuple[str, list[str]]:
    """The Markdown table (worst, p10 from the worst end, median, shots meeting the target)."""
    lines = ["| metric | target | worst (shot) | p10 from worst | median | shots meeting |",
             "|---|---|---|---|---|---|"]
    misses: list[str] = []
    for m in REPORTED:
        vals = [(r[m], r["name"]) for r in rows if isinstance(r.get(m), (int, float)) and not
                (isinstance(r.get(m), float) and math.isnan(r[m]))]
        if m.startswith("resolution_"):
            vals = [v for v in vals if not v[1].endswith("_hires")]
        if not vals:
            continue
        if m == "resolution_guide_count_ratio":
            key = lambda v: -abs(v[0] - 1.0)  # noqa: E731
        elif m in TARGETS and not worse_first(m):
            key = lambda v: v[0]  # noqa: E731
        else:
            key = lambda v: -v[0]  # noqa: E731
        vals.sort(key=key)
        arr = np.array([v[0] for v in vals], dtype=float)
        worst, worst_name = vals[0]
        k = max(0, int(math.ceil(0.1 * len(vals))) - 1)
        p10 = vals[k][0]
        med = float(np.median(arr))
        target = ""
        ok = ""
        if m in TARGETS:
            test, t = TARGETS[m]
            target = f"{test} {t}" if test != "within" else f"1 ± {t}"
            n_ok = sum(meets(m, v[0]) for v in vals)
            ok = f"{n_ok}/{len(vals)}"
            misses += [f"{n}: {m} = {_fmt(v)}" for v, n in vals if not meets(m, v)]
        lines.append(f"| `{m}` | {target} | {_fmt(worst)} ({worst_name}) | {_fmt(p10)} | {_fmt(med)} | {ok} |")
    return "\n".join(lines), misses


def _fmt(v) -> str:
    if isinstance(v, int):
        return str(v)
    return f"{v:.3g}" if abs(v) < 100 else f"{v:.0f}"


def contact_sheet(rows: list[dict], out: Path, png: Path, width: int = 260) -> None:
    """Each shot's guides over its sculpt (side and top views), coloured by kind."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    from matplotlib import pyplot as plt

    from usdhair import render
    from usdhair.usd.reader import read_shot
    from usdhair.usd.writer import read_guides

    shots = [r for r in rows if r.get("exit_code") == 0]
    cols = 8
    rows_n = int(math.ceil(2 * len(shots) / cols))
    fig, axes = plt.subplots(rows_n, cols, figsize=(cols * 2.6, rows_n * 2.9), dpi=90)
    axes = np.atleast_2d(axes)
    colour = {"field": (0.85, 0.2, 0.1)}
    k = 0
    for r in shots:
        shot = read_shot(out / f"{r['name']}.usdc")
        g = read_guides(out / f"{r['name']}.hair.usda")
        xf, mm = g["parent_to_world"], g["mm_per_unit"]
        curves = [(c @ xf[:3, :3] + xf[3, :3]) * mm for c in g["curves"]]
        kinds = g["primvars"]["strategy"].astype(str)
        cols_k = [colour.get(x, (0.1, 0.3, 0.9)) for x in kinds]
        near = np.linalg.norm(shot.head.points - shot.hair.points.mean(axis=0), axis=1) < 260
        head_tris = shot.head.triangles[np.all(near[shot.head.triangles], axis=1)]
        allp = np.concatenate([shot.hair.points, shot.head.points[near]])
        for view in ("side", "top"):
            ax = axes.flat[k]
            k += 1
            right, up = render.views(shot.up_axis)[view]
            fr = render.frame_for(allp, right, up, width)
            img, depth = render.shade([(shot.head.points, head_tris, (0.95, 0.8, 0.7)),
                                       (shot.hair.points, shot.hair.triangles, (0.78, 0.82, 0.88))], fr)
            ax.imshow(img, extent=(0, fr.width, 0, fr.height), interpolation="nearest")
            render.draw_curves(ax, curves, cols_k, fr, depth, width=0.45)
            ax.set_xlim(0, fr.width)
            ax.set_ylim(0, fr.height)
            ax.set_axis_off()
            cov = r.get("truth_coverage_2mm_aligned", float("nan"))
            ax.set_title(f"{r['name']} {view}\n{r['features']['layout']}, cov {cov:.2f}", fontsize=6)
    for ax in axes.flat[k:]:
        ax.set_axis_off()
    fig.suptitle("Sculpt zoo: guides over each sculpt (blue: curvature guides, red: traced)", fontsize=10)
    fig.tight_layout()
    fig.savefig(png, metadata={"Software": None})
    plt.close(fig)
    # 256 colours: the sheet is flat shading and lines, and a third of the size in the repo
    from PIL import Image

    Image.open(png).convert("RGB").quantize(256, method=Image.Quantize.MEDIANCUT).save(png, optimize=True)


def main(argv: list[str] | None = None) -> int:
    import zoo

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", default="101-140")
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "out" / "zoo")
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--set", dest="sets", action="append", default=[])
    parser.add_argument("--max-triangles", type=int)
    parser.add_argument("--docs", action="store_true", help="write docs/zoo.md and docs/zoo.png")
    parser.add_argument("--usdhair", type=Path, help="run the shots with the usdhair package of this checkout "
                        "(e.g. an older commit's worktree) instead of this one")
    parser.add_argument("--summary-only", action="store_true",
                        help="run nothing: summarise the zoo.jsonl already in --out (with --docs, write the docs)")
    args = parser.parse_args(argv)
    args.out = args.out.resolve()
    args.out.mkdir(parents=True, exist_ok=True)
    seeds = zoo.parse_seeds(args.seeds)
    jobs = [(s, args.out, args.data, args.max_triangles, args.sets, args.usdhair) for s in seeds]
    rows: list[dict] = []
    t0 = time.perf_counter()
    if args.summary_only:
        rows = [json.loads(line) for line in open(args.out / "zoo.jsonl", encoding="utf-8")]
        rows = [r for r in rows if r.get("seed") in set(seeds)]
        jobs = []
    else:
        # each row is kept as it comes, so a run stopped part way loses only its shots in flight
        partial = args.out / "zoo.partial.jsonl"
        partial.unlink(missing_ok=True)

        def keep(res: list[dict]) -> None:
            rows.extend(res)
            with open(partial, "a", encoding="utf-8") as f:
                for r in res:
                    f.write(json.dumps(r, sort_keys=True, default=str) + "\n")
                    print(_line(r), flush=True)
        if args.jobs > 1:
            with ProcessPoolExecutor(args.jobs) as pool:
                for res in pool.map(_job, jobs):
                    keep(res)
        else:
            for j in jobs:
                keep(_job(j))
    if not args.summary_only:
        pair_metrics(rows, args.out)
    rows.sort(key=lambda r: r["name"])
    if not args.summary_only:
        with open(args.out / "zoo.jsonl", "w", encoding="utf-8") as f:
            for r in rows:
                f.write(json.dumps(r, sort_keys=True, default=str) + "\n")
        (args.out / "zoo.partial.jsonl").unlink(missing_ok=True)
    table, misses = summarise(rows)
    failed = [f"{r['name']}: exit {r['exit_code']}: {r.get('error', '')}" for r in rows if r.get("exit_code")]
    text = (f"{len(rows)} shots from seeds {args.seeds}, {time.perf_counter() - t0:.0f} s\n\n{table}\n\n"
            + ("Failed runs:\n" + "\n".join(f"- {x}" for x in failed) + "\n\n" if failed else "")
            + ("Shots that miss a target:\n" + "\n".join(f"- {x}" for x in misses) + "\n" if misses else ""))
    (args.out / "summary.md").write_text(text, encoding="utf-8")
    print(text)
    if args.docs:
        docs = ROOT / "docs"
        write_docs(docs / "zoo.md", text)
        contact_sheet(rows, args.out, docs / "zoo.png")
    return 0


def write_docs(path: Path, text: str) -> None:
    """``docs/zoo.md``: the run's figures in place of the old ones. The text written by hand
    above the old table (what the run measured, at which commit) is kept, not overwritten: it
    is for whoever runs ``--docs`` to bring up to date."""
    head = "# Sculpt zoo: validation figures\n\n"
    if path.exists():
        old = path.read_text(encoding="utf-8")
        at = old.find("| metric |")
        # a page without a table yet keeps all of its text, the table after it
        head = old[:at] if at >= 0 else old.rstrip("\n") + "\n\n"
        # the run's own first line (shots, seeds, seconds) goes: the kept text says what ran
        text = text[text.find("| metric |"):] if "| metric |" in text else text
    path.write_text(head + text, encoding="utf-8")


def _line(r: dict) -> str:
    if r.get("exit_code"):
        return f"{r['name']}: exit {r['exit_code']} {r.get('error', '')}"
    keys = ("truth_coverage_2mm_aligned", "curv_precision_2mm", "flow_dir_err_deg_median", "vdb_flow_dir_err_deg_median",
            "dir_reversed_frac", "stray_points_5mm", "roots_on_scalp", "points_inside_head")
    return f"{r['name']} ({r['triangles']} tris, {r['wall_s']} s): " + ", ".join(
        f"{k}={_fmt(r[k])}" for k in keys if isinstance(r.get(k), (int, float)))


if __name__ == "__main__":
    raise SystemExit(main())
