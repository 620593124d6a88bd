"""Command line: ``usdhair process SHOT`` and ``usdhair inspect SHOT``.

Exit codes: 0 ok, 1 processing failed, 2 bad input or usage. User errors print one line on
stderr and no traceback (``-v`` adds the details).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from pathlib import Path
from typing import Any, Sequence

from . import __version__
from .errors import UsdhairError

log = logging.getLogger("usdhair")


class _Progress:
    """One updating line on stderr while the stages run (only on a terminal)."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.t0 = time.perf_counter()

    def __call__(self, stage: str, index: int, total: int) -> None:
        if self.enabled:
            sys.stderr.write(f"\r\033[K[{index + 1}/{total}] {stage} ({time.perf_counter() - self.t0:.1f} s)")
            sys.stderr.flush()

    def done(self) -> None:
        if self.enabled:
            sys.stderr.write("\r\033[K")
            sys.stderr.flush()


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="usdhair",
        description="Hair guide curves from a sculpted hair mesh in a USD stage (Pellegrin et al., CGI 2021).")
    parser.add_argument("--version", action="version", version=f"usdhair {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument("shot", help="input USD file (.usd, .usda, .usdc); never modified")
        p.add_argument("--hair", metavar="PATH", help="prim path of the hair mesh (overrides discovery)")
        p.add_argument("--head", metavar="PATH", help="prim path of the head mesh (overrides discovery)")
        p.add_argument("--frame", type=float, metavar="F", help="time code to read (default: the default time)")
        p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
        p.add_argument("-v", "--verbose", action="count", default=0, help="more logging (-vv for debug)")
        p.add_argument("-q", "--quiet", action="store_true", help="only errors")

    proc = sub.add_parser("process", help="extract guides and write the guides layer")
    common(proc)
    proc.add_argument("-o", "--output", metavar="OUT", help="layer to write (default: <shot>.hair.usda beside it)")
    proc.add_argument("--config", metavar="FILE.toml", help="parameters as [stage] tables")
    proc.add_argument("--set", dest="sets", action="append", default=[], metavar="STAGE.KEY=VALUE",
                      help="override one parameter, e.g. --set curvature.threshold=0.002 (repeatable)")
    proc.add_argument("--guides-path", metavar="PATH", help="prim path of the guides (default: sibling Guides)")
    proc.add_argument("--strands", type=int, metavar="N",
                      help="also grow N strands from the guides, a groom preview (as --set strands.count=N)")
    proc.add_argument("--strands-path", metavar="PATH",
                      help="prim path of the strands (default: HairStrands beside the guides)")
    proc.add_argument("--overlay-only", action="store_true",
                      help="write only the new opinions, without sublayering the input")
    proc.add_argument("--preview", action="store_true", help="also write <output stem>.png, a picture of the guides")
    proc.add_argument("--report", metavar="FILE", help="also write a report (.html, or .json for data only)")
    proc.add_argument("--memory-limit", type=float, metavar="MIB",
                      help="refuse to build a grid larger than this (MiB; default: the memory available)")
    insp = sub.add_parser("inspect", help="show what usdhair finds in a shot and what it would do")
    common(insp)
    prev = sub.add_parser("preview", help="a picture of the guides of a written layer")
    prev.add_argument("layer", help="a layer written by usdhair process")
    prev.add_argument("-o", "--output", metavar="PNG", help="picture to write (default: <layer stem>.png)")
    prev.add_argument("--colour-by", default="rootOnScalp", metavar="PRIMVAR",
                      help="colour guides by usdhair:rootOnScalp (default), strategy, region, steered, ...")
    prev.add_argument("-v", "--verbose", action="count", default=0)
    prev.add_argument("-q", "--quiet", action="store_true")
    bat = sub.add_parser("batch", help="process many shots, locally or on a Dask cluster")
    bat.add_argument("patterns", nargs="+", metavar="PATTERN", help="glob of shots, e.g. 'assets/**/*.usda'")
    bat.add_argument("--out-dir", metavar="DIR", help="write outputs here (default: beside each shot)")
    bat.add_argument("--jobs", type=int, metavar="N", help="shots at a time (default: the cores)")
    bat.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler, tcp://host:8786 or dask://host:8786")
    bat.add_argument("--config", metavar="FILE.toml", help="parameters as [stage] tables")
    bat.add_argument("--set", dest="sets", action="append", default=[], metavar="STAGE.KEY=VALUE")
    bat.add_argument("--force", action="store_true", help="process shots whose output is up to date too")
    bat.add_argument("--timeout", type=float, metavar="S", help="seconds per shot before it is killed")
    bat.add_argument("--memory-limit", type=float, metavar="MIB", help="address-space limit per shot (MiB)")
    bat.add_argument("--manifest", metavar="FILE.jsonl", help="where the manifest goes "
                     "(default: usdhair-batch.jsonl in --out-dir or here)")
    bat.add_argument("--json", action="store_true", help="print the manifest lines on stdout too")
    bat.add_argument("-v", "--verbose", action="count", default=0)
    bat.add_argument("-q", "--quiet", action="store_true")
    return parser


def _setup_logging(verbose: int, quiet: bool) -> None:
    level = logging.ERROR if quiet else (logging.DEBUG if verbose > 1 else logging.INFO if verbose else logging.WARNING)
    root = logging.getLogger("usdhair")
    root.setLevel(level)
    if not any(getattr(h, "_usdhair", False) for h in root.handlers):
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("usdhair: %(levelname)s: %(message)s"))
        handler._usdhair = True  # type: ignore[attr-defined]
        root.addHandler(handler)
    for h in root.handlers:
        if getattr(h, "_usdhair", False):
            h.setLevel(level)
            h.stream = sys.stderr


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit code."""
    parser = _parser()
    try:
        args = parser.parse_args(list(argv) if argv is not None else None)
    except SystemExit as exc:  # argparse exits 2 on usage errors, 0 on --help/--version
        return int(exc.code or 0)
    if args.command is None:
        parser.print_usage(sys.stderr)
        sys.stderr.write("usdhair: error: choose a command: process or inspect\n")
        return 2
    _setup_logging(args.verbose, args.quiet)
    try:
        if args.command == "process":
            return _process(args)
        if args.command == "batch":
            return _batch(args)
        if args.command == "preview":
            return _preview(args)
        return _inspect(args)
    except UsdhairError as exc:
        log.debug("details", exc_info=True)
        sys.stderr.write(f"usdhair: error: {exc}\n")
        return exc.exit_code
    except KeyboardInterrupt:
        sys.stderr.write("usdhair: interrupted\n")
        return 1
    except Exception as exc:  # a bug: say so in one line, details with -v
        log.debug("internal error", exc_info=True)
        sys.stderr.write(f"usdhair: internal error: {type(exc).__name__}: {exc} (run with -v for details)\n")
        return 1


def _process(args: argparse.Namespace) -> int:
    from .params import parse_set_options
    from .pipeline import process

    sets = parse_set_options(args.sets)
    if args.strands is not None:
        sets["strands.count"] = str(args.strands)
    if args.report:
        from .report import check_report_path

        check_report_path(args.report)
    progress = _Progress(sys.stderr.isatty() and not args.quiet and not args.json)
    t0 = time.perf_counter()
    try:
        res = process(args.shot, output=args.output, config=args.config, sets=sets, hair=args.hair, head=args.head,
                      frame=args.frame, guides_path=args.guides_path, strands_path=args.strands_path,
                      overlay_only=args.overlay_only, progress=progress, memory_limit_mib=args.memory_limit)
    finally:
        progress.done()
    elapsed = time.perf_counter() - t0
    n = len(res.result.guides)
    m = len(res.result.strands) if res.result.strands is not None else 0
    extra = []
    if args.preview or args.report:
        extra += _pictures(args, res)
    if args.json:
        import resource

        _print_json({"output": str(res.output), "vdb": str(res.vdb) if res.vdb else None,
                     "guides_path": res.guides_path, "guides": n, "strands": m, "strands_path": res.strands_path,
                     "strands_layer": str(res.strands_layer) if res.strands_layer else None,
                     "summary": res.result.summary,
                     "timings_s": {k: round(v, 4) for k, v in res.result.timings.items()},
                     "seconds": round(elapsed, 3),
                     "peak_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1)})
    elif not args.quiet:
        also = f" and {', '.join(extra)}" if extra else ""
        strands = f", {m} strands at {res.strands_path}" if m else ""
        strands += f" in {res.strands_layer.name}" if res.strands_layer else ""
        print(f"wrote {res.output} ({n} guides at {res.guides_path}{strands}){also} in {elapsed:.2f} s")
    return 0


def _pictures(args: argparse.Namespace, res) -> list[str]:
    from .report import preview_png, report_data, write_report
    from .usd.reader import read_shot

    shot = read_shot(args.shot, hair=args.hair, head=args.head, frame=args.frame)
    g, st = res.result.guides, res.result.strands
    png = preview_png(curves=list(g.curves), colour_values=g.get("rootOnScalp"), colour_label="rootOnScalp",
                      hair=(shot.hair.points, shot.hair.triangles), head=(shot.head.points, shot.head.triangles),
                      up_axis=res.shot_summary["upAxis"], strands=st.curves if st is not None else None,
                      title=f"{res.output.name}: {len(g)} guides" + (f", {len(st)} strands" if st is not None else ""))
    written = []
    if args.preview:
        pic = res.output.with_suffix(".png")
        pic.write_bytes(png)
        written.append(str(pic))
    if args.report:
        data = report_data(shot_summary=res.shot_summary, summary=res.result.summary, timings=res.result.timings,
                           params=res.result.params.to_dict(), primvars=g.primvars(), output=str(res.output),
                           strands=len(st) if st is not None else 0)
        written.append(str(write_report(args.report, data, png)))
    return written


def _preview(args: argparse.Namespace) -> int:
    from .report import preview_layer

    out = preview_layer(args.layer, args.output or Path(args.layer).with_suffix(".png"), colour_by=args.colour_by)
    if not args.quiet:
        print(f"wrote {out}")
    return 0


def _batch(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from .batch import batch

    if args.jobs is not None and args.jobs < 1:
        sys.stderr.write("usdhair: error: --jobs must be at least 1\n")
        return 2
    t0 = time.perf_counter()
    results, manifest = batch(args.patterns, out_dir=args.out_dir, jobs=args.jobs, scheduler=args.scheduler,
                              config=args.config, sets=args.sets, force=args.force, timeout=args.timeout,
                              memory_limit_mib=args.memory_limit, manifest=args.manifest)
    counts: dict[str, int] = {}
    for r in results:
        counts[r.status] = counts.get(r.status, 0) + 1
    if args.json:
        for r in results:
            print(json.dumps(asdict(r), sort_keys=True))
    elif not args.quiet:
        parts = ", ".join(f"{n} {s}" for s, n in sorted(counts.items()))
        print(f"{len(results)} shots in {time.perf_counter() - t0:.1f} s: {parts}; manifest {manifest}")
        for r in results:
            if r.status not in ("ok", "skipped"):
                print(f"  {r.status}: {r.input}: {r.message}")
    return 0 if all(r.status in ("ok", "skipped") for r in results) else 1


def _inspect(args: argparse.Namespace) -> int:
    from .usd.reader import read_shot
    from .usd.writer import default_output, guides_prim_path

    shot = read_shot(args.shot, hair=args.hair, head=args.head, frame=args.frame)
    info = shot.summary()
    out = default_output(shot.path)
    info["would_write"] = {"layer": str(out), "vdb": str(out.with_suffix(".vdb")),
                           "guides_path": str(guides_prim_path(shot, None)),
                           "flow": shot.flow or "falling",
                           "partingInfluence_mm": shot.parting_influence or 110.0,
                           "roots": "parting, then gravity" if shot.parting is not None else "gravity (no parting)"}
    if args.json:
        _print_json(info)
        return 0
    print(_format_inspect(info))
    return 0


def _format_inspect(info: dict[str, Any]) -> str:
    def mesh(name: str, m: dict) -> str:
        sx, sy, sz = m["size_mm"]
        return (f"{name:8} {m['path']}: {m['points']} points, {m['faces']} faces ({m['triangles']} triangles), "
                f"{sx:.1f} x {sy:.1f} x {sz:.1f} mm")
    lines = [f"stage    {info['stage']}",
             f"units    metersPerUnit {info['metersPerUnit']:g} ({info['metersPerUnit'] * 1000:g} mm per unit), "
             f"upAxis {info['upAxis']}, time {info['time']}",
             mesh("hair", info["hair"]), mesh("head", info["head"]),
             f"scalp    {info['scalp']['faces']} faces, {info['scalp']['area_mm2'] / 100:.1f} cm² ({info['scalp']['source']})"]
    part = info["parting"]
    lines.append(f"parting  {part['vertices']} vertices ({part['source']})" if part else "parting  none")
    w = info["would_write"]
    lines.append(f"would    write {w['layer']} with guides at {w['guides_path']}; roots from {w['roots']}; "
                 f"flow {w['flow']}, parting influence {w['partingInfluence_mm']:g} mm")
    for warn in info["warnings"]:
        lines.append(f"warning  {warn}")
    return "\n".join(lines)


def _print_json(data: Any) -> None:
    json.dump(data, sys.stdout, indent=2, sort_keys=True, default=str)
    sys.stdout.write("\n")


#: commands after which the console script ends the process without the interpreter's
#: teardown (see :func:`entry`); ``batch`` is not one: Dask's workers and clients shut down
#: through it
QUICK_EXIT = frozenset({"process", "preview", "inspect"})


def entry() -> None:
    """Console-script entry point.

    After a single-shot command the process ends at once (``os._exit``) once its output is
    flushed: unloading USD, OpenVDB, SciPy and Numba's LLVM at the interpreter's teardown took
    0.25–0.5 s of every ``usdhair process`` (measured on the 200k bench), after everything was
    written and closed. Not under a profiler or a tracer (``python -m cProfile``, coverage),
    which write their results at the teardown. :func:`main`, for callers in Python, returns as
    always.
    """
    code = main()
    argv = sys.argv[1:]
    command = next((a for a in argv if not a.startswith("-")), None)
    if command not in QUICK_EXIT or sys.getprofile() is not None or sys.gettrace() is not None:
        sys.exit(code)
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe (``| head``): nothing more to say there
            pass
    os._exit(code)


if __name__ == "__main__":
    entry()
