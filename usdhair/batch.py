"""``usdhair batch``: many shots, each exactly as ``usdhair process`` would do it.

Every shot runs in its own process (``python -m usdhair process ... --json``), so a crash or
a memory blow-up stays with that shot; a per-shot timeout and address-space limit are
enforced. Locally a pool of ``jobs`` threads keeps that many shots running; with a Dask
``scheduler`` address the same per-shot command runs on the cluster's workers (which need
only usdhair installed and the paths on shared storage). A manifest (JSON lines) records every
shot; a shot whose output is up to date (same input bytes, parameters and usdhair version,
as recorded in the output's customLayerData) is skipped unless ``force``.
"""

from __future__ import annotations

import glob
import json
import logging
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

from .errors import InputError
from .params import PipelineParams, load_params

log = logging.getLogger(__name__)


@dataclass
class ShotJob:
    """One shot of a batch: what to run, and where."""

    input: str
    output: str
    argv: list[str]
    timeout: float | None = None
    memory_limit_mib: float | None = None


@dataclass
class ShotResult:
    """One manifest line."""

    input: str
    output: str
    status: str                 # ok | failed | skipped | timeout | crashed
    exit_code: int | None
    message: str
    guides: int | None = None
    seconds: float = 0.0
    peak_rss_mib: float | None = None
    worker: str = field(default="local")


def find_shots(patterns: Iterable[str], *, exclude_dir: Path | None = None) -> list[Path]:
    """Files matching the glob patterns (``**`` recursive), sorted, without usdhair's own
    outputs (``*.hair.usd*``) and without anything inside ``exclude_dir``."""
    seen: set[Path] = set()
    for pattern in patterns:
        matches = glob.glob(pattern, recursive=True)
        if not matches and not glob.has_magic(pattern) and Path(pattern).exists():
            matches = [pattern]
        for m in matches:
            p = Path(m)
            if not p.is_file() or p.suffix not in (".usd", ".usda", ".usdc", ".usdz"):
                continue
            if ".hair." in p.name:
                continue
            if exclude_dir is not None and exclude_dir.resolve() in p.resolve().parents:
                continue
            seen.add(p.resolve())
    return sorted(seen)


def output_for(shot: Path, shots: list[Path], out_dir: Path | None) -> Path:
    """``<shot>.hair.usda`` beside the shot, or under ``out_dir`` keeping the folders below the
    shots' common root (so two shots with the same name do not collide)."""
    name = shot.stem + ".hair.usda"
    if out_dir is None:
        return shot.with_name(name)
    root = Path(os.path.commonpath([str(s.parent) for s in shots]))
    return out_dir / shot.parent.relative_to(root) / name


def up_to_date(shot: Path, output: Path, params: PipelineParams, options: dict[str, Any]) -> bool:
    """Whether ``output`` was written by this usdhair from these bytes with these parameters."""
    if not output.exists():
        return False
    from .pipeline import request_signature
    from .usd.writer import STRANDS_SUFFIX, recorded_provenance

    recorded = recorded_provenance(output)
    want = request_signature(shot, params, **options)
    vdb = output.with_suffix(".vdb")
    # a text layer with strands keeps them in a binary layer beside it
    strands = output.with_name(output.stem + STRANDS_SUFFIX)
    beside = strands.exists() or not (params.strands.count > 0 and output.suffix == ".usda")
    return all(recorded.get(k) == v for k, v in want.items()) and vdb.exists() and beside


def _limit_memory(mib: float | None) -> Callable[[], None] | None:
    if not mib:
        return None

    def apply() -> None:  # runs in the child before exec
        import resource

        limit = int(mib * 1024 * 1024)
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    return apply


def run_job(job: ShotJob) -> ShotResult:
    """Run one shot in a child process (called locally or on a Dask worker)."""
    import socket

    t0 = time.perf_counter()
    worker = socket.gethostname()
    try:
        # one BLAS thread (the pipeline uses one anyway): under an address-space limit,
        # OpenBLAS's thread server spins in its allocator at exit and the shot never ends
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"} if job.memory_limit_mib else None
        proc = subprocess.run(job.argv, capture_output=True, text=True, timeout=job.timeout,
                              preexec_fn=_limit_memory(job.memory_limit_mib), env=env)
    except subprocess.TimeoutExpired:
        return ShotResult(job.input, job.output, "timeout", None, f"no result after {job.timeout:g} s; killed",
                          seconds=time.perf_counter() - t0, worker=worker)
    seconds = time.perf_counter() - t0
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("usdhair:")]
    message = errors[-1] if errors else (proc.stderr.strip().splitlines() or [""])[-1]
    if proc.returncode == 0:
        try:
            data = json.loads(proc.stdout)
        except json.JSONDecodeError:
            data = {}
        return ShotResult(job.input, job.output, "ok", 0, "", data.get("guides"), seconds, data.get("peak_rss_mib"),
                          worker)
    if proc.returncode in (1, 2):
        return ShotResult(job.input, job.output, "failed", proc.returncode, message, seconds=seconds, worker=worker)
    # killed by a signal (negative) or any other code: a crash, e.g. the memory limit
    why = f"killed by signal {-proc.returncode}" if proc.returncode < 0 else f"exit code {proc.returncode}"
    return ShotResult(job.input, job.output, "crashed", proc.returncode, f"{why}: {message}".strip(": "),
                      seconds=seconds, worker=worker)


def plan(patterns: Iterable[str], *, out_dir: str | Path | None = None, config: str | None = None,
         sets: Iterable[str] = (), force: bool = False, timeout: float | None = None,
         memory_limit_mib: float | None = None, python: str | None = None) -> tuple[list[ShotJob], list[ShotResult]]:
    """The jobs to run and the shots skipped as up to date."""
    params, set_items = load_params(config, sets)
    out = Path(out_dir) if out_dir else None
    if out is not None:
        if out.exists() and not out.is_dir():
            raise InputError(f"--out-dir {out} is a file")
        out.mkdir(parents=True, exist_ok=True)
    shots = find_shots(patterns, exclude_dir=out)
    if not shots:
        raise InputError(f"no USD files match {' '.join(patterns)}")
    jobs, skipped = [], []
    exe = python or sys.executable
    for shot in shots:
        output = output_for(shot, shots, out)
        output.parent.mkdir(parents=True, exist_ok=True)
        options = {"hair": None, "head": None, "frame": None, "guides_path": None, "overlay_only": False}
        if not force and up_to_date(shot, output, params, options):
            skipped.append(ShotResult(str(shot), str(output), "skipped", 0, "up to date (input, parameters and "
                                      "version unchanged since the last output)"))
            continue
        argv = [exe, "-m", "usdhair", "process", str(shot), "-o", str(output), "--json", "-q"]
        if config:
            argv += ["--config", str(Path(config).resolve())]
        for item in sets:
            argv += ["--set", item]
        if memory_limit_mib:
            # grids are refused with a message before the address-space limit would kill the shot
            argv += ["--memory-limit", f"{0.8 * memory_limit_mib:g}"]
        jobs.append(ShotJob(str(shot), str(output), argv, timeout, memory_limit_mib))
    return jobs, skipped


def run_local(jobs: list[ShotJob], *, workers: int, on_result: Callable[[ShotResult], None]) -> list[ShotResult]:
    """Run jobs with at most ``workers`` child processes at a time."""
    results = []
    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        for fut in as_completed([pool.submit(run_job, j) for j in jobs]):
            r = fut.result()
            on_result(r)
            results.append(r)
    return results


def run_dask(jobs: list[ShotJob], *, scheduler: str, on_result: Callable[[ShotResult], None]) -> list[ShotResult]:
    """Run jobs on an existing Dask distributed cluster (``tcp://host:8786`` or ``dask://``)."""
    try:
        from distributed import Client, as_completed as dask_completed
    except ImportError:
        raise InputError("--scheduler needs Dask's 'distributed' package: pip install distributed") from None
    address = "tcp://" + scheduler[len("dask://"):] if scheduler.startswith("dask://") else scheduler
    try:
        client = Client(address, timeout="20s")
    except OSError as exc:
        raise InputError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
    results = []
    try:
        futures = [client.submit(run_job, j, pure=False, key=f"usdhair-{i}-{Path(j.input).stem}")
                   for i, j in enumerate(jobs)]
        for fut in dask_completed(futures):
            try:
                r = fut.result()
            except Exception as exc:  # the worker died under the task
                j = jobs[futures.index(fut)]
                r = ShotResult(j.input, j.output, "crashed", None, f"worker failed: {exc}")
            on_result(r)
            results.append(r)
    finally:
        client.close()
    return results


def batch(patterns: Iterable[str], *, out_dir: str | Path | None = None, jobs: int | None = None,
          scheduler: str | None = None, config: str | None = None, sets: Iterable[str] = (), force: bool = False,
          timeout: float | None = None, memory_limit_mib: float | None = None,
          manifest: str | Path | None = None) -> tuple[list[ShotResult], Path]:
    """Process every shot matched; returns the results in input order and the manifest path."""
    patterns = list(patterns)
    todo, skipped = plan(patterns, out_dir=out_dir, config=config, sets=sets, force=force, timeout=timeout,
                         memory_limit_mib=memory_limit_mib)
    man = Path(manifest) if manifest else (Path(out_dir) if out_dir else Path.cwd()) / "usdhair-batch.jsonl"
    man.parent.mkdir(parents=True, exist_ok=True)
    tmp = man.with_name(man.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as fh:
        def record(r: ShotResult) -> None:
            fh.write(json.dumps(asdict(r), sort_keys=True) + "\n")
            fh.flush()
            level = logging.INFO if r.status in ("ok", "skipped") else logging.WARNING
            log.log(level, "%s: %s%s", r.input, r.status, f" ({r.message})" if r.message else "")
        for r in skipped:
            record(r)
        if scheduler:
            done = run_dask(todo, scheduler=scheduler, on_result=record)
        else:
            done = run_local(todo, workers=jobs or os.cpu_count() or 1, on_result=record)
    os.replace(tmp, man)
    order = {p: i for i, p in enumerate(sorted({r.input for r in skipped + done}))}
    return sorted(skipped + done, key=lambda r: order[r.input]), man
