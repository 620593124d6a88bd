#!/usr/bin/env python3
"""Fuzz ``usdhair process`` with seeded mutations of one small shot.

    .venv/bin/python bench/fuzz.py [--runs 1000] [--jobs 2] [--out bench/out/fuzz] [--seed0 0]

The base shot is the sculpt zoo's test seed 989 (an open whorl of quads on the procedural
head, Z-up, centimetres) at the fewest triangles the generator allows it (about 20k: it
keeps edges under 3.5 mm). Each run mutates one thing, chosen by its seed, in the
hair, the head, the scalp, the parting, a transform or the stage's units (NaN, infinities,
1e38, zero, negative and singular scales, out-of-range and negative indices, wrong lengths,
empty arrays), writes the mutated stage and runs ``usdhair process`` on it in a subprocess
with a 60 s limit. Every run must end in time with exit 0, 1 or 2 and a one-line message;
anything else (a traceback, a signal, a timeout) is a finding. ``fuzz.jsonl`` in ``--out``
has one line per run; the table of outcomes per mutation kind is printed and written to
``summary.md`` there.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from collections import Counter, defaultdict
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
BASE_SEED, BASE_TRIANGLES = 989, 6000
TIMEOUT = 60.0

BAD_VALUES = [float("nan"), float("inf"), -float("inf"), 1e38, -1e38, 1e7, 0.0]


def base_shot(out: Path) -> Path:
    """Generate (once) the small shot every mutation starts from."""
    sys.path.insert(0, str(ROOT / "samples"))
    import zoo  # noqa: E402  (the samples folder is not a package)

    name = zoo.shot_names(BASE_SEED, zoo.features(BASE_SEED))[0][0]
    if not [p for p in out.glob(f"{name}.us*") if ".hair." not in p.name]:
        subprocess.run([sys.executable, str(ROOT / "samples" / "zoo.py"), "--seeds", str(BASE_SEED), "--out",
                        str(out), "--max-triangles", str(BASE_TRIANGLES)], check=True)
    return next(p for p in sorted(out.glob(f"{name}.us*")) if ".hair." not in p.name)


def _meshes(stage):
    from pxr import UsdGeom

    hair = head = None
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Mesh):
            name = prim.GetName().lower()
            if "hair" in name or prim.HasAPI("HairSculptAPI"):
                hair = UsdGeom.Mesh(prim)
            elif "head" in name:
                head = UsdGeom.Mesh(prim)
    return hair, head


def _set_points(mesh, rng: np.random.Generator) -> str:
    from pxr import Vt

    pts = np.array(mesh.GetPointsAttr().Get(), dtype=np.float64)
    how = rng.integers(4)
    if how == 0:
        pts[rng.integers(len(pts))] = rng.choice(BAD_VALUES)
        what = "one vertex set to a bad value"
    elif how == 1:
        pts *= rng.choice([1e-9, 1e9, 0.0, -1.0])
        what = "all points scaled"
    elif how == 2:
        pts = pts[: rng.integers(0, max(1, len(pts) // 2))]
        what = "points truncated"
    else:
        pts += rng.normal(0, rng.choice([0.01, 1.0, 100.0]), pts.shape)
        what = "noise on every point"
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(pts, dtype=np.float32)))
    return what


def _set_topology(mesh, rng: np.random.Generator) -> str:
    from pxr import Vt

    idx = np.array(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64)
    counts = np.array(mesh.GetFaceVertexCountsAttr().Get(), dtype=np.int64)
    how = rng.integers(4)
    if how == 0:
        idx[rng.integers(len(idx))] = rng.choice([-1, 10 ** 8])
        what = "an index out of range"
    elif how == 1:
        counts[rng.integers(len(counts))] = rng.choice([0, 1, 2, 50])
        what = "a face with a bad vertex count"
    elif how == 2:
        idx, counts = idx[:0], counts[:0]
        what = "no faces"
    else:
        idx = idx[: len(idx) - 1]
        what = "indices one short of the counts"
    mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray([int(i) for i in idx]))
    mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray([int(c) for c in counts]))
    return what


def _set_indices_or_weights(prim, rng: np.random.Generator, n_faces: int, name: str) -> str:
    from pxr import Sdf, UsdGeom, Vt

    for child in prim.GetChildren():
        if child.IsA(UsdGeom.Subset):
            attr = UsdGeom.Subset(child).GetIndicesAttr()
            idx = np.array(attr.Get(), dtype=np.int64)
            how = rng.integers(3)
            if how == 0:
                idx = np.concatenate([idx, [n_faces + 5]])
            elif how == 1:
                idx = idx[:0]
            else:
                idx = np.concatenate([idx, [-3]])
            attr.Set(Vt.IntArray([int(i) for i in idx]))
            return f"subset {child.GetName()}: {['index out of range', 'empty', 'negative index'][how]}"
    for pv in UsdGeom.PrimvarsAPI(prim).GetPrimvars():
        if "usdhair" in pv.GetName():
            vals = np.array(pv.Get(), dtype=np.float64)
            how = rng.integers(3)
            if how == 0:
                vals = vals[: len(vals) // 2]
            elif how == 1:
                vals[:] = float("nan")
            else:
                vals[:] = 0.0
            pv.Set(Vt.FloatArray([float(v) for v in vals]))
            return f"primvar {pv.GetPrimvarName()}: {['wrong length', 'all NaN', 'all zero'][how]}"
    # none authored (a style without a parting): author one of the wrong length
    UsdGeom.PrimvarsAPI(prim).CreatePrimvar(f"usdhair:{name}", Sdf.ValueTypeNames.FloatArray,
                                            UsdGeom.Tokens.uniform).Set(Vt.FloatArray([1.0] * 3))
    return f"a {name} primvar of the wrong length"


def _set_transform(stage, rng: np.random.Generator) -> str:
    from pxr import Gf, UsdGeom

    prim = stage.GetDefaultPrim() or next(iter(stage.GetPseudoRoot().GetChildren()))
    xf = UsdGeom.Xformable(prim)
    how = rng.integers(4)
    s = float(rng.choice([0.0, float("nan"), 1e30, 1e-30, -1.0]))
    if how == 0:
        xf.AddScaleOp(opSuffix="fuzz").Set(Gf.Vec3f(s, s, s))
        return f"uniform scale {s} on the root"
    if how == 1:
        xf.AddScaleOp(opSuffix="fuzz").Set(Gf.Vec3f(1.0, 0.0, 1.0))
        return "a singular scale on the root"
    if how == 2:
        xf.AddTranslateOp(opSuffix="fuzz").Set(Gf.Vec3d(s, 0.0, 0.0))
        return f"translate {s} on the root"
    m = Gf.Matrix4d(*[float(v) for v in rng.normal(0, 1, 16)])
    xf.AddTransformOp(opSuffix="fuzz").Set(m)
    return "a random 4x4 matrix on the root"


def _set_units(stage, rng: np.random.Generator) -> str:
    from pxr import UsdGeom

    if rng.integers(2):
        v = float(rng.choice([0.0, -1.0, float("nan"), 1e-12, 1e12]))
        stage.SetMetadata("metersPerUnit", v)
        return f"metersPerUnit {v}"
    stage.SetMetadata("upAxis", str(rng.choice(["X", "", "W"])))
    return "a bad upAxis"


def mutate(base: Path, seed: int, dest: Path) -> tuple[str, str]:
    """Write one mutated copy of ``base`` to ``dest``; returns (kind, what was done)."""
    from pxr import Usd

    rng = np.random.default_rng(seed)
    stage = Usd.Stage.Open(str(base))
    stage.Flatten().Export(str(dest))
    stage = Usd.Stage.Open(str(dest))
    hair, head = _meshes(stage)
    kind = str(rng.choice(["hair_points", "hair_topology", "head_points", "head_topology", "scalp", "parting",
                           "transform", "units"]))
    if kind == "hair_points":
        what = _set_points(hair, rng)
    elif kind == "hair_topology":
        what = _set_topology(hair, rng)
    elif kind == "head_points":
        what = _set_points(head, rng)
    elif kind == "head_topology":
        what = _set_topology(head, rng)
    elif kind == "scalp":
        what = _set_indices_or_weights(head.GetPrim(), rng, len(head.GetFaceVertexCountsAttr().Get()), "scalp")
    elif kind == "parting":
        what = _set_indices_or_weights(hair.GetPrim(), rng, len(hair.GetFaceVertexCountsAttr().Get()), "parting")
    elif kind == "transform":
        what = _set_transform(stage, rng)
    else:
        what = _set_units(stage, rng)
    stage.GetRootLayer().Save()
    return kind, what


def run_one(base: Path, seed: int, out: Path) -> dict:
    shot = out / f"fuzz{seed:04d}.usda"
    try:
        kind, what = mutate(base, seed, shot)
    except Exception as exc:  # noqa: BLE001  (USD refused the mutation itself: not a finding)
        return {"seed": seed, "kind": "refused by USD", "what": str(exc)[:120], "exit_code": None,
                "outcome": "not run", "wall_s": 0.0, "message": ""}
    cmd = [str(ROOT / ".venv" / "bin" / "usdhair"), "process", str(shot), "-q"]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT)
        code, err = proc.returncode, proc.stderr.strip()
    except subprocess.TimeoutExpired:
        code, err = "timeout", ""
    wall = time.perf_counter() - t0
    lines = [ln for ln in err.splitlines() if ln.strip()]
    outcome = {0: "ok", 1: "failed (1)", 2: "bad input (2)", "timeout": f"timeout (> {TIMEOUT:g} s)"}.get(
        code, f"crash ({code})")
    if code in (1, 2) and (not lines or "Traceback" in err):
        outcome = f"exit {code} without a one-line message"
    for p in out.glob(f"fuzz{seed:04d}*"):
        p.unlink()
    return {"seed": seed, "kind": kind, "what": what, "exit_code": code, "outcome": outcome,
            "wall_s": round(wall, 2), "message": lines[-1][:200] if lines else ""}


def table(rows: list[dict]) -> str:
    outcomes = sorted({r["outcome"] for r in rows})
    by_kind: dict[str, Counter] = defaultdict(Counter)
    for r in rows:
        by_kind[r["kind"]][r["outcome"]] += 1
    lines = ["| mutation | runs | " + " | ".join(outcomes) + " | slowest s |",
             "|---|---|" + "---|" * len(outcomes) + "---|"]
    for kind in sorted(by_kind):
        n = sum(by_kind[kind].values())
        slow = max(r["wall_s"] for r in rows if r["kind"] == kind)
        lines.append(f"| {kind} | {n} | " + " | ".join(str(by_kind[kind][o]) for o in outcomes) + f" | {slow:.1f} |")
    lines.append(f"| all | {len(rows)} | " + " | ".join(str(sum(by_kind[k][o] for k in by_kind)) for o in outcomes)
                 + f" | {max(r['wall_s'] for r in rows):.1f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--seed0", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "out" / "fuzz")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    base = base_shot(args.out)
    seeds = range(args.seed0, args.seed0 + args.runs)
    rows = []
    with ThreadPoolExecutor(args.jobs) as pool, open(args.out / "fuzz.jsonl", "w") as log:
        for row in pool.map(lambda s: run_one(base, s, args.out), seeds):
            rows.append(row)
            log.write(json.dumps(row) + "\n")
            log.flush()
    text = table(rows)
    findings = [r for r in rows if not r["outcome"].startswith(("ok", "failed (1)", "bad input (2)"))]
    text += f"\n\n{len(findings)} findings (a crash, a timeout or an exit without a message)\n"
    text += "".join(f"- seed {r['seed']} ({r['kind']}: {r['what']}): {r['outcome']} {r['message']}\n" for r in findings)
    (args.out / "summary.md").write_text(text)
    print(text)
    return 1 if findings else 0


if __name__ == "__main__":
    sys.exit(main())
