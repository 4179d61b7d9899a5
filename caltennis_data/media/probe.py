"""Probe a video: stream facts, exact per-frame PTS, frame rates, dropped frames, Apple metadata.

PTS come from the container's packets (demuxed, not decoded: fast), in presentation order,
without the packets an edit list discards. Frame rates come from those PTS, not from the
container's ``r_frame_rate``/"tbr" guess (600 on iPhone files, because their time base is
1/600). Metadata merges what FFmpeg exposes with what :mod:`caltennis_data.media.atoms` reads
from ``moov/meta``, ``trak/meta`` and ``udta`` (FFmpeg does not expose track-level ``mdta`` keys).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from datetime import datetime, timedelta, timezone
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from caltennis_data.errors import ProbeError
from caltennis_data.geometry.intrinsics import parse_focal_length_mm
from caltennis_data.media.atoms import read_quicktime_metadata
from caltennis_data.media.timebase import (
    find_dropped_frames,
    is_variable_frame_rate,
    nominal_frame_rate,
    ticks_to_seconds,
)
from caltennis_data.units import Pathlike

__all__ = [
    "VideoProbe",
    "probe_video",
    "PacketIndex",
    "scan_video_packets",
    "open_container",
    "parse_capture_time",
    "capture_time",
    "codec_name",
    "hdr_format",
    "display_rotation",
    "HDR_TRANSFERS",
    "DOLBY_VISION_BOXES",
]

KEY_CREATIONDATE = "com.apple.quicktime.creationdate"
KEY_MAKE = "com.apple.quicktime.make"
KEY_MODEL = "com.apple.quicktime.model"
KEY_SOFTWARE = "com.apple.quicktime.software"
KEY_FOCAL_35MM = "com.apple.quicktime.camera.focal_length.35mm_equivalent"
KEY_LENS_MODEL = "com.apple.quicktime.camera.lens_model"

_EPOCH_1904 = datetime(1904, 1, 1, tzinfo=timezone.utc)

#: FFmpeg's names of the transfer characteristics (ITU-T H.273 code points) a probe reports.
_TRANSFER_NAMES = {
    1: "bt709",
    4: "gamma22",
    5: "gamma28",
    6: "smpte170m",
    7: "smpte240m",
    8: "linear",
    13: "iec61966-2-1",
    14: "bt2020-10",
    15: "bt2020-12",
    16: "smpte2084",
    18: "arib-std-b67",
}
#: FFmpeg's names of the colour primaries (H.273) a probe reports.
_PRIMARIES_NAMES = {1: "bt709", 5: "bt470bg", 6: "smpte170m", 9: "bt2020", 11: "smpte431", 12: "smpte432"}
#: HDR transfer characteristics: PQ (HDR10, Dolby Vision) and HLG (the iPhone 12+ default).
HDR_TRANSFERS = {"smpte2084": "HDR10/PQ", "arib-std-b67": "HLG"}
#: Boxes of the Dolby Vision configuration in a sample entry (Dolby's ISOBMFF spec), and the
#: sample entry types that are Dolby Vision themselves.
DOLBY_VISION_BOXES = frozenset({"dvcC", "dvvC", "dvwC"})
_DOLBY_VISION_ENTRIES = frozenset({"dvh1", "dvhe", "dva1", "dvav", "dav1"})


@dataclass(frozen=True)
class PacketIndex:
    """The video packets of one stream in presentation order.

    Attributes:
        pts: (N,) int64 PTS in ``time_base`` ticks, sorted ascending.
        keyframe: (N,) bool, True where the frame is a keyframe (a seek target).
        time_base: The stream time base.
        last_duration: Duration of the last frame in ticks (0 when unknown).
        listed_frames: Number of frames the container's index claims (0 when unknown).
    """

    pts: np.ndarray
    keyframe: np.ndarray
    time_base: Fraction
    last_duration: int
    listed_frames: int

    @property
    def pts_s(self) -> np.ndarray:
        return ticks_to_seconds(self.pts, self.time_base)


def open_container(path: Pathlike):
    """Open ``path`` with PyAV, turning every way that can fail into a :class:`ProbeError`."""
    import av

    p = Path(path)
    if not p.exists():
        raise ProbeError(f"{p}: no such file. Check the path (and that the recording folder is complete).")
    if not p.is_file():
        raise ProbeError(f"{p}: is not a regular file")
    size = p.stat().st_size
    if size == 0:
        raise ProbeError(f"{p}: the file is empty (0 bytes); the copy or recording did not finish. Copy it again.")
    try:
        return av.open(str(p), metadata_errors="ignore")
    except av.error.FFmpegError as exc:
        with open(p, "rb") as f:
            head = f.read(512)
        if head and all(32 <= c < 127 or c in (9, 10, 13) for c in head):
            raise ProbeError(f"{p}: is a text file, not a video ({exc}); check which file was given.") from exc
        raise ProbeError(
            f"{p}: cannot be read as a video ({exc}). It may be truncated (copy interrupted), corrupt, "
            "or not a video file; copy it from the camera again."
        ) from exc
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ProbeError(f"{p}: cannot be opened ({exc})") from exc


def codec_name(codec_context) -> str:
    """The codec's own name (``"av1"``, ``"h264"``, ``"hevc"``), never the decoder's (``"libdav1d"``)."""
    codec = codec_context.codec
    return str(getattr(codec, "canonical_name", None) or codec.name)


def scan_video_packets(container, stream, path: Pathlike) -> PacketIndex:
    """Demux (without decoding) every packet of ``stream`` and return its presentation order.

    Raises:
        ProbeError: When no packet has a timestamp, or fewer packets are readable than the
            container's index lists (a truncated file).
    """
    import av

    pts: list[int] = []
    key: list[bool] = []
    durations: dict[int, int] = {}
    n_packets = 0  # every packet with data, also those an edit list hides (for the truncation check)
    try:
        for pkt in container.demux(stream):
            if pkt.size:
                n_packets += 1
            if pkt.pts is None or pkt.size == 0 or pkt.is_discard:
                continue
            pts.append(int(pkt.pts))
            key.append(bool(pkt.is_keyframe))
            durations[int(pkt.pts)] = int(pkt.duration or 0)
    except av.error.FFmpegError as exc:
        raise ProbeError(
            f"{path}: reading packets failed after {len(pts)} frames ({exc}); the file is corrupt or truncated."
        ) from exc
    if not pts:
        raise ProbeError(f"{path}: the video stream has no frames (truncated or corrupt file).")
    order = np.argsort(np.asarray(pts, dtype=np.int64), kind="stable")
    pts_arr = np.asarray(pts, dtype=np.int64)[order]
    key_arr = np.asarray(key, dtype=bool)[order]
    if np.any(np.diff(pts_arr) <= 0):
        dup = int(np.flatnonzero(np.diff(pts_arr) <= 0)[0])
        raise ProbeError(f"{path}: two frames share the presentation time {pts_arr[dup]} (ticks); the file is corrupt.")
    listed = int(stream.frames or 0)
    if listed and n_packets < listed - 1 and listed - n_packets > 0.01 * listed:
        raise ProbeError(
            f"{path}: the container lists {listed} frames but only {n_packets} are readable; the file is "
            "truncated (an interrupted copy?). Copy it again."
        )
    tb = Fraction(stream.time_base.numerator, stream.time_base.denominator)
    return PacketIndex(pts_arr, key_arr, tb, durations.get(int(pts_arr[-1]), 0), listed)


@dataclass(frozen=True)
class VideoProbe:
    """What a video file is, from its container (no frame is decoded).

    Attributes:
        path: The file.
        codec: Video codec name (``"h264"``, ``"hevc"``, ...).
        width, height: Stored frame size in pixels (before rotation).
        rotation: Display-matrix rotation in degrees, counter-clockwise, in (-180, 180]
            (ffprobe's convention: an iPhone portrait video is ``-90``).
        duration_s: From the first frame's PTS to the end of the last frame, seconds.
        frame_count: Number of presented frames.
        fps: Average frame rate, (frame_count - 1) / (last PTS - first PTS).
        nominal_fps: The rate the camera was set to (1 / median frame interval, snapped to a
            common rate), never the container's "tbr".
        vfr: True when frame intervals vary by more than half a nominal interval.
        dropped_frames: ``[{"after_index", "gap_s", "missing"}]`` per gap of >= 1.5 intervals.
        pts_s: (frame_count,) float64 presentation times in seconds, from the packets.
        start_time_s: PTS of the first frame.
        time_base: Stream time base as ``"1/600"``.
        pix_fmt, bit_rate, container_format, size_bytes: Stream/container facts.
        has_audio, audio_codec, audio_sample_rate, audio_channels, audio_start_s: First audio stream.
        creation_date: ``com.apple.quicktime.creationdate`` as stored (ISO 8601 with offset).
        creation_time_utc: ``mvhd`` creation time (UTC) as ISO 8601 ``...Z``.
        make, model, software: ``com.apple.quicktime.*`` (or udta) values.
        focal_length_35mm: 35 mm-equivalent focal length in mm, parsed from the tag.
        focal_length_35mm_tag: The tag as stored (``"24.00mm"``).
        lens_model: ``com.apple.quicktime.camera.lens_model``.
        color_transfer: Transfer characteristics (FFmpeg's name: ``"bt709"``, ``"arib-std-b67"``
            = HLG, ``"smpte2084"`` = PQ), None when unspecified.
        color_primaries: Colour primaries (``"bt709"``, ``"bt2020"``, ...), None when unspecified.
        bit_depth: Bits per luma sample of the pixel format (8, 10, ...).
        dolby_vision: The Dolby Vision boxes (``dvcC``/``dvvC``/``dvwC``) and Dolby Vision sample
            entry type found in the video track's sample entry; empty for none.
        tags: Every metadata key found (file and video track), for anything not modelled above.
    """

    path: str
    codec: str
    width: int
    height: int
    rotation: int
    duration_s: float
    frame_count: int
    fps: float | None
    nominal_fps: float | None
    vfr: bool
    dropped_frames: list[dict]
    pts_s: np.ndarray = field(repr=False)
    start_time_s: float = 0.0
    time_base: str = ""
    pix_fmt: str | None = None
    bit_rate: int | None = None
    container_format: str | None = None
    size_bytes: int = 0
    has_audio: bool = False
    audio_codec: str | None = None
    audio_sample_rate: int | None = None
    audio_channels: int | None = None
    audio_start_s: float | None = None
    creation_date: str | None = None
    creation_time_utc: str | None = None
    make: str | None = None
    model: str | None = None
    software: str | None = None
    focal_length_35mm: float | None = None
    focal_length_35mm_tag: str | None = None
    lens_model: str | None = None
    color_transfer: str | None = None
    color_primaries: str | None = None
    bit_depth: int | None = None
    dolby_vision: list[str] = field(default_factory=list)
    tags: dict[str, str] = field(default_factory=dict, repr=False)

    def to_dict(self, *, include_pts: bool = False, include_tags: bool = False) -> dict[str, Any]:
        """A JSON-ready dict (``"type": "caltennis.video_probe"``); PTS and tags on request."""
        out: dict[str, Any] = {"type": "caltennis.video_probe"}
        for name in self.__dataclass_fields__:
            if name in ("pts_s", "tags"):
                continue
            value = getattr(self, name)
            out[name] = [dict(d) for d in value] if name == "dropped_frames" else value
        if include_pts:
            out["pts_s"] = [float(x) for x in self.pts_s]
        if include_tags:
            out["tags"] = dict(self.tags)
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "VideoProbe":
        """Inverse of :meth:`to_dict` (``pts_s`` empty unless it was included)."""
        kwargs = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        kwargs["pts_s"] = np.asarray(d.get("pts_s", []), dtype=np.float64)
        kwargs["dropped_frames"] = [dict(x) for x in d.get("dropped_frames", [])]
        kwargs["tags"] = dict(d.get("tags", {}))
        kwargs["dolby_vision"] = [str(x) for x in d.get("dolby_vision", [])]
        return cls(**kwargs)


def _field(probe: Any, name: str) -> Any:
    return probe.get(name) if isinstance(probe, dict) else getattr(probe, name, None)


def parse_capture_time(value: Any) -> float | None:
    """An ISO 8601 time with a UTC offset (``2026-03-14T09:44:38-0700``, ``...Z``) as POSIX seconds.

    None for a missing or unparsable value, or one without an offset (not comparable across phones).
    """
    if value in (None, ""):
        return None
    if isinstance(value, datetime):
        dt = value
    else:
        text = str(value).strip().replace("Z", "+00:00")
        if len(text) >= 5 and text[-5] in "+-" and text[-3] != ":":  # -0600 -> -06:00
            text = text[:-2] + ":" + text[-2:]
        try:
            dt = datetime.fromisoformat(text)
        except ValueError:
            return None
    return dt.timestamp() if dt.tzinfo is not None else None


def capture_time(probe: Any) -> tuple[float, str] | None:
    """When recording started, as ``(POSIX seconds, source)``; None when the file has no usable time.

    Apple's capture date (``com.apple.quicktime.creationdate``, written when recording starts)
    comes first; the container's ``mvhd`` creation time only as the fallback: on real iPhone files
    it is stamped when the file is finished, 16 s to several minutes later. Used by the checker's
    creation-time spread and by sync's coarse offsets alike. ``probe`` is a :class:`VideoProbe`
    or its :meth:`~VideoProbe.to_dict`.
    """
    for name, source in (("creation_date", KEY_CREATIONDATE), ("creation_time_utc", "mvhd creation_time")):
        t = parse_capture_time(_field(probe, name))
        if t is not None:
            return t, source
    return None


def hdr_format(probe: Any) -> str | None:
    """``"Dolby Vision"``, ``"HLG"``, ``"HDR10/PQ"`` or None (SDR) for a :class:`VideoProbe` (or its dict)."""
    if _field(probe, "dolby_vision"):
        return "Dolby Vision"
    return HDR_TRANSFERS.get(str(_field(probe, "color_transfer") or ""))


def _bit_depth(pix_fmt: str | None) -> int | None:
    import av

    try:
        return int(av.VideoFormat(str(pix_fmt)).components[0].bits) if pix_fmt else None
    except (ValueError, IndexError):
        return None


def display_rotation(path: Pathlike) -> int:
    """The video track's display-matrix rotation in degrees (as :attr:`VideoProbe.rotation`), 0 if none."""
    try:
        qt = read_quicktime_metadata(path)
    except ProbeError:
        return 0
    vi = qt.video_track_index()
    return _rotation_from_matrix(qt.track_matrices[vi]) if vi is not None else 0


def _rotation_from_matrix(m: tuple[float, ...]) -> int:
    # FFmpeg's av_display_rotation_get on the tkhd matrix (a, b, u, c, d, v, x, y, w).
    sa, sb = math.hypot(m[0], m[3]), math.hypot(m[1], m[4])
    if sa == 0 or sb == 0:
        return 0
    deg = -math.degrees(math.atan2(m[1] / sb, m[0] / sa))
    deg = int(round(deg)) % 360
    return deg - 360 if deg > 180 else deg


def _utc_from_mvhd(seconds: int | None) -> str | None:
    if not seconds:
        return None
    return (_EPOCH_1904 + timedelta(seconds=int(seconds))).strftime("%Y-%m-%dT%H:%M:%SZ")


def _utc_from_tag(value: str | None) -> str | None:
    if not value:
        return None
    try:
        dt = datetime.fromisoformat(value.replace("Z", "+00:00"))
    except ValueError:
        return None
    if dt.tzinfo is None:
        dt = dt.replace(tzinfo=timezone.utc)
    return dt.astimezone(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def _quicktime_fields(p: Path, fmt_name: str | None, tags: dict[str, str]) -> tuple[Any, Any, list[str]]:
    """From the Apple atoms of a QuickTime/MP4 file: the video track's display matrix, the movie
    header's creation time and the Dolby Vision boxes (``None, None, []`` for other files or
    unreadable atoms); adds the atoms' metadata keys to ``tags`` where not already there."""
    if not fmt_name or not ("mov" in fmt_name or "mp4" in fmt_name):
        return None, None, []
    try:
        qt = read_quicktime_metadata(p)
    except ProbeError:
        return None, None, []
    matrix, dolby = None, []
    vi = qt.video_track_index()
    if vi is not None:
        for k, v in qt.track_keys[vi].items():
            tags.setdefault(k, v)
        matrix = qt.track_matrices[vi]
        entry = qt.track_sample_entries[vi]
        dolby = [b for b in qt.track_sample_boxes[vi] if b in DOLBY_VISION_BOXES]
        dolby += [entry] if entry in _DOLBY_VISION_ENTRIES else []
    for k, v in qt.file_keys.items():
        tags.setdefault(k, v)
    return matrix, qt.mvhd_creation_time, dolby


def probe_video(path: Pathlike) -> VideoProbe:
    """Probe a video file (see :class:`VideoProbe`).

    Args:
        path: A video file (.mov, .mp4, or anything FFmpeg reads; Apple atoms only for QuickTime/MP4).

    Returns:
        The probe.

    Raises:
        ProbeError: Missing, empty, truncated, corrupt, non-video or audio-only file (the message
            names the file and what to do).
    """
    p = Path(path)
    container = open_container(p)
    try:
        if not container.streams.video:
            kinds = sorted({s.type for s in container.streams}) or ["no"]
            raise ProbeError(f"{p}: has no video stream (found {', '.join(kinds)} stream(s)); expected a camera video.")
        vs = container.streams.video[0]
        cc = vs.codec_context
        width, height = int(cc.width or 0), int(cc.height or 0)
        if width <= 0 or height <= 0:
            raise ProbeError(f"{p}: the video stream has no frame size ({width}x{height}); the file is corrupt.")
        index = scan_video_packets(container, vs, p)
        pts_s = index.pts_s
        n = int(pts_s.size)
        span = float(pts_s[-1] - pts_s[0]) if n > 1 else 0.0
        nominal = nominal_frame_rate(pts_s)
        last = (
            float(index.last_duration * index.time_base) if index.last_duration else (1.0 / nominal if nominal else 0.0)
        )
        fps = (n - 1) / span if span > 0 else None
        tags: dict[str, str] = {str(k): str(v) for k, v in container.metadata.items()}
        for k, v in vs.metadata.items():
            tags.setdefault(str(k), str(v))
        fmt_name = container.format.name if container.format else None
        matrix, mvhd_time, dolby = _quicktime_fields(p, fmt_name, tags)
        audio = container.streams.audio[0] if container.streams.audio else None
        audio_start = None
        if audio is not None and audio.start_time is not None and audio.time_base is not None:
            audio_start = float(audio.start_time * audio.time_base)
        focal_tag = tags.get(KEY_FOCAL_35MM)
        return VideoProbe(
            path=str(p),
            codec=codec_name(cc),
            width=width,
            height=height,
            rotation=_rotation_from_matrix(matrix) if matrix else 0,
            duration_s=span + last,
            frame_count=n,
            fps=fps,
            nominal_fps=nominal,
            vfr=is_variable_frame_rate(pts_s, nominal),
            dropped_frames=find_dropped_frames(pts_s, nominal),
            pts_s=pts_s,
            start_time_s=float(pts_s[0]),
            time_base=f"{index.time_base.numerator}/{index.time_base.denominator}",
            pix_fmt=str(cc.pix_fmt) if cc.pix_fmt else None,
            bit_rate=int(cc.bit_rate) if cc.bit_rate else (int(container.bit_rate) if container.bit_rate else None),
            container_format=fmt_name,
            size_bytes=os.path.getsize(p),
            has_audio=audio is not None,
            audio_codec=codec_name(audio.codec_context) if audio is not None else None,
            audio_sample_rate=int(audio.codec_context.sample_rate) if audio is not None else None,
            audio_channels=int(audio.codec_context.channels) if audio is not None else None,
            audio_start_s=audio_start,
            creation_date=tags.get(KEY_CREATIONDATE),
            creation_time_utc=_utc_from_mvhd(mvhd_time) or _utc_from_tag(tags.get("creation_time")),
            make=tags.get(KEY_MAKE),
            model=tags.get(KEY_MODEL),
            software=tags.get(KEY_SOFTWARE),
            focal_length_35mm=parse_focal_length_mm(focal_tag),
            focal_length_35mm_tag=focal_tag,
            lens_model=tags.get(KEY_LENS_MODEL),
            color_transfer=_TRANSFER_NAMES.get(int(cc.color_trc or 0)),
            color_primaries=_PRIMARIES_NAMES.get(int(cc.color_primaries or 0)),
            bit_depth=_bit_depth(cc.pix_fmt),
            dolby_vision=dolby,
            tags=tags,
        )
    finally:
        container.close()
