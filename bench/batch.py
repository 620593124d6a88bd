#!/usr/bin/env python3
"""Batch throughput: shots per minute with 1 and 2 local workers, and on a Dask LocalCluster
with 2 workers, plus the scheduling overhead per shot (wall × workers − the shots' own time,
per shot).

    .venv/bin/python bench/batch.py [--shots 8]
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--shots", type=int, default=8)
    args = ap.parse_args(argv)
    from usdhair.batch import batch

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for i in range(args.shots):
            (tmp / "in" / f"c{i}").mkdir(parents=True)
            shutil.copy(ROOT / "samples" / "tiny_groove.usda", tmp / "in" / f"c{i}" / "tiny_groove.usda")
        pattern = str(tmp / "in" / "**" / "*.usda")

        def measure(label: str, workers: int, **kw) -> None:
            t0 = time.perf_counter()
            results, _ = batch([pattern], out_dir=tmp / f"out_{label}", force=True, **kw)
            wall = time.perf_counter() - t0
            busy = sum(r.seconds for r in results)
            assert all(r.status == "ok" for r in results), [r.message for r in results]
            rows.append((label, workers, len(results), wall, 60.0 * len(results) / wall,
                         (wall * workers - busy) / len(results), busy / len(results)))

        measure("local, 1 worker", 1, jobs=1)
        measure("local, 2 workers", 2, jobs=2)
        import distributed

        with distributed.LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None,
                                      silence_logs=40) as cluster:
            measure("Dask LocalCluster, 2 workers", 2, scheduler=cluster.scheduler_address)
    print("| run | workers | shots | wall s | shots/min | overhead s/shot | shot s (mean) |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]:.1f} | {r[4]:.1f} | {r[5]:.2f} | {r[6]:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
