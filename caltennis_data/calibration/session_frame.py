"""One court frame per session: every camera's end-for-end choice, settled together.

The court is symmetric under a half turn about the vertical axis through its centre, so each
camera's solve has a twin that gives the identical picture (docs/calibration.md). Alone, a camera
is right either way; the cameras of a session must all be in the same convention, or sync from
poses, lifting and evaluation compare a player with their mirror image.

After the per-camera solves, :func:`settle_session_frame` ties the cameras to each other and to
the court, strongest evidence first:

1. ``protocol``: a protocol camera id names where the camera stood (``W_01`` west of the court,
   beyond the net...); the twin nearer that placement is the one.
2. ``manual``: clicked keypoints carry their names, which fix the frame.
3. ``declared``: the placement the contributor declares in ``session.json``
   (``camera_placements``, :class:`~caltennis_data.recording.DeclaredPlacement`).
4. ``feet``: two cameras watching the same players at the same times see their feet on the same
   ground points only when both are in the same convention (the other choice puts one camera's
   players at the mirror points). The feet are the bottoms of the foreground blobs (frame minus
   the median background) projected on the ground, only where both cameras see them well; the
   time base is ``sync.json`` (residual offset searched +-0.15 s); without one synchronizing
   every camera, the feet are not compared.

Ties are taken strongest first (a maximum spanning forest over the cameras and the court); a tie
that contradicts the ones already taken is a conflict, reported. A camera tied to none of the
others is never silently left in its own frame: it is named in :attr:`SessionFrame.untied`, in
its result's warnings and in ``calib/<camera>.json`` (``session_frame``), which the checker turns
into ``CALIB_FRAME_UNTIED``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from caltennis_data.calibration.feet import (
    FEET_RATE_HZ,
    GroundTrack,
    ground_track,
    relation_cost,
    sample_times,
    sync_offsets,
)
from caltennis_data.calibration.match import ROT_Z_180, rename_for_twin, twin_line_name
from caltennis_data.errors import FormatError, MediaError
from caltennis_data.geometry.camera import Camera
from caltennis_data.geometry.court import COURT, CourtModel
from caltennis_data.geometry.quality import SessionFrameRecord
from caltennis_data.protocol import load_protocol
from caltennis_data.recording import CAMERA_PLACEMENTS, SESSION_NOTES, DeclaredPlacement
from caltennis_data.units import Pathlike

__all__ = [
    "FrameTie",
    "SessionFrame",
    "twin_result",
    "placement_tie",
    "feet_tie",
    "settle_cameras",
    "declared_placements",
    "settle_session_frame",
]

log = logging.getLogger(__name__)


#: Evidence kinds, strongest first (ties are taken in this order, then by strength).
EVIDENCE_ORDER = ("protocol", "manual", "declared", "feet")

#: A declared placement settles a camera when it is within this distance of the calibrated camera
#: or of its twin, and the other is at least ``DECLARED_MARGIN_M`` further (a camera and its twin
#: stand 2 |centre| apart: ~29 m for a side tripod, ~38 m behind a baseline).
DECLARED_RADIUS_M, DECLARED_MARGIN_M = 8.0, 4.0

#: Residual clock offset searched around ``sync.json``'s (seconds). The feet are compared only
#: after sync: with the +-1.2 s the capture dates leave, a player's path matched another
#: player's mirrored path at a wrong offset (0.8 m median over 3 s of a synthetic scene).
FEET_SEARCH_S = 0.15
#: Why the feet were not compared without ``sync.json``.
NO_SYNC = (
    "the players' feet were not compared: no sync.json synchronizing every camera "
    "(run `caltennis sync RECORDING` before `caltennis calibrate`)"
)
#: The winning relative choice must match within this (median metres over the shared samples), the
#: other be at least twice as far and ``FEET_MARGIN_M`` further, over ``FEET_MIN_SAMPLES`` samples.
FEET_MATCH_M, FEET_MARGIN_M, FEET_MIN_SAMPLES = 1.5, 1.0, 12


@dataclass(frozen=True)
class FrameTie:
    """One piece of evidence about the end-for-end choice.

    Attributes:
        a: The camera it is about.
        b: The other camera (a relation between two cameras), or None (``a`` against the court).
        turn: Against the court: ``a``'s solve must be turned to its twin. Between cameras: ``a``
            and ``b`` are solved in opposite conventions (one of them must be turned).
        evidence: ``"protocol"``, ``"manual"``, ``"declared"`` or ``"feet"``.
        strength: Within one kind of evidence, larger is surer (metres of separation).
        detail: What was measured, in words.
    """

    a: str
    b: str | None
    turn: bool
    evidence: str
    strength: float
    detail: str

    def to_dict(self) -> dict[str, Any]:
        return {
            "a": self.a,
            "b": self.b,
            "turn": self.turn,
            "evidence": self.evidence,
            "strength": round(float(self.strength), 3) if math.isfinite(self.strength) else None,
            "detail": self.detail,
        }


@dataclass(frozen=True)
class SessionFrame:
    """The settled end-for-end choice of a session's cameras.

    Attributes:
        turned: Cameras whose per-camera solve was replaced by its twin.
        tied_by: Camera -> the evidence that ties it (``"protocol"``, ``"manual"``, ``"declared"``,
            ``"feet"``; ``"reference"`` for the one camera whose own convention a group of
            cameras tied only to each other keeps).
        tied_to: Camera -> the camera it is tied through (None when tied to the court itself).
        untied: Cameras tied to neither the court nor the session's main group of cameras.
        conflicts: Evidence that contradicted the stronger evidence taken, in words.
        warnings: Every loud message (untied cameras, conflicts, declarations that settle nothing).
        ties: All evidence considered.
        camera_warnings: Camera -> the warnings about it.
    """

    turned: tuple[str, ...] = ()
    tied_by: Mapping[str, str] = field(default_factory=dict)
    tied_to: Mapping[str, str | None] = field(default_factory=dict)
    untied: tuple[str, ...] = ()
    conflicts: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    ties: tuple[FrameTie, ...] = ()
    camera_warnings: Mapping[str, tuple[str, ...]] = field(default_factory=dict)

    def record(self, camera_id: str) -> SessionFrameRecord:
        """What ``calib/<camera>.json`` keeps under ``session_frame`` (``camera.quality.session_frame``)."""
        return SessionFrameRecord(
            tied=camera_id not in self.untied,
            tied_by=self.tied_by.get(camera_id),
            tied_to=self.tied_to.get(camera_id),
            turned=camera_id in self.turned,
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": "caltennis.session_frame",
            "turned": list(self.turned),
            "tied_by": dict(self.tied_by),
            "tied_to": dict(self.tied_to),
            "untied": list(self.untied),
            "conflicts": list(self.conflicts),
            "warnings": list(self.warnings),
            "ties": [t.to_dict() for t in self.ties],
        }


def twin_result(result, court: CourtModel = COURT):
    """A :class:`~caltennis_data.calibration.result.CalibrationResult` replaced by its 180-degree twin.

    The same picture, the court turned half-way round: the pose is turned, and the keypoint and
    line names turned with it (:func:`~caltennis_data.calibration.match.rename_for_twin`,
    :func:`~caltennis_data.calibration.match.twin_line_name`), so each name stays the model point
    the camera projects onto that pixel.
    """
    cam = result.camera
    turned = cam.with_pose(cam.R_w2c @ ROT_Z_180, cam.t_w2c)
    return replace(
        result,
        camera=turned,
        end_for_end_flipped=not result.end_for_end_flipped,
        keypoints=rename_for_twin(result.keypoints, court),
        line_support={twin_line_name(k): v for k, v in result.line_support.items()},
    )


def placement_tie(
    camera_id: str, camera: Camera, position, evidence: str, what: str
) -> tuple[FrameTie | None, str | None]:
    """Tie a camera to the court by a placement (x, y): (the tie or None, a warning or None).

    The solve or its twin, whichever stands nearer ``position``; for a ``declared`` placement
    only when it is within :data:`DECLARED_RADIUS_M` of one and :data:`DECLARED_MARGIN_M` nearer
    it than the other (else the declaration settles nothing and says so).
    """
    p = np.asarray(position, float)[:2]
    c = camera.centre[:2]
    d_same, d_twin = float(np.hypot(*(c - p))), float(np.hypot(*(-c - p)))
    near, far = min(d_same, d_twin), max(d_same, d_twin)
    detail = f"{what} ({p[0]:.1f}, {p[1]:.1f}) m; the solve stands {d_same:.1f} m from it, its twin {d_twin:.1f} m"
    if evidence == "declared" and (near > DECLARED_RADIUS_M or far - near < DECLARED_MARGIN_M):
        return None, (
            f"camera {camera_id}: {what} ({p[0]:.1f}, {p[1]:.1f}) m settles nothing: the calibrated camera stands "
            f"at ({c[0]:.1f}, {c[1]:.1f}) m, {d_same:.1f} m from it, and its twin at ({-c[0]:.1f}, {-c[1]:.1f}) m, "
            f"{d_twin:.1f} m (need one within {DECLARED_RADIUS_M:g} m and {DECLARED_MARGIN_M:g} m nearer than the "
            f"other); check {CAMERA_PLACEMENTS} in {SESSION_NOTES}"
        )
    return FrameTie(camera_id, None, d_twin < d_same, evidence, far - near, detail), None


def feet_tie(
    a: GroundTrack, b: GroundTrack, search_s: float = FEET_SEARCH_S, min_samples: int = FEET_MIN_SAMPLES
) -> tuple[FrameTie | None, str]:
    """Relate two cameras by the feet they both see: (the tie or None, what was measured).

    For each relative choice (same convention, or ``b`` turned: its points mirrored through the
    court centre) the residual clock offset within +-``search_s`` that matches the feet best;
    a tie only when one choice matches within :data:`FEET_MATCH_M` and the other is clearly worse
    (players standing point-symmetrically, e.g. both on their centre marks, tie nothing).
    """
    step = float(np.median(np.diff(a.times_s))) if len(a.times_s) > 1 else 1.0 / FEET_RATE_HZ
    K = int(round(search_s / step))
    shifts = range(-K, K + 1)
    same, k_same, n_same = relation_cost(a, b, 1.0, shifts, min_samples)
    turn, k_turn, n_turn = relation_cost(a, b, -1.0, shifts, min_samples)
    detail = (
        f"feet of {a.camera_id} and {b.camera_id}: {same:.2f} m apart in the same convention "
        f"(offset {k_same * step:+.2f} s, {n_same} samples), {turn:.2f} m with one turned "
        f"(offset {k_turn * step:+.2f} s, {n_turn} samples)"
    )
    lo, hi = min(same, turn), max(same, turn)
    # A choice under which no foot is in both views (inf) is not measured; the other then decides
    # alone, by matching (a mismatch alone may be occlusion or missed blobs: no evidence).
    if not (lo <= FEET_MATCH_M and hi >= max(2 * lo, lo + FEET_MARGIN_M)):
        return None, detail
    return FrameTie(a.camera_id, b.camera_id, turn < same, "feet", hi - lo, detail), detail


# -- joint choice ---------------------------------------------------------------------------------


class _ParityForest:
    """Union-find with parity: which cameras are tied, and whether each is turned against its root."""

    def __init__(self, nodes: Sequence[Any]):
        self.parent = {n: n for n in nodes}
        self.parity = {n: False for n in nodes}

    def find(self, n) -> tuple[Any, bool]:
        p, flip = n, False
        while self.parent[p] != p:
            flip ^= self.parity[p]
            p = self.parent[p]
        return p, flip

    def union(self, a, b, turn: bool) -> bool | None:
        """Tie ``a`` and ``b`` (``turn``: opposite conventions). True: tied now; False: contradicts; None: agrees."""
        ra, pa = self.find(a)
        rb, pb = self.find(b)
        if ra == rb:
            return None if (pa ^ pb) == turn else False
        self.parent[rb] = ra
        self.parity[rb] = pa ^ pb ^ turn
        return True


_COURT = "<court>"


def settle_cameras(camera_ids: Sequence[str], ties: Sequence[FrameTie], *, earlier: int = 0) -> SessionFrame:
    """The joint end-for-end choice from ``ties`` (strongest first), and what could not be tied.

    Cameras tied (directly or through others) to the court take the court's convention. A group
    tied only among themselves keeps its first camera's own convention (``"reference"``). With
    no group tied to the court, the largest group is the session's; every camera outside the
    session's group is untied. ``earlier``: cameras of the session calibrated before and not
    among ``camera_ids``; then only the court's group is the session's (nothing else ties the
    new cameras to those).
    """
    ids = list(camera_ids)
    forest = _ParityForest([_COURT, *ids])
    order = {k: i for i, k in enumerate(EVIDENCE_ORDER)}
    ranked = sorted(ties, key=lambda t: (order.get(t.evidence, len(order)), -t.strength))
    tree: dict[str, list[tuple[str, str]]] = {n: [] for n in [_COURT, *ids]}
    conflicts: list[tuple[FrameTie, str]] = []
    for t in ranked:
        other = _COURT if t.b is None else t.b
        got = forest.union(other, t.a, t.turn)
        if got is False:
            conflicts.append((t, f"{t.evidence} evidence contradicts stronger evidence taken before it: {t.detail}"))
        elif got:
            tree[other].append((t.a, t.evidence))
            tree[t.a].append((other, t.evidence))
    groups: dict[str, list[str]] = {}
    for c in ids:
        groups.setdefault(forest.find(c)[0], []).append(c)
    court_root = forest.find(_COURT)[0]
    if court_root in groups or earlier:
        main = court_root
    else:
        main = max(groups, key=lambda r: len(groups[r]), default=None)
    tied_by: dict[str, str] = {}
    tied_to: dict[str, str | None] = {}
    turned: list[str] = []
    for root, members in groups.items():
        start = _COURT if root == court_root else members[0]
        if root == main and start != _COURT:
            tied_by[start], tied_to[start] = "reference", None
        ref_parity = forest.find(start)[1]
        turned += [c for c in members if forest.find(c)[1] ^ ref_parity]
        queue, seen = [start], {start}
        while queue:  # how each camera is tied: the path of strongest ties from the court (or reference)
            node = queue.pop(0)
            for nxt, evidence in tree[node]:
                if nxt not in seen:
                    seen.add(nxt)
                    tied_by[nxt], tied_to[nxt] = evidence, (None if node == _COURT else node)
                    queue.append(nxt)
    untied = tuple(c for c in ids if len(ids) + earlier > 1 and forest.find(c)[0] != main)
    per_camera: dict[str, list[str]] = {c: [] for c in ids}
    for c in untied:
        per_camera[c].append(
            f"camera {c}: cannot be tied to the session's court frame (no protocol id, manual points, declared "
            f"placement or feet shared with the other cameras tie it); its end-for-end choice may be the mirror "
            f"of theirs. Declare where it stood in {SESSION_NOTES} ({CAMERA_PLACEMENTS}, docs/calibration.md) or "
            "calibrate it with --manual"
        )
    for t, text in conflicts:
        for c in {t.a, t.b} - {None}:
            per_camera[c].append(f"camera {c}: session frame: {text}")
    return SessionFrame(
        turned=tuple(turned),
        tied_by={c: tied_by[c] for c in ids if c in tied_by},
        tied_to={c: tied_to[c] for c in ids if c in tied_by},
        untied=untied,
        conflicts=tuple(text for _, text in conflicts),
        warnings=tuple(dict.fromkeys(w for c in ids for w in per_camera[c])),
        ties=tuple(ranked),
        camera_warnings={c: tuple(w) for c, w in per_camera.items() if w},
    )


# -- a recording ----------------------------------------------------------------------------------


def declared_placements(recording: Pathlike) -> dict[str, DeclaredPlacement]:
    """``camera_placements`` of the recording's ``session.json`` (empty without one).

    Raises:
        FormatError: The notes are invalid and declare placements, or a ``protocol_camera`` is
            not a protocol id (naming the file and field); invalid notes without placements are
            only logged (calibration never needed them).
    """
    from caltennis_data._json import read_json_object
    from caltennis_data.recording import read_session_notes

    path = Path(recording) / SESSION_NOTES
    if not path.is_file():
        return {}
    try:
        placements = dict(read_session_notes(path).placements)
    except FormatError as exc:
        try:
            declares = CAMERA_PLACEMENTS in read_json_object(path, "session notes", error=FormatError)
        except FormatError:
            declares = False
        if declares:
            raise
        log.warning("%s; no declared camera placements read", exc)
        return {}
    for entry in placements.values():
        _declared_position(entry, Path(recording))  # an unknown protocol id fails here, before any work
    return placements


def _declared_position(entry: DeclaredPlacement, recording: Path) -> tuple[np.ndarray, str]:
    if entry.position_m is not None:
        return np.asarray(entry.position_m, float), f"the declared position in {SESSION_NOTES}"
    placement = load_protocol().placement(entry.protocol_camera)
    if placement is None:
        raise FormatError(
            f"{recording / SESSION_NOTES}: {CAMERA_PLACEMENTS}[{entry.camera_id!r}].protocol_camera "
            f"{entry.protocol_camera!r} is not a protocol camera id (see protocol/protocol.yaml); "
            'give "position_m": [x, y] instead'
        )
    return np.asarray(placement.position, float)[:2], f"the protocol placement of {entry.protocol_camera}, declared"


def _feet_ties(
    recording: Path,
    cameras: Mapping[str, Camera],
    videos: Mapping[str, Path],
    backgrounds: Mapping[str, np.ndarray],
) -> tuple[list[FrameTie], list[str]]:
    """Feet ties between every pair of cameras with a video and a background; (ties, measurements)."""
    cams = [c for c in cameras if c in videos and c in backgrounds]
    if len(cams) < 2:
        return [], []
    offsets = sync_offsets(recording, cams)
    if offsets is None:
        return [], [NO_SYNC]
    notes: list[str] = []
    try:
        times = sample_times(videos, offsets)
        tracks = {c: ground_track(videos[c], cameras[c], backgrounds[c], times, offsets[c]) for c in cams}
    except (MediaError, OSError) as exc:
        return [], [f"the players' feet were not compared: {exc}"]
    ties = []
    for i, a in enumerate(cams):
        for b in cams[i + 1 :]:
            tie, detail = feet_tie(tracks[a], tracks[b], FEET_SEARCH_S)
            notes.append(detail)
            if tie is not None:
                ties.append(tie)
    return ties, notes


def settle_session_frame(
    recording_dir: Pathlike,
    results: Mapping[str, Any],
    *,
    videos: Mapping[str, Pathlike] | None = None,
    backgrounds: Mapping[str, np.ndarray] | None = None,
    earlier: Sequence[str] = (),
    declared: Mapping[str, DeclaredPlacement] | None = None,
    court: CourtModel = COURT,
) -> tuple[dict[str, Any], SessionFrame]:
    """Settle the end-for-end choice of a recording's calibrated cameras jointly.

    Args:
        recording_dir: The recording folder (its ``session.json`` and ``sync.json`` are read).
        results: Camera id -> :class:`~caltennis_data.calibration.result.CalibrationResult`, or the
            error that camera failed with (kept as it is).
        videos: Camera id -> video (for the feet; without, no feet evidence).
        backgrounds: Camera id -> the median background its calibration used (for the feet).
        earlier: Cameras of the session calibrated before (their ``calib/<camera>.json`` kept):
            a camera of ``results`` is then tied only through the court (protocol id, manual
            points, a declared placement), else it is untied.
        declared: The declared placements (default: read from ``session.json`` with
            :func:`declared_placements`).
        court: Court model (keypoint names).

    Returns:
        The results with the turned cameras replaced by their twins, each calibrated camera's
        ``camera.quality.session_frame`` set and the session frame's warnings about it added
        to its ``warnings``; and the :class:`SessionFrame`.

    Raises:
        FormatError: ``session.json`` declares placements that are invalid (the message names the
            file and the field).
    """
    rec = Path(recording_dir)
    ok = {c: r for c, r in results.items() if not isinstance(r, BaseException)}
    cameras = {c: r.camera for c, r in ok.items()}
    declared = declared_placements(rec) if declared is None else declared
    ties: list[FrameTie] = []
    notes: list[str] = []
    protocol = load_protocol()
    for c, r in ok.items():
        placement = protocol.placement(c)
        if placement is not None:
            tie, _ = placement_tie(c, r.camera, placement.position, "protocol", f"the protocol placement of {c}")
            ties.append(tie)
        if r.method == "manual":
            ties.append(FrameTie(c, None, False, "manual", math.inf, f"camera {c}: named keypoints clicked by hand"))
        if c in declared:
            position, what = _declared_position(declared[c], rec)
            tie, warning = placement_tie(c, r.camera, position, "declared", what)
            if tie is not None:
                ties.append(tie)
            else:
                notes.append(warning)
    # The feet only where the stronger evidence leaves cameras unsettled (they cost frame reads).
    anchored = {t.a for t in ties}
    feet_notes: list[str] = []
    if len(ok) > 1 and not anchored >= set(ok) and videos is not None and backgrounds is not None:
        feet, feet_notes = _feet_ties(rec, cameras, {c: Path(v) for c, v in videos.items()}, backgrounds)
        ties += feet
        for m in feet_notes:
            log.info("session frame: %s", m)
    frame = settle_cameras(list(ok), ties, earlier=len([c for c in earlier if c not in ok]))
    if notes:
        per_camera = {c: tuple(w for w in notes if w.startswith(f"camera {c}:")) for c in ok}
        frame = replace(
            frame,
            warnings=tuple(notes) + frame.warnings,
            camera_warnings={
                c: per_camera[c] + tuple(frame.camera_warnings.get(c, ()))
                for c in ok
                if per_camera[c] or c in frame.camera_warnings
            },
        )
    out: dict[str, Any] = dict(results)
    if NO_SYNC in feet_notes and frame.untied:
        extra = {
            c: tuple(f"{w} ({NO_SYNC})" if "cannot be tied" in w else w for w in ws)
            for c, ws in frame.camera_warnings.items()
        }
        frame = replace(
            frame, camera_warnings=extra, warnings=tuple(dict.fromkeys(w for ws in extra.values() for w in ws))
        )
    for c, r in ok.items():
        if c in frame.turned:
            r = twin_result(r, court)
        out[c] = replace(
            r,
            camera=r.camera.with_quality(session_frame=frame.record(c)),
            warnings=tuple(dict.fromkeys((*r.warnings, *frame.camera_warnings.get(c, ())))),
        )
    for w in frame.warnings:
        log.warning("%s", w)
    return out, frame
