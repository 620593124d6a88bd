"""A small software renderer for previews: shaded meshes and curves, orthographic, headless.

Meshes are drawn by splatting points sampled on every triangle (dense enough that each pixel
gets one) into a z-buffer, shaded by the angle to the viewer; curves are drawn over them by
matplotlib, full colour where they lie on or in front of the nearest surface (within
``tolerance`` mm: guides sit in grooves under the outer surface) and faint where the surface
hides them. No OpenGL, so it runs on a render farm node or in CI.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: view name -> (right, up) world axes for a Y-up frame; the viewer looks along right × up
VIEWS_Y = {"front": (np.array([1.0, 0, 0]), np.array([0, 1.0, 0])),
           "side": (np.array([0, 0, -1.0]), np.array([0, 1.0, 0])),
           "top": (np.array([1.0, 0, 0]), np.array([0, 0, -1.0]))}


def views(up_axis: str = "Y") -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Front, side and top views for a Y-up or Z-up world (the face towards +Z or −Y)."""
    if up_axis == "Y":
        return VIEWS_Y
    to_z = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # Y-up world -> Z-up world
    return {k: (r @ to_z, u @ to_z) for k, (r, u) in VIEWS_Y.items()}


@dataclass
class Frame:
    """Screen mapping of a view: pixel = (p − origin) · axes / pixel_size."""

    right: np.ndarray
    up: np.ndarray
    toward: np.ndarray
    origin: np.ndarray
    pixel: float
    width: int
    height: int

    def project(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        d = np.atleast_2d(p) - self.origin
        return d @ self.right / self.pixel, d @ self.up / self.pixel, d @ self.toward


def frame_for(points: np.ndarray, right: np.ndarray, up: np.ndarray, width: int, margin: float = 0.04) -> Frame:
    toward = np.cross(right, up)
    x, y = points @ right, points @ up
    lo = np.array([x.min(), y.min()])
    hi = np.array([x.max(), y.max()])
    span = hi - lo
    pad = margin * span.max()
    lo, hi = lo - pad, hi + pad
    pixel = (hi[0] - lo[0]) / width
    height = max(1, int(np.ceil((hi[1] - lo[1]) / pixel)))
    origin = lo[0] * right + lo[1] * up
    return Frame(right, up, toward, origin, pixel, width, height)


def _samples(points: np.ndarray, triangles: np.ndarray, pixel: float) -> tuple[np.ndarray, np.ndarray]:
    """Points on every triangle at most 0.7 pixel apart, and the triangle of each."""
    tri = points[triangles]
    edge = np.max(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2), axis=1)
    levels = np.clip(np.ceil(edge / (0.7 * pixel)), 1, 64).astype(np.int64)
    out, owner = [], []
    for n in np.unique(levels):
        sel = np.flatnonzero(levels == n)
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = (i + j) <= n
        a, b = i[keep] / n, j[keep] / n
        w = np.stack([1 - a - b, a, b], axis=1)
        if n == 1:
            w = np.concatenate([w, [[1 / 3, 1 / 3, 1 / 3]]])
        pts = np.einsum("sk,tkd->tsd", w, tri[sel]).reshape(-1, 3)
        out.append(pts)
        owner.append(np.repeat(sel, len(w)))
    return np.concatenate(out), np.concatenate(owner)


def shade(meshes: list[tuple[np.ndarray, np.ndarray, tuple[float, float, float]]], frame: Frame
          ) -> tuple[np.ndarray, np.ndarray]:
    """RGB image (H, W, 3) in [0, 1] and depth (H, W) (−inf where empty) of the meshes.

    meshes : (points (N, 3), triangles (M, 3), base colour) each.
    """
    xs, ys, zs, cols = [], [], [], []
    light = frame.toward + 0.5 * frame.up
    light /= np.linalg.norm(light)
    for pts, tris, colour in meshes:
        if len(tris) == 0:
            continue
        tri = pts[tris]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
        lum = 0.25 + 0.75 * np.abs(n @ light)
        s, owner = _samples(pts, tris, frame.pixel)
        x, y, z = frame.project(s)
        xs.append(x)
        ys.append(y)
        zs.append(z)
        cols.append(lum[owner][:, None] * np.asarray(colour)[None, :])
    image = np.ones((frame.height, frame.width, 3))
    depth = np.full((frame.height, frame.width), -np.inf)
    if not xs:
        return image, depth
    x, y, z, c = np.concatenate(xs), np.concatenate(ys), np.concatenate(zs), np.concatenate(cols)
    ix = np.floor(x).astype(np.int64)
    iy = frame.height - 1 - np.floor(y).astype(np.int64)
    ok = (ix >= 0) & (ix < frame.width) & (iy >= 0) & (iy < frame.height)
    ix, iy, z, c = ix[ok], iy[ok], z[ok], c[ok]
    flat = iy * frame.width + ix
    order = np.lexsort((-z, flat))  # nearest first within each pixel
    flat, z, c = flat[order], z[order], c[order]
    first = np.concatenate([[True], flat[1:] != flat[:-1]])
    image.reshape(-1, 3)[flat[first]] = c[first]
    depth.reshape(-1)[flat[first]] = z[first]
    return image, depth


def visible(frame: Frame, points: np.ndarray, depth: np.ndarray, tolerance: float) -> tuple[np.ndarray, ...]:
    """Projected x, y of ``points`` and (P,) whether each is at most ``tolerance`` mm behind
    the nearest surface drawn at its pixel (``depth`` from :func:`shade`)."""
    x, y, z = frame.project(points)
    ix = np.clip(np.floor(x).astype(np.int64), 0, frame.width - 1)
    iy = np.clip(frame.height - 1 - np.floor(y).astype(np.int64), 0, frame.height - 1)
    return x, y, z >= depth[iy, ix] - tolerance


def draw_curves(ax, curves: list[np.ndarray], colours: list, frame: Frame, depth: np.ndarray,
                tolerance: float = 6.0, width: float = 0.8) -> None:
    """Curves over an image drawn with ``ax.imshow(image, extent=(0, W, 0, H))``."""
    from matplotlib.collections import LineCollection

    seen, hidden, c_seen, c_hidden = [], [], [], []
    for curve, colour in zip(curves, colours):
        if len(curve) < 2:
            continue
        x, y, vis = visible(frame, curve, depth, tolerance)
        seg = np.stack([np.stack([x[:-1], y[:-1]], 1), np.stack([x[1:], y[1:]], 1)], axis=1)
        v = vis[:-1] & vis[1:]
        seen.append(seg[v])
        hidden.append(seg[~v])
        c_seen += [colour] * int(v.sum())
        c_hidden += [colour] * int((~v).sum())
    if hidden and sum(len(h) for h in hidden):
        ax.add_collection(LineCollection(np.concatenate(hidden), colors=c_hidden, linewidths=0.5 * width, alpha=0.18))
    if seen and sum(len(s) for s in seen):
        ax.add_collection(LineCollection(np.concatenate(seen), colors=c_seen, linewidths=width))
