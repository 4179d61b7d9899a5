"""Training proxies: a low-resolution, short-GOP, frame-exact copy of every video of a dataset root.

Pose models train at 256-512 px, where decoding 1080p is waste. ``caltennis proxies ROOT``
(:func:`make_proxies`) writes, per packed video, ``sessions/<id>/proxies/<camera>_<W>x<H>.mp4``:
H.264 at ``W x H`` with a keyframe every ``gop`` frames and no B-frames (a random 2-s clip
decodes from the nearest keyframe), and **the same frames at the same PTS** as the original:
frame ``i`` of the proxy is frame ``i`` of the original resized (area interpolation), so the
frame indices, the ``pts/<camera>.parquet`` and the clips of the session hold for it unchanged.
Every proxy is probed after it is written (:func:`caltennis_data.media.probe.probe_video`) and
refused unless its frame count and every PTS equal the original's.

Each proxy is recorded as a row of the session's ``proxies`` table
(``meta/<split>-proxies.parquet``, :data:`caltennis_data.dataset.features.TABLES`), which the
card lists as the config ``proxies`` and ``caltennis push`` uploads with the files it names.
:class:`caltennis_data.dataset.torch_dataset.MultiViewClipDataset` with ``size=(w, h)`` reads the
smallest proxy at least that large, else the original.

Writes are atomic (temporary name, then rename), under the root's lock; a re-run skips proxies
whose row and file are in place (resumable), and originals are only read. A re-pack of the session
(``caltennis pack``) keeps the proxies of every video it packs again byte for byte
(:func:`carry_over_proxies`) and drops, with a warning, those of a video that changed.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any, Callable

import numpy as np

from caltennis_data._paths import refuse_output_on_inputs
from caltennis_data.dataset import layout
from caltennis_data.dataset.reader import DatasetRoot, SessionView
from caltennis_data.errors import DatasetError, UsageError
from caltennis_data.units import Pathlike

__all__ = ["make_proxies", "ProxyResult", "DEFAULT_PROXY_SIZE", "carry_over_proxies"]

#: ``caltennis proxies`` default output size (16:9, what 256-512 px pose models train at).
DEFAULT_PROXY_SIZE = (512, 288)
#: Frames decoded per reader call while encoding (bounds memory: 16 x 1920 x 1080 x 3 = 100 MB).
_CHUNK = 16
_MAX_SIDE = 8192
#: Full-resolution chroma. With 4:2:0 a proxy halves the colour resolution once more than the
#: resize does: on the test footage's colour texture the 4:2:0 round trip alone of a 128x72
#: resize is 29.9 dB PSNR against it, 4:4:4 53.0 dB (measured). At 512x288 the extra chroma
#: costs little to decode.
PROXY_PIX_FMT = "yuv444p"


def _check_size(size) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise UsageError(f"size must be (width, height), got {size!r}") from None
    if not (16 <= w <= _MAX_SIDE and 16 <= h <= _MAX_SIDE) or w % 2 or h % 2:
        raise UsageError(
            f"proxy size {w}x{h}: width and height must be even (H.264 4:2:0) and within "
            f"16..{_MAX_SIDE} px, e.g. 512x288"
        )
    return w, h


@dataclass
class ProxyResult:
    """What :func:`make_proxies` did: relative paths written, kept (already done) and skipped (why)."""

    root: Path
    size: tuple[int, int]
    written: list[str] = field(default_factory=list)
    kept: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": "caltennis.proxies",
            "root": str(self.root),
            "size": list(self.size),
            "written": self.written,
            "kept": self.kept,
            "skipped": self.skipped,
        }


def _proxy_size(s: SessionView, cam: str, size: tuple[int, int]) -> tuple[tuple[int, int] | None, str]:
    """The proxy size for this video (``None`` with the reason when it gets none)."""
    ow, oh = int(s.videos[cam]["width"]), int(s.videos[cam]["height"])
    w, h = size
    if w >= ow or h >= oh:
        return None, f"{ow}x{oh} is not larger than {w}x{h}: the original is already small"
    if abs((w / h) / (ow / oh) - 1.0) > 0.01:
        return None, (
            f"{w}x{h} has another aspect ratio than the {ow}x{oh} original (stored, unrotated "
            "frames); give a size of the same shape"
        )
    return (w, h), ""


def _encode_proxy(s: SessionView, cam: str, size: tuple[int, int], gop: int, crf: int, final: Path) -> None:
    """Decode the original frame by frame, resize each (OpenCV area) and encode it at the same PTS."""
    from caltennis_data.media.decode import VideoReader, resize_frame
    from caltennis_data.media.probe import probe_video
    from caltennis_data.media.writer import write_video

    src = s.video_path(cam)
    pts = np.asarray(s.pts_s(cam), dtype=np.float64)
    # Full-size RGB, then OpenCV's area resize: closer to the scene than swscale's resize at decode
    # (mean error 2.0 vs 2.3 levels against the truth of 1080p test footage, measured); a proxy is
    # made once, so it gets the better one.
    reader = VideoReader(src, threads=0)
    if reader.frame_count != pts.size:
        raise DatasetError(
            f"session {s.session_id} camera {cam}: {src} has {reader.frame_count} frames, its PTS table "
            f"{pts.size}; re-pack the session"
        )
    tb = Fraction(probe_video(src).time_base)
    if tb.numerator != 1:
        raise DatasetError(f"{src}: time base {tb} is not 1/N; a proxy could not keep its PTS exactly")

    def frames():
        with reader:
            for i0 in range(0, pts.size, _CHUNK):
                for frame in reader.get_frames(np.arange(i0, min(i0 + _CHUNK, pts.size))):
                    yield resize_frame(frame, size)

    # Container PTS are ticks of the original's time base; the proxy uses the same one.
    refuse_output_on_inputs(final, [src], what="proxy video")
    write_video(
        final,
        frames(),
        pts,
        codec="h264",
        crf=crf,
        gop=gop,
        bframes=0,
        time_base=tb,
        pix_fmt=PROXY_PIX_FMT,
        preset="veryfast",
    )
    got = probe_video(final)
    same = got.frame_count == pts.size and np.allclose(np.asarray(got.pts_s), pts, rtol=0, atol=0.5 * float(tb))
    if not same or (got.width, got.height) != size:
        final.unlink()
        raise DatasetError(
            f"{final}: the proxy does not reproduce {src} ({got.frame_count} vs {pts.size} frames, "
            f"{got.width}x{got.height}); it was removed. Report this with the file."
        )


def _row(s: SessionView, cam: str, rel: str, size: tuple[int, int], gop: int, crf: int, path: Path) -> dict[str, Any]:
    return {
        "session_id": s.session_id,
        "camera_id": cam,
        "split": s.split,
        "video_path": s.videos[cam]["video_path"],
        "proxy_path": rel,
        "codec": "h264",
        "width": size[0],
        "height": size[1],
        "gop": gop,
        "crf": crf,
        "num_frames": int(s.videos[cam]["num_frames"]),
        "bytes": path.stat().st_size,
    }


def _write_rows(path: Path, rows: list[dict[str, Any]]) -> None:
    import pyarrow.parquet as pq

    from caltennis_data._atomic import atomic_path
    from caltennis_data.dataset.features import rows_to_table

    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        pq.write_table(rows_to_table(layout.PROXIES_CONFIG, rows), tmp)


def _write_table(s: SessionView, rows: list[dict[str, Any]]) -> None:
    _write_rows(s.root / layout.meta_path(s.session_id, layout.PROXIES_CONFIG, s.split), rows)


def _same_bytes(a: Path, b: Path) -> bool:
    import filecmp

    return a.is_file() and b.is_file() and filecmp.cmp(a, b, shallow=False)


def carry_over_proxies(old_dir: Path, new_dir: Path, session_id: str, split: str) -> tuple[list[str], list[str]]:
    """Keep a session's proxies across a re-pack: for the old copy ``old_dir`` of the session and
    its new copy ``new_dir`` (``caltennis pack``'s staging folder, not yet swapped in), link (else
    copy) into ``new_dir`` every proxy whose original video is byte-identical in both, and write
    their ``proxies`` rows (of the new ``split``). A proxy of a video that changed, moved or is no
    longer packed is not carried over: its frames would not be the new video's.

    Returns:
        ``(kept, dropped)``: root-relative proxy paths kept, and one sentence per proxy dropped.
    """
    import os
    import shutil

    from caltennis_data.dataset.reader import read_table

    sdir = layout.session_dir(session_id)

    def inside(base: Path, rel: str) -> Path:
        # rows hold root-relative paths ("sessions/<id>/..."); resolve them under a session copy
        if not rel.startswith(sdir + "/"):
            raise DatasetError(f"session {session_id}: proxies row path {rel!r} is not inside {sdir}/")
        return layout.resolve_inside(base, rel[len(sdir) + 1 :], what=f"session {session_id} proxies row")

    kept_rows, dropped = [], []
    for table in sorted((old_dir / "meta").glob(f"*-{layout.PROXIES_CONFIG}.parquet")):
        for row in read_table(table, layout.PROXIES_CONFIG, what=f"session {session_id} proxies"):
            old_proxy, new_proxy = inside(old_dir, row["proxy_path"]), inside(new_dir, row["proxy_path"])
            if not (old_proxy.is_file() and old_proxy.stat().st_size == row["bytes"]):
                dropped.append(f"{row['proxy_path']}: missing or not the size its row says")
            elif not _same_bytes(inside(old_dir, row["video_path"]), inside(new_dir, row["video_path"])):
                dropped.append(
                    f"{row['proxy_path']}: the packed video {row['video_path']} changed; "
                    f"run `caltennis proxies` again for it"
                )
            else:
                new_proxy.parent.mkdir(parents=True, exist_ok=True)
                try:
                    os.link(old_proxy, new_proxy)  # the old copy is deleted after the swap; the link keeps the data
                except OSError:
                    shutil.copyfile(old_proxy, new_proxy)
                kept_rows.append({**row, "split": split})
    if kept_rows:
        kept_rows.sort(key=lambda r: r["proxy_path"])
        _write_rows(inside(new_dir, layout.meta_path(session_id, layout.PROXIES_CONFIG, split)), kept_rows)
    return [r["proxy_path"] for r in kept_rows], dropped


def make_proxies(
    root: Pathlike,
    *,
    size: tuple[int, int] = DEFAULT_PROXY_SIZE,
    gop: int = 8,
    crf: int = 20,
    sessions: list[str] | None = None,
    progress: bool | Callable[[str], None] = False,
) -> ProxyResult:
    """Write a training proxy of every video of a dataset root (see the module docstring).

    Args:
        root: The dataset root (``caltennis pack`` output).
        size: Proxy (width, height), even; videos not larger than it, or of another aspect ratio,
            are skipped (listed in the result).
        gop: Keyframe interval, frames (1..600).
        crf: x264 CRF (0..51; 20 keeps PSNR near 40 dB on our test footage).
        sessions: Only these session ids (default: all).
        progress: ``True`` for a tqdm bar on stderr, or a callable taking one message per video.

    Returns:
        A :class:`ProxyResult`.

    Raises:
        UsageError: Bad size, gop or crf.
        DatasetError: Not a dataset root, or a proxy that does not reproduce its original.
    """
    from tqdm import tqdm

    from caltennis_data.dataset.pack import _root_lock, rebuild_card

    w, h = _check_size(size)
    if not 1 <= int(gop) <= 600:
        raise UsageError(f"gop must be within 1..600 frames, got {gop}")
    if not 0 <= int(crf) <= 51:
        raise UsageError(f"crf must be within 0..51, got {crf}")
    gop, crf = int(gop), int(crf)
    root = Path(root).resolve()
    ds = DatasetRoot(root)
    chosen = [ds.session(sid) for sid in (sessions if sessions is not None else ds.session_ids)]
    result = ProxyResult(root, (w, h))
    todo = [(s, cam) for s in chosen for cam in s.camera_ids]
    bar = tqdm(total=len(todo), desc="proxies", unit="video", file=sys.stderr, disable=progress is not True)
    with _root_lock(root):
        for s in chosen:
            rows = {r["proxy_path"]: r for rs in s.proxies.values() for r in rs}
            for cam in s.camera_ids:
                rel = layout.proxy_path(s.session_id, cam, w, h)
                path = root / rel
                want, why = _proxy_size(s, cam, (w, h))
                if want is None:
                    result.skipped.append(f"{s.videos[cam]['video_path']}: {why}")
                elif (
                    rel in rows
                    and path.is_file()
                    and rows[rel]["bytes"] == path.stat().st_size
                    and (rows[rel]["gop"], rows[rel]["crf"], rows[rel]["num_frames"])
                    == (gop, crf, int(s.videos[cam]["num_frames"]))
                ):
                    result.kept.append(rel)
                else:
                    _encode_proxy(s, cam, want, gop, crf, path)
                    rows[rel] = _row(s, cam, rel, want, gop, crf, path)
                    _write_table(s, sorted(rows.values(), key=lambda r: r["proxy_path"]))  # resumable per video
                    result.written.append(rel)
                if callable(progress):
                    progress(
                        f"{rel}: {'written' if rel in result.written else 'kept' if rel in result.kept else 'skipped'}"
                    )
                bar.update(1)
    bar.close()
    rebuild_card(root)  # the card lists the proxies config
    return result
