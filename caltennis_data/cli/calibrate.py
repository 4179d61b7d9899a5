"""``caltennis calibrate RECORDING``: calibrate every camera from the court lines."""

from __future__ import annotations

import argparse

from caltennis_data.cli import _args


def add_parser(subparsers) -> None:
    """Register ``caltennis calibrate``."""
    p = subparsers.add_parser(
        "calibrate",
        help="calibrate each camera of a recording from the tennis court lines",
        description="Calibrate every camera of a recording folder automatically from the court: a median "
        "background over frames spread across the video (players vanish), white-line detection, a hypothesis "
        "search matching image lines to the ITF court, then a joint refinement of pose and focal length "
        "(bounded around the iPhone metadata prior). Writes RECORDING/calib/<camera>.json (calibration "
        "JSON), overlay_<camera>.png and court_diagram.png. A camera that cannot be calibrated is reported "
        "with the reason and nothing is written for it; the exit code is then 1. Videos are never modified.",
    )
    p.add_argument("recording", metavar="RECORDING", help="recording folder (<camera_id>.mov files)")
    p.add_argument("--camera", action="append", metavar="ID", help="only this camera (repeatable)")
    p.add_argument(
        "--frames",
        type=int,
        default=9,
        metavar="N",
        help="frames spread over each video for the median background (default 9)",
    )
    p.add_argument(
        "--manual", metavar="POINTS.json", help="manual keypoint clicks for some cameras (schema: docs/calibration.md)"
    )
    p.add_argument(
        "--principal-point",
        action="append",
        metavar="ID=CX,CY",
        default=[],
        help="a camera's known principal point in pixels of its video, e.g. from a checkerboard "
        "calibration of the phone (repeatable); held fixed. The court cannot measure the vertical "
        "coordinate, so without it the image centre is used (docs/calibration.md)",
    )
    p.add_argument(
        "--intrinsics",
        action="append",
        metavar="ID=FILE",
        default=[],
        help="a camera's intrinsics JSON from `caltennis intrinsics` (a checkerboard video of its phone); "
        "its principal point is held fixed, as with --principal-point (repeatable; a camera may not "
        "be given both)",
    )
    _args.add_radial_distortion(p)
    p.add_argument("--out", metavar="DIR", help="output folder (default RECORDING/calib)")
    p.add_argument("--no-pictures", action="store_true", help="do not write the overlay/diagram PNGs")
    p.add_argument("--json", action="store_true", help="print one JSON object with every camera's result")
    p.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from caltennis_data.calibration import calibrate_recording
    from caltennis_data.cli.main import EXIT_FINDINGS, EXIT_OK, print_json
    from caltennis_data.errors import CalibrationError, UsageError

    if args.frames < 1:
        raise UsageError(f"--frames must be >= 1, got {args.frames}")
    if args.manual and not Path(args.manual).is_file():
        raise UsageError(f"--manual {args.manual}: file not found")
    results = calibrate_recording(
        args.recording,
        cameras=args.camera,
        frames=args.frames,
        out_dir=args.out,
        manual=args.manual,
        principal_points=known_principal_points(args.principal_point, args.intrinsics),
        pictures=not args.no_pictures,
        progress=not args.json,
        radial_distortion=args.radial_distortion,
    )
    from caltennis_data.recording import CALIB_DIR

    out = Path(args.out) if args.out else Path(args.recording) / CALIB_DIR
    failed = {cid: str(r) for cid, r in results.items() if isinstance(r, CalibrationError)}
    # A camera that could not be tied to the session's court frame is a finding too (exit 1).
    untied = [
        c
        for c, r in results.items()
        if not isinstance(r, CalibrationError)
        and r.camera.quality.session_frame is not None
        and not r.camera.quality.session_frame.tied
    ]
    if args.json:
        print_json(
            {
                "type": "caltennis.calibration_report",
                "recording": str(args.recording),
                "out_dir": str(out),
                "cameras": {
                    cid: (
                        {"camera_id": cid, "ok": False, "error": str(r)}
                        if isinstance(r, CalibrationError)
                        else r.to_dict()
                    )
                    for cid, r in results.items()
                },
                "untied": untied,
            }
        )
    else:
        for cid, r in results.items():
            if isinstance(r, CalibrationError):
                print(f"{cid}: FAILED: {r}")
            else:
                c = r.position
                print(
                    f"{cid}: ok ({r.method}) RMSE {r.rmse_px:.2f} px, {r.n_points} points, {r.n_lines} lines, "
                    f"f/f0 {r.focal_prior_ratio:.3f} ({r.intrinsics.source}), camera at ({c[0]:.2f}, {c[1]:.2f}) m, "
                    f"height {r.height_m:.2f} m, heading {r.heading_deg:.0f} deg, confidence {r.confidence:.2f}"
                )
                for w in r.warnings:
                    print(f"  warning: {w}")
        print(f"wrote {out}/ ({len(results) - len(failed)} of {len(results)} cameras calibrated)")
    return EXIT_FINDINGS if failed or untied else EXIT_OK


def parse_principal_points(values: list[str]) -> dict[str, tuple[float, float]]:
    """``["W_01=961.5,540.2", ...]`` -> ``{"W_01": (961.5, 540.2)}``; a malformed value is a UsageError."""
    from caltennis_data.errors import UsageError

    out: dict[str, tuple[float, float]] = {}
    for value in values:
        cid, sep, xy = value.partition("=")
        parts = xy.split(",")
        try:
            if not sep or not cid.strip() or len(parts) != 2:
                raise ValueError
            xy_px = (float(parts[0]), float(parts[1]))
        except ValueError:
            raise UsageError(
                f"--principal-point {value!r}: expected ID=CX,CY in pixels, e.g. W_01=961.5,540.2"
            ) from None
        if cid.strip() in out:
            raise UsageError(f"--principal-point: camera {cid.strip()!r} is given more than once")
        out[cid.strip()] = xy_px
    return out


def parse_intrinsics(values: list[str]) -> dict:
    """``["W_01=phone_a.intrinsics.json", ...]`` -> ``{"W_01": IntrinsicsCalibration}`` (its
    principal point and image size are what calibration uses).

    Raises:
        UsageError: A malformed value, a missing file, or a camera given twice.
        FormatError: A file that is not a valid intrinsics JSON.
    """
    from pathlib import Path

    from caltennis_data.calibration.checkerboard import load_intrinsics
    from caltennis_data.errors import UsageError

    out: dict[str, tuple[float, float]] = {}
    for value in values:
        cid, sep, file = (part.strip() for part in value.partition("="))
        if not sep or not cid or not file:
            raise UsageError(f"--intrinsics {value!r}: expected ID=FILE, e.g. W_01=phone_a.intrinsics.json")
        if cid in out:
            raise UsageError(f"--intrinsics: camera {cid!r} is given more than once")
        if not Path(file).is_file():
            raise UsageError(f"--intrinsics {value!r}: file {file} not found")
        out[cid] = load_intrinsics(file)
    return out


def known_principal_points(principal_point_values: list[str], intrinsics_values: list[str]) -> dict:
    """The principal points of ``--principal-point`` and ``--intrinsics`` together.

    Raises:
        UsageError: A camera given by both (or a malformed value).
    """
    from caltennis_data.errors import UsageError

    direct = parse_principal_points(principal_point_values)
    from_files = parse_intrinsics(intrinsics_values)
    both = sorted(set(direct) & set(from_files))
    if both:
        raise UsageError(f"camera(s) {both} given by both --principal-point and --intrinsics; keep one")
    return {**direct, **from_files}
