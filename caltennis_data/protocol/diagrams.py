"""Top-down pictures of a layout on the court model: the guide's layout diagrams and the check
report's placement diagram (calibrated cameras against where the layout puts them).

Drawn with matplotlib (Agg) from :data:`caltennis_data.geometry.COURT` and the protocol's layouts,
so the pictures follow ``protocol.yaml``.
"""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import Mapping

import numpy as np

from caltennis_data.geometry import COURT
from caltennis_data.protocol.spec import Layout
from caltennis_data.units import Pathlike

__all__ = ["draw_layout", "layout_png", "save_layout_png"]

_HALF_COLOURS = {"near": "#1f77b4", "far": "#d62728"}


def _court(ax) -> None:
    import matplotlib.patches as mpatches

    x, y = COURT.x_doubles, COURT.y_baseline
    ax.add_patch(mpatches.Rectangle((-22, -24), 44, 48, color="#e9eef2", zorder=0))  # surroundings
    ax.add_patch(mpatches.Rectangle((-x, -y), 2 * x, 2 * y, color="#4a7f5a", zorder=1))
    for line in COURT.lines:
        (x0, y0, _), (x1, y1, _) = line.start, line.end
        ax.plot([x0, x1], [y0, y1], color="white", lw=1.2, zorder=2, solid_capstyle="butt")
    net = COURT.net_polyline(2)
    ax.plot(net[:, 0], net[:, 1], color="#222222", lw=2.0, zorder=3)
    ax.text(0, 0.5, "net", ha="center", va="bottom", fontsize=7, color="#222222", zorder=3)
    ax.text(0, -y - 1.2, "near baseline", ha="center", va="top", fontsize=7)
    ax.text(0, y + 1.2, "far baseline", ha="center", va="bottom", fontsize=7)


def _fov_wedge(ax, position, heading: float, half_fov: float, length: float, colour: str, **kw) -> None:
    import matplotlib.patches as mpatches

    a0, a1 = math.degrees(heading - half_fov), math.degrees(heading + half_fov)
    ax.add_patch(mpatches.Wedge(position[:2], length, a0, a1, color=colour, alpha=0.12, zorder=2, **kw))


def draw_layout(layout: Layout, ax=None, *, cameras: Mapping[str, object] | None = None,
                hfov_deg: float = 73.7, title: str | None = None):
    """Draw ``layout`` top-down: tripods, viewing direction and field of view, covered half.

    Args:
        layout: The protocol layout.
        ax: A matplotlib Axes (a new figure when None).
        cameras: Optional camera id -> calibrated :class:`~caltennis_data.geometry.Camera`; each
            is drawn filled where calibration puts it, joined to its layout spot.
        hfov_deg: Horizontal field of view of the wedges (24 mm on 16:9: about 74 deg).
        title: Axes title (default: the layout's name and description).

    Returns:
        The Axes.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(6.0, 7.5), dpi=110)
    _court(ax)
    half = math.radians(hfov_deg) / 2
    for cid, p in layout.cameras.items():
        colour = _HALF_COLOURS.get(p.covers, "#555555")
        pos = np.asarray(p.position)
        _fov_wedge(ax, pos, p.heading, half, 14.0, colour)
        ax.annotate("", xy=p.aim[:2], xytext=pos[:2], zorder=4,
                    arrowprops=dict(arrowstyle="->", color=colour, lw=1.0, ls="--"))
        ax.plot(*pos[:2], marker="o", ms=9, mfc="white", mec=colour, mew=2, zorder=5)
        ax.text(pos[0], pos[1] + (1.3 if pos[1] >= 0 else -1.3), f"{cid}\n({p.covers})", ha="center",
                va="bottom" if pos[1] >= 0 else "top", fontsize=8, color=colour, zorder=6)
    for cid, cam in (cameras or {}).items():
        c = np.asarray(cam.centre)
        axis = np.asarray(cam.optical_axis)
        h = math.atan2(axis[1], axis[0])
        ax.plot(*c[:2], marker="^", ms=9, color="black", zorder=7)
        ax.annotate("", xy=(c[0] + 4 * math.cos(h), c[1] + 4 * math.sin(h)), xytext=c[:2], zorder=7,
                    arrowprops=dict(arrowstyle="->", color="black", lw=1.5))
        if cid in layout.cameras:
            want = layout.cameras[cid].position
            ax.plot([want[0], c[0]], [want[1], c[1]], color="black", lw=0.8, ls=":", zorder=6)
        ax.text(c[0] + 0.6, c[1] + 0.6, f"{cid} z={c[2]:.2f} m", fontsize=7, zorder=8)
    ax.set_aspect("equal")
    ax.set_xlim(-22, 22)
    ax.set_ylim(-24, 24)
    ax.set_xlabel("X (m), along the net")
    ax.set_ylabel("Y (m), towards the far baseline")
    ax.set_title(title if title is not None else f"{layout.name}-camera layout", fontsize=10)
    return ax


def layout_png(layout: Layout, **kwargs) -> bytes:
    """:func:`draw_layout` rendered to PNG bytes."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    ax = draw_layout(layout, **kwargs)
    buf = io.BytesIO()
    ax.figure.tight_layout()
    ax.figure.savefig(buf, format="png")
    plt.close(ax.figure)
    return buf.getvalue()


def save_layout_png(layout: Layout, path: Pathlike, **kwargs) -> Path:
    """Write :func:`layout_png` to ``path`` atomically."""
    import os

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_bytes(layout_png(layout, **kwargs))
    os.replace(tmp, path)
    return path
