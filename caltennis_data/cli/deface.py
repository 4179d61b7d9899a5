"""``caltennis deface``: anonymize faces (file or folder), or ``--verify`` an anonymized video."""

from __future__ import annotations

import argparse
import sys

from caltennis_data._lock import output_lock
from caltennis_data.cli import _args
from caltennis_data.cli.main import EXIT_FINDINGS, EXIT_OK, print_json


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "deface",
        help="blur faces in videos (small-face safe) or verify an anonymized video",
        description="caltennis deface INPUT OUTPUT: anonymize a video file (to a file) or every video of a "
        "folder (to a folder, same names); writes <output stem>.masks.jsonl beside each output. "
        "caltennis deface --verify ORIGINAL ANONYMIZED (files, or the two folders): exit 0 when every face of the original is inside "
        "a logged mask and every mask is obscured, 1 otherwise (printing what and where); writes "
        "<anonymized stem>.verify.json, the proof record pack and push check. Verification settings weaker than "
        "protocol.yaml's privacy.verification (the defaults) always fail.",
    )
    p.add_argument(
        "input",
        metavar="INPUT",
        type=_args.existing_path,
        help="video file or recording folder (ORIGINAL with --verify)",
    )
    p.add_argument("output", metavar="OUTPUT", help="output video or folder (ANONYMIZED with --verify)")
    p.add_argument("--verify", action="store_true", help="verify OUTPUT against the original INPUT instead")
    p.add_argument(
        "--threshold",
        type=_args.float_in(0.0, 1.0, high_open=True),
        default=None,
        help="CenterFace threshold (default 0.15 to anonymize; for --verify the protocol's 0.2, the most "
        "pack/push accept)",
    )
    p.add_argument("--mode", choices=("blur", "solid", "pixelate"), default="blur", help="fill mode (default blur)")
    p.add_argument(
        "--workers",
        type=_args.positive_int,
        default=2,
        help="videos processed (or verified) in parallel for a folder (default 2)",
    )
    p.add_argument("--crf", type=_args.int_in(0, 51), default=None, help="x264 CRF of the output (default 16)")
    p.add_argument(
        "--encode-threads",
        type=_args.int_in(1, 64),
        default=None,
        help="x264 threads per video (default 2); the output's bytes depend on it: `caltennis batch` "
        "encodes with 1, give 1 to get its bytes",
    )
    p.add_argument(
        "--full-every", type=_args.positive_int, default=None, help="full-frame pass every N frames (default 60)"
    )
    p.add_argument(
        "--detect-every",
        type=_args.positive_int,
        default=None,
        help="run CenterFace on every N-th frame, interpolating masks in between (default 3)",
    )
    p.add_argument(
        "--step",
        type=_args.positive_int,
        default=None,
        help="--verify: detect faces on every N-th frame (default the protocol's 60, the most pack/push accept)",
    )
    p.add_argument(
        "--scale",
        type=_args.float_in(0.0, 8.0),
        default=None,
        help="--verify: upsampling of the sensitive pass (default the protocol's 3, the least pack/push accept)",
    )
    p.add_argument(
        "--mask-log",
        default=None,
        type=_args.existing_file,
        help="--verify: mask log (default <ANONYMIZED stem>.masks.jsonl)",
    )
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from caltennis_data.errors import UsageError

    if args.verify:
        from caltennis_data.privacy.verify import verify_anonymization, verify_recording

        kw = dict(threshold=args.threshold, scale=args.scale, frame_step=args.step, progress=sys.stderr.isatty())
        if Path(args.input).is_dir():
            if args.mask_log:
                raise UsageError("--mask-log applies to one video, not to a folder")
            results = verify_recording(
                args.input, args.output, workers=args.workers, **(dict(kw, num_threads=1) if args.workers > 1 else kw)
            )
        else:
            results = [verify_anonymization(args.input, args.output, args.mask_log, **kw)]
        if args.json:
            print_json([r.to_dict() for r in results] if len(results) > 1 else results[0].to_dict())
        else:
            for r in results:
                for f in r.findings:
                    print(f"{Path(r.anonymized).name}: {f}")
                c = r.counts
                print(
                    f"{'PASS' if r.passed else 'FAIL'} {r.anonymized}: {c['faces_in_original']} faces in the "
                    f"original on {c['frames_checked_for_faces']} frames, {c['faces_unmasked']} outside the masks; "
                    f"{c['masks_not_obscured']}/{c['masks_checked']} masks not obscured; PSNR outside masks "
                    f"min {c['psnr_outside_masks_min_db']} dB; record {r.record_path}"
                )
        return EXIT_OK if all(r.passed for r in results) else EXIT_FINDINGS

    from caltennis_data.privacy.detect import DetectorSettings
    from caltennis_data.privacy.video import ENCODE_CRF, ENCODE_THREADS, deface_recording, deface_video

    src, dst = Path(args.input), Path(args.output)
    from caltennis_data.privacy.masks import MaskSettings

    threshold = DetectorSettings().threshold if args.threshold is None else args.threshold
    sched = {k: v for k, v in (("full_every", args.full_every), ("detect_every", args.detect_every)) if v}
    det = DetectorSettings(threshold=threshold, **sched)
    masks = MaskSettings(dilate_frames=max(MaskSettings().dilate_frames, 2 * det.detect_every))
    kw = dict(
        threshold=threshold,
        mode=args.mode,
        detector=det,
        masks=masks,
        crf=ENCODE_CRF if args.crf is None else args.crf,
        encode_threads=args.encode_threads or ENCODE_THREADS,
    )
    if src.is_file() and dst.is_dir():
        dst = dst / src.name
    (_args.check_output_dir if src.is_dir() else _args.check_output_file)(str(dst))
    folder = dst if src.is_dir() else dst.parent
    # one writer per output folder: a second run waits, so a video and its mask log come from one run
    with output_lock(folder, "deface output"):
        if src.is_dir():
            results = deface_recording(src, dst, workers=args.workers, **kw)
        else:
            results = [deface_video(src, dst, progress=sys.stderr.isatty(), **kw)]
    if args.json:
        print_json([r.to_dict() for r in results])
    else:
        for r in results:
            print(
                f"{r.input} -> {r.output}: {r.n_frames} frames, {r.n_detections} detections, "
                f"{r.n_frames_masked} frames masked, {r.fps:.1f} frames/s; masks {r.mask_log}"
            )
    return EXIT_OK
