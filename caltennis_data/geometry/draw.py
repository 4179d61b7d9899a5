"""Pictures of the court: the model projected onto an image, and a top-down diagram of cameras.

* :func:`draw_court_overlay` -- an RGB image with the court lines, the net and labelled keypoints
  drawn as a camera sees them (OpenCV drawing; distortion applied), for checking a calibration
  at a glance.
* :func:`draw_court_diagram` -- a top-down court (matplotlib, Agg backend) with any number of
  cameras: position, height, heading and ground footprint, optionally against the protocol
  layout's expected placements.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from caltennis_data._atomic import atomic_path
from caltennis_data.geometry.camera import Camera
from caltennis_data.geometry.court import COURT, STANDARD_KEYPOINTS, CourtModel
from caltennis_data.units import Pathlike

__all__ = ["draw_court_overlay", "draw_court_diagram"]

_LINE_RGB = (255, 220, 0)
_NET_RGB = (255, 120, 0)
_MODEL_KP_RGB = (0, 255, 255)
_OBS_KP_RGB = (255, 0, 255)


def _polyline_px(camera: Camera, pts: np.ndarray) -> list[np.ndarray]:
    """Project a 3D polyline; split it where points leave the front of the camera."""
    uv, z = camera.project(pts, return_depth=True)
    ok = (z > 0.05) & np.all(np.isfinite(uv), axis=1) & np.all(np.abs(uv) < 1e5, axis=1)
    runs, cur = [], []
    for p, good in zip(uv, ok):
        if good:
            cur.append(p)
        elif cur:
            runs.append(np.asarray(cur))
            cur = []
    if cur:
        runs.append(np.asarray(cur))
    return [r for r in runs if len(r) >= 2]


def draw_court_overlay(
    image: np.ndarray,
    camera: Camera,
    *,
    court: CourtModel = COURT,
    observed: Mapping[str, Sequence[float]] | None = None,
    labels: bool = True,
    keypoints: Sequence[str] | None = None,
    title: str | None = None,
    thickness: int | None = None,
) -> np.ndarray:
    """The court model as ``camera`` sees it, drawn onto a copy of ``image``.

    Args:
        image: (H, W, 3) uint8 RGB frame of that camera (same size as the camera's image).
        camera: The calibrated camera.
        court: The court model.
        observed: Optional detected keypoints, name -> (x, y) pixel; drawn as magenta crosses
            joined to their reprojections.
        labels: Write keypoint names next to them.
        keypoints: Names of the model keypoints to draw (default: the 14 standard ones plus the
            net posts); those outside the image are skipped.
        title: Text written in the top-left corner.
        thickness: Line thickness in pixels (default scales with the image).

    Returns:
        (H, W, 3) uint8 RGB.
    """
    import cv2

    img = np.ascontiguousarray(np.asarray(image, dtype=np.uint8).copy())
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"image must be (H, W, 3) uint8 RGB, got shape {img.shape}")
    H, W = img.shape[:2]
    if (W, H) != (camera.width, camera.height):
        raise ValueError(f"image is {W}x{H} but the camera is {camera.width}x{camera.height}")
    th = thickness or max(1, round(W / 960))
    font = max(0.35, W / 2400)
    for ln in court.lines:
        for run in _polyline_px(camera, ln.sample(0.25)):
            cv2.polylines(img, [np.round(run * 4).astype(np.int32)], False, _LINE_RGB, th, cv2.LINE_AA, shift=2)
    for run in _polyline_px(camera, court.net_polyline(61)):
        cv2.polylines(img, [np.round(run * 4).astype(np.int32)], False, _NET_RGB, th, cv2.LINE_AA, shift=2)
    for name in ("net_post_left_top", "net_post_right_top"):
        top = court.keypoint(name)
        for run in _polyline_px(camera, np.stack([top * [1, 1, 0], top])):
            cv2.polylines(img, [np.round(run * 4).astype(np.int32)], False, _NET_RGB, th, cv2.LINE_AA, shift=2)
    names = (
        list(keypoints)
        if keypoints is not None
        else list(STANDARD_KEYPOINTS) + ["net_post_left_top", "net_post_right_top"]
    )
    pts = court.keypoints(names)
    uv = camera.project(pts)
    vis = camera.sees(pts)
    r = max(3, round(W / 320))
    for name, p, ok in zip(names, uv, vis):
        if not ok:
            continue
        c = tuple(int(v) for v in np.round(p))
        cv2.circle(img, c, r, _MODEL_KP_RGB, th, cv2.LINE_AA)
        if labels:
            cv2.putText(
                img, name, (c[0] + r + 2, c[1] - r - 2), cv2.FONT_HERSHEY_SIMPLEX, font, (0, 0, 0), th + 2, cv2.LINE_AA
            )
            cv2.putText(
                img, name, (c[0] + r + 2, c[1] - r - 2), cv2.FONT_HERSHEY_SIMPLEX, font, _MODEL_KP_RGB, th, cv2.LINE_AA
            )
    if observed:
        for name, xy in observed.items():
            c = tuple(int(v) for v in np.round(np.asarray(xy, float)))
            cv2.drawMarker(img, c, _OBS_KP_RGB, cv2.MARKER_CROSS, 2 * r + 2, th, cv2.LINE_AA)
            if name in court.keypoint_names:
                q = camera.project(court.keypoint(name)[None])[0]
                if np.all(np.isfinite(q)):
                    cv2.line(img, c, tuple(int(v) for v in np.round(q)), _OBS_KP_RGB, th, cv2.LINE_AA)
    if title:
        y = int(30 * font / 0.5)
        for i, line in enumerate(title.split("\n")):
            org = (10, y + i * int(28 * font / 0.5))
            cv2.putText(img, line, org, cv2.FONT_HERSHEY_SIMPLEX, font * 1.3, (0, 0, 0), th + 3, cv2.LINE_AA)
            cv2.putText(img, line, org, cv2.FONT_HERSHEY_SIMPLEX, font * 1.3, (255, 255, 255), th, cv2.LINE_AA)
    return img


def draw_court_diagram(
    cameras: Mapping[str, Camera] | Sequence[Camera],
    path: Pathlike | None = None,
    *,
    court: CourtModel = COURT,
    expected: Mapping[str, Any] | None = None,
    failed: Mapping[str, str] | None = None,
    title: str | None = None,
    footprint_range_m: float = 40.0,
    ax=None,
):
    """A top-down court diagram with cameras.

    Args:
        cameras: Cameras by id (or a sequence; ids from ``Camera.camera_id``).
        path: Write a PNG here (atomically) when given.
        court: The court model.
        expected: Optional expected placements by camera id: objects with ``position`` and ``aim``
            (e.g. :class:`caltennis_data.protocol.CameraPlacement`, or a ``Layout.cameras``
            mapping); drawn hollow, with a dashed line to the calibrated position.
        failed: Optional camera id -> reason, listed under the diagram (cameras that could not be
            calibrated).
        title: Figure title.
        footprint_range_m: Clip each ground footprint this far from its camera.
        ax: Draw into this matplotlib axes instead of a new figure.

    Returns:
        The matplotlib Figure.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    cams = (
        dict(cameras) if isinstance(cameras, Mapping) else {c.camera_id or f"cam{i}": c for i, c in enumerate(cameras)}
    )
    if ax is None:
        fig, ax = plt.subplots(figsize=(8, 9), dpi=110)
    else:
        fig = ax.figure
    extent = _draw_court_top_view(ax, court)
    colours = plt.get_cmap("tab10")
    for i, (cid, cam) in enumerate(cams.items()):
        _draw_camera_top_view(ax, cid, cam, colours(i % 10), footprint_range_m)
        c = cam.centre
        extent = [
            min(extent[0], c[0] - 3),
            max(extent[1], c[0] + 3),
            min(extent[2], c[1] - 4),
            max(extent[3], c[1] + 3),
        ]
    if expected:
        for cid, pl in expected.items():
            p = np.asarray(pl.position, float)
            ax.plot(p[0], p[1], "o", mfc="none", mec="yellow", ms=12, mew=1.5, zorder=6)
            ax.text(p[0], p[1] + 1.0, f"{cid} (protocol)", color="yellow", fontsize=7, ha="center", zorder=7)
            if cid in cams:
                c = cams[cid].centre
                ax.plot([p[0], c[0]], [p[1], c[1]], "--", color="yellow", lw=1, zorder=5)
            extent = [
                min(extent[0], p[0] - 3),
                max(extent[1], p[0] + 3),
                min(extent[2], p[1] - 3),
                max(extent[3], p[1] + 3),
            ]
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xlabel("X (m, along the net)")
    ax.set_ylabel("Y (m, towards the far baseline)")
    ax.set_title(title or "Cameras on the court (top view)")
    if failed:
        txt = "\n".join(f"{cid}: not calibrated: {why[:90]}" for cid, why in failed.items())
        ax.text(
            0.01,
            0.01,
            txt,
            transform=ax.transAxes,
            fontsize=7,
            color="white",
            va="bottom",
            bbox=dict(boxstyle="round", fc=(0.6, 0, 0, 0.8), ec="none"),
            zorder=8,
        )
    fig.tight_layout()
    if path is not None:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png")
        plt.close(fig)
    return fig


def _draw_court_top_view(ax, court: CourtModel) -> list[float]:
    """The court (lines, net, surrounds) seen from above; returns its extent [x0, x1, y0, y1], m."""
    from matplotlib.patches import Polygon

    ax.set_facecolor("#4f7f5a")
    surface = court.half_court_polygon("near")[:, :2].tolist() + court.half_court_polygon("far")[:, :2].tolist()
    xs_, ys_ = zip(*surface)
    pad = 3.0
    ax.add_patch(
        Polygon(
            [
                [min(xs_) - pad, min(ys_) - pad],
                [max(xs_) + pad, min(ys_) - pad],
                [max(xs_) + pad, max(ys_) + pad],
                [min(xs_) - pad, max(ys_) + pad],
            ],
            closed=True,
            facecolor="#3a6ea5",
            edgecolor="none",
            zorder=0,
        )
    )
    for ln in court.lines:
        ax.plot([ln.start[0], ln.end[0]], [ln.start[1], ln.end[1]], color="white", lw=1.4, zorder=2)
    ax.plot([-court.x_net_post, court.x_net_post], [0, 0], color="#222222", lw=2.5, zorder=3)
    return [min(xs_) - pad, max(xs_) + pad, min(ys_) - pad, max(ys_) + pad]


def _draw_camera_top_view(ax, cid: str, cam: Camera, col, footprint_range_m: float) -> None:
    """One camera from above: ground footprint, heading arrow, marker and label (id, height, heading)."""
    from matplotlib.patches import Polygon

    c = cam.centre
    fp = cam.ground_footprint(max_range=footprint_range_m)
    if len(fp) >= 3:
        ax.add_patch(Polygon(fp, closed=True, facecolor=col, alpha=0.18, edgecolor=col, lw=1, zorder=1))
    a = cam.optical_axis[:2]
    if np.linalg.norm(a) > 1e-9:
        a = a / np.linalg.norm(a) * 3.0
        ax.annotate(
            "",
            xy=(c[0] + a[0], c[1] + a[1]),
            xytext=(c[0], c[1]),
            arrowprops=dict(arrowstyle="->", color=col, lw=2),
            zorder=5,
        )
    heading = np.degrees(np.arctan2(cam.optical_axis[1], cam.optical_axis[0]))
    ax.plot(c[0], c[1], "o", color=col, ms=9, mec="black", zorder=6)
    ax.text(
        c[0],
        c[1] - 1.4,
        f"{cid}\nh={c[2]:.2f} m, {heading:.0f}°",
        color="white",
        fontsize=8,
        ha="center",
        va="top",
        zorder=7,
        bbox=dict(boxstyle="round,pad=0.2", fc=(0, 0, 0, 0.55), ec="none"),
    )
