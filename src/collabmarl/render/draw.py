"""What each frame shows on top of VMAS's own rendering: agents coloured by coalition label,
short trails, community halos (VMAS geometry, so they share the camera), a caption strip with
the return so far, and, for 3D tasks, a side view of altitude. Other families (PettingZoo MPE,
MAgent2) are drawn as a plain top view of the positions read (:func:`top_view`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = [
    "PALETTE",
    "distinct_palette",
    "overlay_geoms",
    "caption",
    "side_view",
    "top_view",
    "title_bar",
    "hstack_panels",
]

PALETTE: tuple[tuple[float, float, float], ...] = (
    (0.12, 0.47, 0.71),  # blue
    (0.84, 0.15, 0.16),  # red
    (1.00, 0.50, 0.05),  # orange
    (0.58, 0.40, 0.74),  # purple
    (0.09, 0.75, 0.81),  # cyan
    (0.55, 0.34, 0.29),  # brown
    (0.89, 0.47, 0.76),  # pink
    (0.17, 0.63, 0.17),  # green, last: VMAS draws goals and targets green
)
"""Label colours (RGB in [0, 1]): tab10 without its greys and olive, green last."""

HALO_PALETTE: tuple[tuple[float, float, float], ...] = (
    (0.95, 0.77, 0.06),  # gold
    (0.20, 0.80, 0.80),  # teal
    (0.90, 0.30, 0.90),  # magenta
    (0.50, 0.80, 0.20),  # lime
    (0.40, 0.40, 0.40),  # grey
    (0.95, 0.55, 0.55),  # salmon
)
"""Community halo colours, kept apart from the label colours so the two never read as one."""


def distinct_palette(
    avoid: Sequence[Sequence[float]], *, min_distance: float = 0.35
) -> list[tuple[float, float, float]]:
    """:data:`PALETTE` less the colours within ``min_distance`` (RGB, Euclidean) of ``avoid``,
    e.g. the red team of football or VMAS's green targets; all of it if nothing is left.

    >>> distinct_palette([(0.9, 0.1, 0.1)])[:2] == [PALETTE[0], PALETTE[2]]
    True
    """
    other = np.asarray([tuple(c)[:3] for c in avoid], dtype=float).reshape(-1, 3)
    keep = [c for c in PALETTE if not len(other) or
            np.linalg.norm(other - np.asarray(c), axis=1).min() > min_distance]  # fmt: skip
    return keep or list(PALETTE)


def overlay_geoms(
    trails: Sequence[np.ndarray],
    colors: Sequence[tuple[float, float, float]],
    *,
    radius: float,
    centers: np.ndarray | None = None,
    community: Sequence[int] | np.ndarray | None = None,
) -> list[Any]:
    """VMAS render geometry for trails (one polyline per agent, ``trails[i]`` is ``[k, 2]``) and
    community halos (a translucent disc of radius ``3 * radius`` around each agent)."""
    from vmas.simulator import rendering

    geoms: list[Any] = []
    if community is not None and centers is not None:
        for (x, y), c in zip(centers, community, strict=True):
            halo = rendering.make_circle(3 * radius, filled=True)
            halo.set_color(*HALO_PALETTE[int(c) % len(HALO_PALETTE)], alpha=0.55)
            halo.add_attr(rendering.Transform(translation=(float(x), float(y))))
            geoms.append(halo)
    for trail, color in zip(trails, colors, strict=True):
        if len(trail) < 2:
            continue
        line = rendering.make_polyline([(float(x), float(y)) for x, y in trail])
        line.set_color(*color, alpha=0.6)
        line.set_linewidth(3)
        geoms.append(line)
    return geoms


def _font(size: int) -> Any:
    from PIL import ImageFont

    return ImageFont.load_default(size=size)


def caption(frame: np.ndarray, lines: Sequence[str], *, height: int = 44) -> np.ndarray:
    """Put a white strip with up to two text lines above ``frame`` ``[H, W, 3]``."""
    from PIL import Image, ImageDraw

    h, w = frame.shape[:2]
    canvas = Image.new("RGB", (w, h + height), (255, 255, 255))
    canvas.paste(Image.fromarray(frame), (0, height))
    draw = ImageDraw.Draw(canvas)
    for k, text in enumerate(lines[:2]):
        # Shrink long lines to the frame's width rather than cut them off.
        size = max(8, min(height // 3, int((w - 12) / (0.55 * max(len(text), 1)))))
        draw.text((6, 3 + k * (height // 2)), text, fill=(20, 20, 20), font=_font(size))
    return np.asarray(canvas)


def title_bar(frame: np.ndarray, title: str, *, height: int = 30) -> np.ndarray:
    """A bold-ish centred title above ``frame`` (the panels of ``--compare``)."""
    from PIL import Image, ImageDraw

    h, w = frame.shape[:2]
    canvas = Image.new("RGB", (w, h + height), (235, 235, 235))
    canvas.paste(Image.fromarray(frame), (0, height))
    draw = ImageDraw.Draw(canvas)
    font = _font(int(height * 0.6))
    width = draw.textlength(title, font=font)
    draw.text(((w - width) / 2, height * 0.15), title, fill=(0, 0, 0), font=font)
    return np.asarray(canvas)


def side_view(
    xz: np.ndarray,
    colors: Sequence[tuple[float, float, float]],
    *,
    size: tuple[int, int],
    x_range: tuple[float, float],
    z_range: tuple[float, float],
    trails: Sequence[np.ndarray] | None = None,
    targets: np.ndarray | None = None,
) -> np.ndarray:
    """A side view (x across, altitude z up) of agents ``xz [n, 2]`` as a ``size=(W, H)`` image,
    for 3D tasks whose VMAS rendering is the top view only. Targets ``[m, 2]`` are hollow."""
    from PIL import Image, ImageDraw

    w, h = size
    img = Image.new("RGB", (w, h), (250, 250, 250))
    draw = ImageDraw.Draw(img)
    (x0, x1), (z0, z1) = x_range, z_range

    def px(x: float, z: float) -> tuple[float, float]:
        return ((x - x0) / (x1 - x0) * (w - 20) + 10, h - 10 - (z - z0) / (z1 - z0) * (h - 40))

    ground = px(x0, 0.0)[1]
    draw.line([(0, ground), (w, ground)], fill=(120, 120, 120), width=2)
    draw.text((6, 4), "side view: x vs altitude z", fill=(20, 20, 20), font=_font(13))
    rgb = [tuple(int(255 * c) for c in col) for col in colors]
    if trails is not None:
        for trail, col in zip(trails, rgb, strict=True):
            if len(trail) > 1:
                draw.line([px(float(a), float(b)) for a, b in trail], fill=col, width=2)
    if targets is not None:
        for a, b in targets:
            cx, cz = px(float(a), float(b))
            draw.ellipse([cx - 7, cz - 7, cx + 7, cz + 7], outline=(0, 0, 0), width=2)
    for (a, b), col in zip(xz, rgb, strict=True):
        cx, cz = px(float(a), float(b))
        draw.ellipse([cx - 6, cz - 6, cx + 6, cz + 6], fill=col, outline=(0, 0, 0))
    return np.asarray(img)


def top_view(
    xy: np.ndarray,
    colors: Sequence[tuple[float, float, float]],
    *,
    size: int,
    bounds: tuple[float, float, float, float],
    trails: Sequence[np.ndarray] | None = None,
    community: Sequence[int] | np.ndarray | None = None,
    others: np.ndarray | None = None,
) -> np.ndarray:
    """A plain top view (x across, y up) of agents ``xy [n, 2]`` as a ``[size, size, 3]`` image,
    for families whose own rendering collab-marl cannot draw on (PettingZoo MPE, MAgent2).
    ``bounds`` is ``(x0, x1, y0, y1)``, fixed for an episode so the camera stays still;
    ``community`` draws a halo of its colour around each agent; ``others [m, 2]`` (agents of
    the other groups) are small grey dots."""
    from PIL import Image, ImageDraw

    img = Image.new("RGB", (size, size), (250, 250, 250))
    draw = ImageDraw.Draw(img)
    x0, x1, y0, y1 = bounds
    span = max(x1 - x0, y1 - y0, 1e-9)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2

    def px(x: float, y: float) -> tuple[float, float]:
        return ((x - cx) / span * (size - 40) + size / 2, size / 2 - (y - cy) / span * (size - 40))

    r = max(3.0, size / 70)
    if others is not None:
        for x, y in others:
            a, b = px(float(x), float(y))
            draw.ellipse([a - r / 2, b - r / 2, a + r / 2, b + r / 2], fill=(150, 150, 150))
    if community is not None:
        for (x, y), c in zip(xy, community, strict=True):
            a, b = px(float(x), float(y))
            halo = tuple(int(255 * v) for v in HALO_PALETTE[int(c) % len(HALO_PALETTE)])
            draw.ellipse([a - 2.5 * r, b - 2.5 * r, a + 2.5 * r, b + 2.5 * r], fill=halo)
    rgb = [tuple(int(255 * c) for c in col) for col in colors]
    if trails is not None:
        for trail, col in zip(trails, rgb, strict=True):
            if len(trail) > 1:
                draw.line([px(float(a), float(b)) for a, b in trail], fill=col, width=2)
    for (x, y), col in zip(xy, rgb, strict=True):
        a, b = px(float(x), float(y))
        draw.ellipse([a - r, b - r, a + r, b + r], fill=col, outline=(0, 0, 0))
    return np.asarray(img)


def hstack_panels(panels: Sequence[np.ndarray], *, gap: int = 6) -> np.ndarray:
    """Panels side by side on a white background, top-aligned, separated by ``gap`` pixels."""
    h = max(p.shape[0] for p in panels)
    w = sum(p.shape[1] for p in panels) + gap * (len(panels) - 1)
    out = np.full((h, w, 3), 255, dtype=np.uint8)
    x = 0
    for p in panels:
        out[: p.shape[0], x : x + p.shape[1]] = p
        x += p.shape[1] + gap
    return out
