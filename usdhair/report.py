"""What a supervisor looks at: a preview picture and a report of a run.

``preview``: the shaded sculpt and head with the guides over them from three sides (front,
side, top), headless (:mod:`usdhair.render` and matplotlib's Agg backend); guides coloured by whether their root is on the scalp, by strategy,
or by parting side; with strands, the strands too (thin, at most :data:`PREVIEW_STRANDS`). ``write_report``: per-stage counts and timings, the parameters, the
warnings (roots off the scalp, steered guides) and the preview, as HTML or JSON.
"""

from __future__ import annotations

import base64
import html
import io
import json
import logging
from pathlib import Path
from typing import Any, Mapping

import numpy as np

log = logging.getLogger(__name__)

#: a root is drawn when it lies at most this far (mm) behind the surface seen at its pixel:
#: the sculpt over the scalp, not the head in front of it
ROOT_DEPTH = 25.0
#: at most this many strands are drawn in a preview (matplotlib draws every segment)
PREVIEW_STRANDS = 6000
STRAND_COLOUR = (0.45, 0.28, 0.12)


def preview_png(*, curves: list[np.ndarray], colour_values: np.ndarray, colour_label: str,
                hair: tuple[np.ndarray, np.ndarray] | None = None, head: tuple[np.ndarray, np.ndarray] | None = None,
                up_axis: str = "Y", title: str = "", width: int = 420,
                strands: list[np.ndarray] | None = None) -> bytes:
    """A PNG (bytes) of the guides over the shaded sculpt and head from three sides (mm).

    hair, head : (points, triangles) of each mesh, world mm (drawn when given; the head is
    drawn where it lies within 250 mm of the sculpt, so a body under it does not shrink the
    picture). Guides are drawn in full where no surface hides them (they may sit 6 mm inside
    the sculpt's grooves) and faintly where one does; roots are black dots.
    strands : (K_i, 3) polylines, mm: drawn thin over the sculpt and under the guides (at
        most :data:`PREVIEW_STRANDS` of them, evenly picked), so that a strand out of the
        sculpt shows past its outline.
    """
    import matplotlib

    matplotlib.use("Agg", force=True)
    from matplotlib import pyplot as plt

    from . import render

    values = np.asarray(colour_values)
    cats = sorted(set(values.tolist()))
    cmap = plt.get_cmap("tab10")
    colour = {c: cmap(i % 10) for i, c in enumerate(cats)}
    meshes, extent = [], [np.concatenate(curves)]
    if head is not None:
        hp, ht = head
        centre = hair[0].mean(axis=0) if hair is not None else hp.mean(axis=0)
        near = np.linalg.norm(hp - centre, axis=1) < 250.0
        ht = ht[np.all(near[ht], axis=1)]
        meshes.append((hp, ht, (0.93, 0.8, 0.7)))
        extent.append(hp[np.unique(ht)] if len(ht) else hp[:0])
    if hair is not None:
        meshes.append((hair[0], hair[1], (0.78, 0.82, 0.88)))
        extent.append(hair[0])
    shown = []
    if strands is not None and len(strands):
        pick = np.unique(np.linspace(0, len(strands) - 1, min(PREVIEW_STRANDS, len(strands))).astype(np.int64))
        shown = [strands[i] for i in pick]
    allp = np.concatenate(extent)
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.6), dpi=100)
    for ax, (name, (right, up)) in zip(axes, render.views(up_axis).items()):
        fr = render.frame_for(allp, right, up, width)
        _view(ax, name, fr, meshes, curves, [colour[v] for v in values.tolist()], shown)
    handles = [plt.Line2D([], [], color=colour[c], label=f"{colour_label} = {c}") for c in cats]
    if shown:
        handles.append(plt.Line2D([], [], color=STRAND_COLOUR, label=f"strands ({len(shown)} of {len(strands)} drawn)"))
    fig.legend(handles=handles, loc="lower center", ncol=max(1, len(cats)), frameon=False)
    fig.suptitle(title)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def _view(ax, name: str, fr, meshes: list, curves: list[np.ndarray], colours: list, strands: list[np.ndarray]) -> None:
    """One view of :func:`preview_png`: the meshes, the strands, the guides and their roots."""
    from . import render

    img, depth = render.shade(meshes, fr)
    ax.imshow(img, extent=(0, fr.width, 0, fr.height), interpolation="nearest")
    if strands:
        render.draw_curves(ax, strands, [STRAND_COLOUR] * len(strands), fr, depth, width=0.25)
    render.draw_curves(ax, curves, colours, fr, depth, width=0.6 if strands else 0.8)
    # roots lie on the scalp under the sculpt: seen through it, but not through the head
    x, y, vis = render.visible(fr, np.array([c[0] for c in curves]), depth, ROOT_DEPTH)
    ax.scatter(x[vis], y[vis], s=3, c="k", linewidths=0)
    ax.scatter(x[~vis], y[~vis], s=2, c="k", linewidths=0, alpha=0.12)
    ax.set_xlim(0, fr.width)
    ax.set_ylim(0, fr.height)
    ax.set_aspect("equal")
    ax.set_title(name)
    ax.set_axis_off()


def preview_layer(layer: str | Path, output: str | Path, *, colour_by: str = "rootOnScalp") -> Path:
    """``usdhair preview``: a picture of the guides of a written layer and the meshes it names."""
    from .usd.reader import read_shot
    from .usd.writer import read_guides, read_strands

    from .errors import UsdhairError

    layer = Path(layer)
    g = read_guides(layer)
    st = read_strands(layer)
    custom = g["custom"]
    try:
        shot = read_shot(layer, hair=custom.get("hair"), head=custom.get("head"))
    except UsdhairError:
        # an --overlay-only layer holds no meshes: read them from the input it records
        shot = read_shot(layer.parent / custom.get("input", ""), hair=custom.get("hair"), head=custom.get("head"))
    xf = g["parent_to_world"]  # guides back to mm world through their parent's transform
    curves = [(c @ xf[:3, :3] + xf[3, :3]) * shot.mm_per_unit for c in g["curves"]]
    values = g["primvars"].get(colour_by)
    if values is None:
        from .errors import InputError

        raise InputError(f"{layer}: the guides have no primvar usdhair:{colour_by}; colour by one of "
                         f"{', '.join(sorted(g['primvars']))}")
    strands = None
    if st is not None:
        sx = st["parent_to_world"]
        strands = [(c @ sx[:3, :3] + sx[3, :3]) * shot.mm_per_unit for c in st["curves"]]
    png = preview_png(curves=curves, colour_values=values, colour_label=colour_by,
                      hair=(shot.hair.points, shot.hair.triangles), head=(shot.head.points, shot.head.triangles),
                      up_axis=shot.up_axis, strands=strands,
                      title=f"{layer.name}: {len(curves)} guides" + (f", {len(strands)} strands" if strands else ""))
    out = Path(output)
    out.write_bytes(png)
    return out


def report_data(*, shot_summary: Mapping[str, Any], summary: Mapping[str, Any], timings: Mapping[str, float],
                params: Mapping[str, Any], primvars: Mapping[str, np.ndarray], output: str,
                strands: int = 0) -> dict[str, Any]:
    """The report's content as plain data (``strands``: how many were written)."""
    warnings = []
    n = len(next(iter(primvars.values()))) if primvars else 0
    # the names the guides are written with (Guides.primvars())
    off = int(n - np.sum(primvars.get("usdhair:rootOnScalp", np.ones(n))))
    if off:
        warnings.append(f"{off} of {n} guide roots are not on the scalp")
    steered = int(np.sum(primvars.get("usdhair:steered", np.zeros(n))))
    if steered:
        warnings.append(f"{steered} guide(s) needed steering to reach the scalp (flagged usdhair:steered)")
    warnings += list(shot_summary.get("warnings", []))
    return {"output": output, "shot": dict(shot_summary), "guides": n, "strands": int(strands), "summary": dict(summary),
            "timings_s": {k: round(float(v), 4) for k, v in timings.items()}, "params": dict(params),
            "warnings": warnings}


def check_report_path(path: str | Path) -> Path:
    """Raise :class:`~usdhair.errors.OutputError` when a report cannot be written at ``path``
    (checked before a run, not after it)."""
    import os

    from .errors import OutputError

    path = Path(path)
    parent = path.resolve().parent
    if path.is_dir():
        raise OutputError(f"report {path} is a directory; give a file name like {path / 'report.html'}")
    if not parent.is_dir():
        raise OutputError(f"report {path}: the directory {parent} does not exist; create it first")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"report {path}: the directory {parent} is not writable")
    return path


def write_report(path: str | Path, data: Mapping[str, Any], png: bytes | None = None) -> Path:
    """Write the report as JSON (``.json``) or self-contained HTML (anything else)."""
    path = Path(path)
    if path.suffix.lower() == ".json":
        path.write_text(json.dumps(data, indent=2, sort_keys=True, default=str) + "\n", encoding="utf-8")
        return path
    esc = html.escape

    def table(rows: Mapping[str, Any]) -> str:
        body = "".join(f"<tr><th>{esc(str(k))}</th><td>{esc(json.dumps(v, default=str) if isinstance(v, (dict, list)) else str(v))}</td></tr>"
                       for k, v in rows.items())
        return f"<table>{body}</table>"

    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>usdhair report: {esc(data['output'])}</title>",
             "<style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse;margin:1em 0}"
             "th,td{border:1px solid #ccc;padding:2px 8px;text-align:left;vertical-align:top}"
             ".warn{color:#a40}</style></head><body>",
             f"<h1>usdhair: {esc(data['output'])}</h1>",
             f"<p>{data['guides']} guides"
             + (f" and {data['strands']} strands" if data.get("strands") else "")
             + f" from {esc(str(data['shot'].get('stage')))}</p>"]
    if data["warnings"]:
        parts.append("<h2>Warnings</h2><ul>" + "".join(f"<li class='warn'>{esc(w)}</li>" for w in data["warnings"])
                     + "</ul>")
    else:
        parts.append("<p>No warnings.</p>")
    if png:
        parts.append(f"<img alt='preview' src='data:image/png;base64,{base64.b64encode(png).decode()}'>")
    parts.append("<h2>Stages</h2>" + table(data["summary"]))
    parts.append("<h2>Timings (s)</h2>" + table(data["timings_s"]))
    parts.append("<h2>Parameters</h2>" + table(data["params"]))
    parts.append("<h2>Shot</h2>" + table(data["shot"]))
    parts.append("</body></html>\n")
    path.write_text("".join(parts), encoding="utf-8")
    return path
