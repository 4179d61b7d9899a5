"""Benchmark: small-face recall, false-positive mask area and speed of our schedule vs deface.

Run: ``python benchmarks/bench_deface.py [--frames 30] [--out benchmarks/results/privacy.md]``

Set: 1920x1080 synthetic frames (``caltennis_data.testing.privacy``): real faces from
scikit-image (astronaut + LFW crops) pasted as heads of moving "players" at known face heights
10-64 px, softened like optics do (sigma 0.8 px) with sensor noise. Truth boxes are known.

Methods, all through the same CenterFace runner (onnxruntime CPU, same threads):

* ``ours``: :class:`caltennis_data.privacy.detect.SmallFaceDetector` (full 2x pass every 30
  frames + motion/track crops up to 3x) with our masks (1.8x/2.0x head ellipse, +-3 frames
  temporal dilation), on every frame in order (it is stateful).
* ``deface default``: emulation of ``deface`` 1.5.0's CLI defaults -- whole frame at native
  resolution, threshold 0.2, NMS 0.3, mask = ellipse in the box scaled by 1.6 (``mask_scale``
  1.3), no temporal smoothing. (Difference: deface stretches 1080 -> 1088 rows; we pad.)
* ``deface --scale 2x`` / ``3x``: the same at 3840x2160 / 5760x3240 input.

deface's per-frame methods are stateless, so they run on every 3rd frame only (same frames for
all of them); recall and frames/s are per processed frame. A face counts as found when >= 90 %
of its truth box lies inside the masks of that frame. False-positive mask area = mask pixels not
within 2x of any truth face box, as a fraction of the frame.

Also measured: output fidelity of ``deface_video`` on a 960x540 VFR clip with AAC audio (PSNR
outside masks vs the original decode, frame count, PTS, audio), and sharpness-drop ratios per
fill mode from ``verify_anonymization``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from caltennis_data.privacy.centerface import CenterFace, FaceDetections
from caltennis_data.privacy.detect import DetectorSettings, SmallFaceDetector
from caltennis_data.privacy.masks import MaskSettings, dilate_detections, rasterize_masks
from caltennis_data.testing.privacy import FaceSpec, box_coverage, render_face_scene, size_bin

BINS = ["10-16", "16-24", "24-40", "40+"]


def degrade(frames: np.ndarray, quality: int) -> np.ndarray:
    """JPEG round trip of every frame (compression artefacts, as in H.264 phone video)."""
    import cv2

    out = np.empty_like(frames)
    for i, f in enumerate(frames):
        ok, buf = cv2.imencode(".jpg", f[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality])
        out[i] = cv2.imdecode(buf, cv2.IMREAD_COLOR)[:, :, ::-1]
    return out


def make_scene(n_frames: int, seed: int, optics_sigma: float = 1.2, jpeg_quality: int = 70, players: int = 12):
    from caltennis_data.testing.privacy import FaceScene

    rng = np.random.default_rng(seed)
    sizes = [10, 11, 13, 14, 15, 17, 19, 22, 26, 31, 38, 50]
    if players == 4:  # a singles/doubles court: two far and two near players
        sizes = [12, 15, 26, 45]
    elif players != 12:
        raise ValueError(f"players must be 12 (dense stress set) or 4 (tennis-like), got {players}")
    faces = []
    for i, s in enumerate(sizes):
        col, row = i % 6, i // 6
        x = 150 + col * 320 + rng.uniform(-40, 40)
        y = 300 + row * 380 + rng.uniform(-40, 40)
        v = rng.uniform(-5, 5) if i % 4 else 0.0  # every 4th player stands still
        faces.append(FaceSpec(float(s), float(x), float(y), float(v), float(rng.uniform(-1, 1)) if v else 0.0,
                              int(rng.integers(0, 101))))
    sc = render_face_scene(1920, 1080, n_frames, faces, seed=seed, optics_sigma=optics_sigma)
    return FaceScene(degrade(sc.frames, jpeg_quality), sc.boxes) if jpeg_quality else sc


def evaluate(masks_per_frame: dict[int, list], scene, frames: list[int]):
    hits = {b: 0 for b in BINS}
    tot = {b: 0 for b in BINS}
    fp_area = []
    for t in frames:
        raster = rasterize_masks(masks_per_frame.get(t, []), 1080, 1920)
        truth_zone = np.zeros_like(raster)
        for x1, y1, x2, y2, h in scene.boxes[t]:
            b = size_bin(h)
            if b not in tot:
                continue
            tot[b] += 1
            hits[b] += box_coverage((x1, y1, x2, y2), raster) >= 0.9
            w, hh = x2 - x1, y2 - y1
            truth_zone[max(0, int(y1 - hh)):int(y2 + hh), max(0, int(x1 - w)):int(x2 + w)] = True
        fp_area.append(float((raster & ~truth_zone).mean()))
    recall = {b: (hits[b] / tot[b] if tot[b] else float("nan")) for b in BINS}
    n16 = sum(hits[b] for b in BINS[1:])
    d16 = sum(tot[b] for b in BINS[1:])
    return recall, n16 / max(d16, 1), float(np.mean(fp_area)), tot


def deface_emulation(model: CenterFace, scene, frames: list[int], scale: float):
    masks: dict[int, list] = {}
    t0 = time.perf_counter()
    for t in frames:
        img = scene.frames[t]
        d: FaceDetections = model.detect(img, 0.2, scale=scale)
        out = []
        for x1, y1, x2, y2 in d.boxes:
            w, h = x2 - x1, y2 - y1  # deface scale_bb(mask_scale=1.3): each side out by 0.3 w/h
            out.append((max(0, x1 - 0.3 * w), max(0, y1 - 0.3 * h), min(1920, x2 + 0.3 * w), min(1080, y2 + 0.3 * h)))
        masks[t] = out
    dt = time.perf_counter() - t0
    return masks, len(frames) / dt


def ours(model: CenterFace, scene, settings: DetectorSettings):
    det = SmallFaceDetector(settings, model)
    dets = {}
    costs = []
    t0 = time.perf_counter()
    for t, img in enumerate(scene.frames):
        fd = det(img)
        costs.append(sum(fd.cost_px.values()))
        dets[t] = [(tuple(b), float(s), p) for b, s, p in zip(fd.boxes, fd.scores, fd.passes)]
    dt = time.perf_counter() - t0
    ms = MaskSettings()
    masks = {t: [m.box for m in dilate_detections(dets, t, 0.0, 1920, 1080, None, ms)] for t in range(len(scene.frames))}
    return masks, len(scene.frames) / dt, float(np.mean(costs))


def fidelity(tmp: Path) -> dict:
    from caltennis_data.media.probe import probe_video
    from caltennis_data.media.writer import read_audio
    from caltennis_data.privacy.verify import verify_anonymization
    from caltennis_data.privacy.video import deface_video
    from caltennis_data.testing.privacy import write_face_video

    src = tmp / "clip.mov"
    faces = [FaceSpec(14, 200, 200, 3, 0, 0), FaceSpec(20, 500, 220, -2, 0, 12), FaceSpec(32, 760, 260, 0, 0, 40)]
    write_face_video(src, 960, 540, 24, faces, seed=3, drop_after=10)
    out = {}
    for mode in ("blur", "pixelate", "solid"):
        dst = tmp / f"clip_{mode}.mov"
        t0 = time.perf_counter()
        r = deface_video(src, dst, mode=mode)
        enc = time.perf_counter() - t0
        v = verify_anonymization(src, dst, frame_step=6, scale=2.0)
        a, b = probe_video(src), probe_video(dst)
        xa, _, sa = read_audio(src)
        xb, _, sb = read_audio(dst)
        out[mode] = {"passed": v.passed, "psnr_min": v.counts["psnr_outside_masks_min_db"],
                     "psnr_mean": v.counts["psnr_outside_masks_mean_db"],
                     "sharp_max": v.counts["sharpness_ratio_max"], "sharp_median": v.counts["sharpness_ratio_median"],
                     "frames": (a.frame_count, b.frame_count), "pts_identical": bool(np.array_equal(a.pts_s, b.pts_s)),
                     "audio_identical": bool(xa.shape == xb.shape and np.array_equal(xa, xb)),
                     "audio_s": (xa.shape[0] / 48000, xb.shape[0] / 48000), "fps": r.n_frames / enc,
                     "output_dets_inside": v.counts["output_detections_inside_masks"],
                     "output_dets_outside": v.counts["output_detections_outside_masks"]}
    return out


def synth_session_recall(tmp: Path, seconds: float, size=(1280, 720)) -> dict:
    """Recall of deface_video's masks on a synthetic session's truth faces (synth helper's truth)."""
    import json

    from caltennis_data.privacy.masks import read_mask_log
    from caltennis_data.privacy.video import deface_video
    from caltennis_data.synth.session import synthesize_session

    rec = tmp / "REC"
    synthesize_session(rec, cameras=2, seconds=seconds, players=2, size=size, progress=False, seed=5)
    truth = tmp / "REC-truth"
    hits = {b: 0 for b in BINS}
    tot = {b: 0 for b in BINS}
    small = {"<10": [0, 0]}
    fps = []
    for video in sorted(rec.glob("*.mov")):
        faces_file = truth / "faces" / f"{video.stem}.jsonl"
        if not faces_file.is_file():
            continue
        r = deface_video(video, tmp / "anon" / video.name)
        fps.append(r.fps)
        _, per = read_mask_log(r.mask_log)
        for line in faces_file.read_text().splitlines():
            row = json.loads(line)
            t = int(row["frame_index"])
            faces = [f for f in row.get("faces", []) if f.get("visible", True)]
            if not faces:
                continue
            raster = rasterize_masks([m.box for m in per.get(t, [])], size[1], size[0])
            for f in faces:
                b = size_bin(float(f["size_px"]))
                ok = box_coverage(f["box"], raster) >= 0.9
                if b in tot:
                    tot[b] += 1
                    hits[b] += ok
                else:
                    small["<10"][0] += ok
                    small["<10"][1] += 1
    return {"recall": {b: (hits[b] / tot[b] if tot[b] else None) for b in BINS}, "counts": tot,
            "below_10px": small["<10"], "fps": float(np.mean(fps)) if fps else None, "size": size,
            "seconds": seconds}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--deface-every", type=int, default=3, help="run the deface emulations on every N-th frame")
    ap.add_argument("--scales", default="1,2,3", help="deface --scale factors to emulate")
    ap.add_argument("--out", default=None, help="write a markdown section here")
    ap.add_argument("--players", type=int, default=12, help="12 (dense stress set) or 4 (tennis-like court)")
    ap.add_argument("--no-fidelity", action="store_true", help="skip the output-fidelity part")
    ap.add_argument("--synth-size", default="1920x1080", help="synthetic session video size")
    ap.add_argument("--synth-seconds", type=float, default=0.5,
                    help="also score a synthetic session of this length (0 = skip)")
    args = ap.parse_args(argv)
    model = CenterFace(num_threads=args.threads)
    machine = f"{platform.platform()}, {platform.processor() or platform.machine()}, os.cpu_count()={os.cpu_count()}"
    print(f"machine: {machine}; backend {model.backend}; threads {args.threads}", flush=True)
    scene = make_scene(args.frames, seed=11, players=args.players)
    sub = list(range(0, args.frames, args.deface_every))
    rows = []
    m_ours, fps_ours, cost = ours(model, scene, DetectorSettings())
    rec, r16, fp, tot = evaluate(m_ours, scene, list(range(args.frames)))
    rows.append(("ours (full 2x every 30 + crops <=3x, +-3 dilation)", rec, r16, fp, fps_ours))
    print("ours", rec, r16, fp, fps_ours, "MP/frame", cost / 1e6, flush=True)
    deface_rows = {}
    for s in [float(x) for x in args.scales.split(",")]:
        m, fps = deface_emulation(model, scene, sub, s)
        rec_d, r16_d, fp_d, _ = evaluate(m, scene, sub)
        name = "deface default (native, thr 0.2)" if s == 1 else f"deface --scale {s:g}x (thr 0.2)"
        rows.append((name, rec_d, r16_d, fp_d, fps))
        deface_rows[s] = (rec_d, r16_d, fps)
        print(name, rec_d, r16_d, fp_d, fps, flush=True)
    # deface at equal recall: the cheapest emulated scale whose recall >= ours, (a) in every bin,
    # (b) in the >= 16 px bins (the recall target)
    def ge(a, b, bins):
        return all(a[k] >= b[k] - 1e-9 for k in bins)

    ratios = {}
    for basis, bins in (("all bins", BINS), (">= 16 px bins", BINS[1:])):
        eq = [s for s, (rd, _, _) in sorted(deface_rows.items()) if ge(rd, rec, bins)]
        ratios[basis] = (eq[0], fps_ours / deface_rows[eq[0]][2]) if eq else None
        print(f"deface at equal recall ({basis}):",
              f"--scale {eq[0]:g}x -> ours {ratios[basis][1]:.2f}x faster" if eq else "no emulated scale", flush=True)
    fid, syn = {}, None
    with tempfile.TemporaryDirectory() as td:
        if not args.no_fidelity:
            fid = fidelity(Path(td))
        if args.synth_seconds > 0:
            w, h = (int(v) for v in args.synth_size.split("x"))
            syn = synth_session_recall(Path(td), args.synth_seconds, (w, h))
    for mode, f in fid.items():
        print(mode, f, flush=True)
    print("synthetic session", syn, flush=True)
    if args.out:
        lines = ["# Privacy: face anonymization benchmark", "",
                 f"`python benchmarks/bench_deface.py --frames {args.frames}` on {machine}; CenterFace via "
                 f"{model.backend}, {args.threads} threads, shared machine (other jobs running: absolute "
                 "frames/s are pessimistic, ratios are from the same run).", "",
                 f"Synthetic 1920x1080 set: {args.players} faces (astronaut + LFW) on moving/standing players "
                 "(every 4th stands still), softened (sigma 1.2 px) and JPEG-70 compressed, "
                 f"{args.frames} frames; truth faces per bin: " + ", ".join(f"{k}: {v}" for k, v in tot.items()) +
                 f". deface rows run on every {args.deface_every}-th frame (stateless per frame).", "",
                 "| method | recall 10-16 | 16-24 | 24-40 | 40+ | recall >= 16 px | FP mask area (% frame) | frames/s |",
                 "|---|---|---|---|---|---|---|---|"]
        for name, rc, r, f, fps in rows:
            lines.append(f"| {name} | " + " | ".join(f"{rc[b]:.3f}" for b in BINS) + f" | {r:.3f} | {100 * f:.3f} | {fps:.3f} |")
        lines.append("")
        lines.append(f"Mean upsampled pixels per frame through CenterFace, ours: {cost / 1e6:.2f} MP "
                     f"(deface 1x: 2.09 MP, 2x: 8.36 MP, 3x: 18.8 MP).")
        for basis, r in ratios.items():
            lines.append(f"- Equal recall ({basis}): no emulated deface scale reaches our recall." if r is None else
                         f"- **Throughput vs deface at equal recall ({basis}: --scale {r[0]:g}x): {r[1]:.2f}x** "
                         "(target >= 5x).")
        if fid:
            lines += ["", "Output fidelity (`deface_video` on a 960x540 24-frame VFR clip with AAC audio, x264 CRF 16):", "",
                  "| mode | verify passed | PSNR outside masks min / mean (dB) | sharpness ratio max / median | frames | PTS identical | audio bit-identical | output detections inside / outside masks | frames/s |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for mode, f in fid.items():
            lines.append(f"| {mode} | {f['passed']} | {f['psnr_min']} / {f['psnr_mean']} | {f['sharp_max']} / "
                         f"{f['sharp_median']} | {f['frames'][0]} -> {f['frames'][1]} | {f['pts_identical']} | "
                         f"{f['audio_identical']} | {f['output_dets_inside']} / {f['output_dets_outside']} | {f['fps']:.2f} |")
        if syn is not None:
            lines += ["", f"Synthetic session (`synthesize_session`, 2 cameras x {syn['seconds']} s, 2 players, "
                      f"{syn['size'][0]}x{syn['size'][1]}; truth faces from `<RECORDING>-truth/faces/<camera>.jsonl`, "
                      "visible faces): recall per bin " +
                      ", ".join(f"{b}: {'n/a' if v is None else f'{v:.3f}'} (n={syn['counts'][b]})" for b, v in syn["recall"].items()) +
                      f"; faces < 10 px covered {syn['below_10px'][0]}/{syn['below_10px'][1]}; "
                      f"deface_video {syn['fps'] or 0:.2f} frames/s (end to end, with encode)."]
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text("\n".join(lines) + "\n")
        print("wrote", args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
