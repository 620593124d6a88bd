#!/usr/bin/env python3
"""The groom preview on sculpt-zoo shots: what ``usdhair process --strands N`` gives, scored
against each shot's ground truth with :func:`usdhair.evaluate.strand_metrics`.

    .venv/bin/python bench/strands.py [--seeds 124,134,140] [--zoo DIR] [--out DIR]
                                      [--count 50000] [--big 200000] [--docs]

Shots come from ``--zoo`` when it holds them (``zooNNN.usdc`` and ``zooNNN.truth.npz``, read
only), else they are generated into ``--out`` as ``bench/zoo.py`` does. Per shot, three runs
of the CLI, each in its own process: without strands (the baseline), with ``--count``
strands (``.usda``, the default output, its strands in ``.strands.usdc`` beside it; scored)
and with ``--big`` strands (``.usdc``; time, peak memory and size). ``extra_s`` is the strands stage plus the extra time writing takes,
against the baseline: the time beyond the guides' own (wall clock; ``extra_cpu_s`` the extra
CPU seconds of the whole run, which a machine busy with other work inflates less;
``load_1min`` how busy it was). ``strands.jsonl`` in ``--out`` has one
object per shot, ``strands.md`` the table: per metric the worst shot, the 10 % point from the
worst end and the median. ``--docs`` adds that table to ``docs/strands.md`` as a new section
(the runs before it stay).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "samples"))

#: the issue's targets: metric -> (test, value)
TARGETS = {
    "strand_in_volume_share": (">=", 0.98),
    "outer_within_3mm": (">=", 0.9),
    "strand_dir_err_deg_median": ("<=", 8.0),
    "strand_points_inside_head": ("<=", 0),
    "strands_crossing_part": ("<=", 0),
    "extra_s": ("<=", 5.0),
    "big_peak_rss_mib": ("<=", 2048.0),
}
REPORTED = ["strand_in_volume_share", "outer_within_3mm", "strand_dir_err_deg_median", "guide_dir_err_deg_median",
            "strand_dir_err_deg_p90", "strand_stray_mm_max", "strand_points_inside_head", "strands_crossing_part",
            "truth_crossing_part", "extra_s", "extra_cpu_s", "strands_s", "big_extra_s", "big_extra_cpu_s",
            "big_peak_rss_mib", "peak_rss_mib", "load_1min",
            "layer_mib", "strands_layer_mib", "big_layer_mib", "strands", "ended_early_share"]
#: larger is better for these (the others: smaller is better)
HIGHER = {"strand_in_volume_share", "outer_within_3mm", "strands"}


def shot_files(seed: int, zoo_dir: Path | None, out: Path) -> tuple[Path, Path]:
    """The shot and its truth: from ``zoo_dir`` when there, else generated into ``out``."""
    name = f"zoo{seed:03d}"
    if zoo_dir is not None and (zoo_dir / f"{name}.usdc").exists():
        return zoo_dir / f"{name}.usdc", zoo_dir / f"{name}.truth.npz"
    import zoo

    if not (out / f"{name}.usdc").exists():
        zoo.build(seed, out, ROOT.parent / "shared" / "data", {"pair": False}, log=lambda *a: None)
    return out / f"{name}.usdc", out / f"{name}.truth.npz"


def cli(shot: Path, layer: Path, *args: str) -> dict:
    """``usdhair process`` in a process of its own; its --json and wall time.

    It runs under ``sh``, which forks it: Linux keeps a process's peak memory across
    ``execve``, so a child forked straight from this process (gigabytes after scoring) would
    report this one's peak as its own."""
    cmd = [sys.executable, "-m", "usdhair", "process", str(shot), "-o", str(layer), "--json", "-q", *args]
    t0 = time.perf_counter()
    c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    proc = subprocess.run(["sh", "-c", '"$@"; exit $?', "sh", *cmd], capture_output=True, text=True, cwd=str(ROOT),
                          env={**os.environ, "PYTHONHASHSEED": "0", "PYTHONPATH": str(ROOT)})
    c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: exit {proc.returncode}: {proc.stderr.strip()[-500:]}")
    info = json.loads(proc.stdout)
    info["wall_s"] = time.perf_counter() - t0
    # CPU seconds, user and system: what a busy machine inflates least
    info["cpu_s"] = (c1.ru_utime - c0.ru_utime) + (c1.ru_stime - c0.ru_stime)
    return info


def world(back: dict) -> np.ndarray:
    xf = back["parent_to_world"]
    return (back["points"] @ xf[:3, :3] + xf[3, :3]) * back["mm_per_unit"]


def score(shot_path: Path, truth_path: Path, layer: Path) -> dict:
    """:func:`strand_metrics` of the layer's strands, and the guides' own direction error."""
    import zoo

    from usdhair.evaluate import Truth, _dense, flow_errors, strand_metrics
    from usdhair.usd.reader import read_shot
    from usdhair.usd.writer import read_guides, read_strands

    shot = read_shot(shot_path)
    t = zoo.load_truth(truth_path)
    tri_face = np.repeat(np.arange(len(t["head_counts"])), t["head_counts"] - 2)
    truth = Truth(t["visible"], t["whole"], t["strand_layer"], t["head_points"], t["head_triangles"],
                  t["scalp_faces"][tri_face])
    back = read_strands(layer)
    m = int(back["counts"][0])
    strands = world(back).reshape(len(back["counts"]), m, 3)
    parting = shot.hair.points[shot.parting] if shot.parting is not None else None
    out = strand_metrics(strands, truth, hair_points=shot.hair.points, hair_triangles=shot.hair.triangles,
                         parting_points=parting, gravity=shot.gravity)
    g = read_guides(layer)
    gx = g["parent_to_world"]
    gp, gt, _ = _dense([(c @ gx[:3, :3] + gx[3, :3]) * g["mm_per_unit"] for c in g["curves"]])
    wp, wt, wown = _dense(truth.whole)
    ang, has = flow_errors(gp, gt, wp, wt, np.asarray(truth.layer)[wown])
    out["guide_dir_err_deg_median"] = float(np.median(ang[has])) if has.any() else float("nan")
    out["features"] = t["meta"]["features"]
    return out


def run_shot(seed: int, args) -> dict:
    shot, truth = shot_files(seed, args.zoo, args.out)
    name = shot.stem
    base = cli(shot, args.out / f"{name}.base.hair.usda")
    layer = args.out / f"{name}.hair.usda"
    run = cli(shot, layer, "--strands", str(args.count))
    big_layer = args.out / f"{name}.big.hair.usdc"
    big = cli(shot, big_layer, "--strands", str(args.big))
    side = layer.with_name(layer.stem + ".strands.usdc")  # where a text layer keeps its strands
    row = {"name": name, "seed": seed, "guides": run["guides"], "strands": run["strands"],
           "strands_s": run["timings_s"]["strands"],
           "extra_s": run["timings_s"]["strands"] + run["timings_s"]["write"] - base["timings_s"]["write"],
           "extra_cpu_s": run["cpu_s"] - base["cpu_s"], "big_extra_cpu_s": big["cpu_s"] - base["cpu_s"],
           "load_1min": os.getloadavg()[0],
           "big_strands": big["strands"], "big_extra_s": big["timings_s"]["strands"] + big["timings_s"]["write"]
           - base["timings_s"]["write"], "peak_rss_mib": run["peak_rss_mib"], "big_peak_rss_mib": big["peak_rss_mib"],
           "base_peak_rss_mib": base["peak_rss_mib"], "guides_s": sum(v for k, v in base["timings_s"].items()),
           "layer_mib": layer.stat().st_size / 2 ** 20, "strands_layer_mib": side.stat().st_size / 2 ** 20,
           "big_layer_mib": big_layer.stat().st_size / 2 ** 20,
           "ended_early_share": run["summary"]["strands"]["ended_early"] / max(run["strands"], 1),
           "summary": run["summary"]["strands"]}
    row.update(score(shot, truth, layer))
    for p in (args.out / f"{name}.base.hair.usda", args.out / f"{name}.base.hair.vdb", big_layer,
              big_layer.with_suffix(".vdb")):
        p.unlink(missing_ok=True)
    return row


def summarise(rows: list[dict]) -> str:
    """Per metric: the target, the worst shot, the 10 % point from the worst end, the median
    and how many shots meet the target."""
    lines = ["| metric | target | worst (shot) | p10 from worst | median | shots meeting |", "|---|---|---|---|---|---|"]
    for m in REPORTED:
        vals = [(r[m], r["name"]) for r in rows if isinstance(r.get(m), (int, float)) and not math.isnan(r[m])]
        if not vals:
            continue
        vals.sort(key=(lambda v: v[0]) if m in HIGHER else (lambda v: -v[0]))
        k = max(0, int(math.ceil(0.1 * len(vals))) - 1)
        target, ok = "", ""
        if m in TARGETS:
            test, t = TARGETS[m]
            target = f"{test} {t:g}"
            ok = f"{sum((v >= t) if test == '>=' else (v <= t) for v, _ in vals)}/{len(vals)}"
        med = float(np.median([v for v, _ in vals]))
        lines.append(f"| `{m}` | {target} | {_fmt(vals[0][0])} ({vals[0][1]}) | {_fmt(vals[k][0])} | {_fmt(med)} | {ok} |")
    return "\n".join(lines)


def _fmt(v) -> str:
    if isinstance(v, int) or (isinstance(v, float) and v.is_integer() and abs(v) >= 100):
        return str(int(v))
    return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", default="124,134,140,116,101,136,118,110")
    parser.add_argument("--zoo", type=Path, default=Path("/tmp/zoo/val2"), help="pre-generated shots (read only)")
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "out" / "strands")
    parser.add_argument("--count", type=int, default=50000)
    parser.add_argument("--big", type=int, default=200000)
    parser.add_argument("--docs", action="store_true", help="write the table into docs/strands.md")
    args = parser.parse_args(argv)
    args.out = args.out.resolve()
    args.out.mkdir(parents=True, exist_ok=True)
    import zoo

    t0 = time.perf_counter()
    rows = []
    for seed in zoo.parse_seeds(args.seeds):
        row = run_shot(seed, args)
        rows.append(row)
        print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()
                          if k not in ("features", "summary")}), flush=True)
    with open(args.out / "strands.jsonl", "w", encoding="utf-8") as f:
        for r in rows:
            f.write(json.dumps(r, sort_keys=True, default=str) + "\n")
    text = (f"{len(rows)} zoo shots ({', '.join(r['name'] for r in rows)}), {args.count} strands scored, "
            f"{args.big} timed; {time.perf_counter() - t0:.0f} s\n\n{summarise(rows)}\n")
    (args.out / "strands.md").write_text(text, encoding="utf-8")
    print(text)
    if args.docs:
        append_docs(ROOT / "docs" / "strands.md", text, _commit())
    return 0


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              cwd=str(ROOT), check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "an unknown commit"


def append_docs(path: Path, text: str, commit: str) -> None:
    """``docs/strands.md`` keeps the history of its runs: this one is added as a new section
    (named by the commit), never written over the ones before."""
    old = path.read_text(encoding="utf-8") if path.exists() else "# Groom preview: strands on zoo shots\n"
    path.write_text(old.rstrip("\n") + f"\n\n## Run at {commit}\n\n" + text, encoding="utf-8")


if __name__ == "__main__":
    sys.exit(main())
