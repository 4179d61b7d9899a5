"""Benchmark of the synchronized multi-view clip loader (``MultiViewClipDataset``).

    python benchmarks/bench_loader.py [--work DIR] [--seconds 4] [--clips 1000]

Part 1, throughput (4 cameras, 1920x1080 at 60 fps, H.264 at ~17 Mbit/s (x264 CRF 23, GOP 30),
2-second contiguous clips at the native 60 fps, decoded at 1080p and delivered resized to
960x540 (a 4-view 2-s clip at native 1080p is 3 GB of uint8; at 960x540 it is 746 MB),
DataLoader with 2 workers), against, in the same run:

* the sequential decode limit of the same files: plain PyAV decode of every frame, one decoder
  thread, converted to RGB as the loader converts (the PyAV backend's ``frame_to_rgb``: one
  swscale call at the output size, or for an integer downscale RGB + OpenCV area resize into a
  preallocated buffer), (a) in one process and (b) in 2 processes (the loader's parallelism),
  each both at the stored size and at 960x540;
* a straightforward baseline: per-frame ``cv2.VideoCapture`` seeking (``CAP_PROP_POS_FRAMES``);
* torchcodec per-timestamp decoding like LeRobot's, if torchcodec can be imported.

Part 2, random access (4 cameras, 256x144 at 60 fps, 20 s, GOP 30; small so 1,000 clips fit in
minutes on 2 shared cores): 1,000 random 2-second clips sampled at 2 fps (T=4 per view), in the
main process; latency p50/p95 and RSS every 100 clips (peak and the trend over the last 800).

Prints the machine (platform, CPU count) and every figure; writes nothing but the test videos.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import platform
import resource
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def make_root(work: Path, name: str, *, size, n_frames, crf, gop) -> Path:
    from caltennis_data import pack_recording
    from caltennis_data.testing.dataset import make_recording

    root = work / name / "dataset"
    if (root / "meta" / "info.json").is_file():
        return root
    t0 = time.perf_counter()
    rec = make_recording(
        work / name / "rec",
        cameras=("W_01", "W_02", "E_03", "E_04"),
        n_frames=n_frames,
        fps=60.0,
        size=size,
        gop=gop,
        crf=crf,
        anonymized=True,
        offsets_s={"W_01": 0.0, "W_02": 0.0, "E_03": 0.0, "E_04": 0.0},
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pack_recording(rec.recording, root, allow_protocol_errors=True, clip_seconds=2.0)
    print(f"  made {name}: {time.perf_counter() - t0:.0f} s")
    return root


SIZE = (960, 540)


def sequential_decode(paths: list[str], size=None) -> int:
    """Decode every frame of ``paths`` and convert it to RGB at ``size`` the way the loader does."""
    import av
    from av.video.reformatter import VideoReformatter

    from caltennis_data.media.decode.base import resize_frame
    from caltennis_data.media.decode.pyav_backend import frame_to_rgb

    n, buf = 0, None
    for p in paths:
        with av.open(p) as c:
            fmt = VideoReformatter()  # a per-process reformatter (see media/decode/pyav_backend.py)
            for frame in c.decode(video=0):
                rgb = frame_to_rgb(frame, size, fmt)
                if buf is None:
                    w, h = size or (frame.width, frame.height)
                    buf = np.empty((h, w, 3), np.uint8)  # the reader's destination row
                resize_frame(rgb, size, buf)
                n += 1
    return n


def _seq_worker(paths, size, q):
    q.put(sequential_decode(paths, size))


def sequential_limit(paths: list[str], procs: int, size=None) -> float:
    if procs == 1:
        t0 = time.perf_counter()
        n = sequential_decode(paths, size)
        return n / (time.perf_counter() - t0)
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    parts = [paths[i::procs] for i in range(procs)]
    t0 = time.perf_counter()
    ps = [ctx.Process(target=_seq_worker, args=(part, size, q)) for part in parts]
    for p in ps:
        p.start()
    n = sum(q.get() for _ in ps)
    for p in ps:
        p.join()
    return n / (time.perf_counter() - t0)


def loader_throughput(root: Path, workers: int) -> tuple[float, int]:
    import torch

    import caltennis_data

    ds = caltennis_data.MultiViewClipDataset(root, clip_seconds=2.0, target_fps=60.0, min_views=4, size=SIZE)
    dl = torch.utils.data.DataLoader(
        ds,
        batch_size=1,
        num_workers=workers,
        collate_fn=caltennis_data.collate_clips,
        prefetch_factor=1 if workers else None,
    )
    t0 = time.perf_counter()
    n = 0
    for batch in dl:
        n += int(batch["valid"].sum())
    return n / (time.perf_counter() - t0), len(ds)


def cv2_seek_baseline(path: str, indices: np.ndarray) -> float:
    import cv2

    cap = cv2.VideoCapture(path)
    t0 = time.perf_counter()
    for i in indices:
        cap.set(cv2.CAP_PROP_POS_FRAMES, int(i))
        ok, frame = cap.read()
        if not ok:
            raise RuntimeError(f"cv2 could not read frame {i} of {path}")
        frame[..., ::-1].copy()  # BGR -> RGB, as a loader would
    dt = time.perf_counter() - t0
    cap.release()
    return len(indices) / dt


def torchcodec_baseline(path: str, times: np.ndarray) -> tuple[float | None, str]:
    try:
        from torchcodec.decoders import VideoDecoder
    except Exception as exc:  # noqa: BLE001 - report why it cannot run
        return None, f"{type(exc).__name__}: {str(exc).splitlines()[0][:160]}"
    dec = VideoDecoder(path, seek_mode="approximate")
    t0 = time.perf_counter()
    dec.get_frames_played_at(times.tolist())
    return len(times) / (time.perf_counter() - t0), "ok"


def random_access(root: Path, n_clips: int, seed: int = 0) -> dict:
    import caltennis_data

    ds = caltennis_data.MultiViewClipDataset(root, num_frames=4, target_fps=2.0, stride_s=1 / 60, min_views=4)
    rng = np.random.default_rng(seed)
    lat, rss = [], []
    for k in range(n_clips):
        i = int(rng.integers(len(ds)))
        t0 = time.perf_counter()
        ds[i]
        lat.append(time.perf_counter() - t0)
        if (k + 1) % 100 == 0:
            rss.append(rss_mb())
    lat = np.array(lat) * 1e3
    x = np.arange(len(rss)) * 100 + 100
    slope = float(np.polyfit(x[2:], rss[2:], 1)[0] * 1000) if len(rss) > 3 else float("nan")
    return {
        "clips": len(ds),
        "p50_ms": float(np.percentile(lat, 50)),
        "p95_ms": float(np.percentile(lat, 95)),
        "rss_mb": rss,
        "slope_mb_per_1000": slope,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "caltennis_bench_loader")
    ap.add_argument("--seconds", type=float, default=4.0, help="length of each 1080p camera video, s")
    ap.add_argument("--clips", type=int, default=1000, help="random clips for the latency/RSS part")
    ap.add_argument("--skip-throughput", action="store_true")
    ap.add_argument("--skip-random", action="store_true")
    args = ap.parse_args()
    print(
        f"machine: {platform.platform()}, {platform.processor() or platform.machine()}, os.cpu_count()={os.cpu_count()}, "
        f"load average {os.getloadavg()[0]:.1f}"
    )
    args.work.mkdir(parents=True, exist_ok=True)

    if not args.skip_throughput:
        print("part 1: throughput, 4 x 1080p60 H.264")
        root = make_root(
            args.work, f"hd_{args.seconds:g}s", size=(1920, 1080), n_frames=int(args.seconds * 60), crf=23, gop=30
        )
        from caltennis_data import DatasetRoot

        s = next(DatasetRoot(root).sessions())
        paths = [str(s.video_path(c)) for c in s.camera_ids]
        mbps = np.mean(
            [
                os.path.getsize(p) * 8 / (s.pts_s(c)[-1] - s.pts_s(c)[0] + 1 / 60) / 1e6
                for p, c in zip(paths, s.camera_ids)
            ]
        )
        print(f"  videos: {len(paths)} x {len(s.pts_s(s.camera_ids[0]))} frames, {mbps:.1f} Mbit/s each")
        lim = {}
        for procs in (1, 2):
            for size in (None, SIZE):
                lim[procs, size] = sequential_limit(paths, procs, size)
                print(
                    f"  sequential decode limit, {procs} process(es), {'decode+RGB' if size is None else 'decode+RGB+resize'}:"
                    f" {lim[procs, size]:7.1f} frames/s"
                )
        fps2, n = loader_throughput(root, 2)
        print(
            f"  MultiViewClipDataset, DataLoader 2 workers, {n} contiguous 2 s clips at {SIZE}: {fps2:7.1f} frames/s "
            f"= {fps2 / lim[2, SIZE]:.2f}x the 2-process limit with resize ({fps2 / lim[2, None]:.2f}x without), "
            f"{fps2 / lim[1, SIZE]:.2f}x the 1-process limit with resize"
        )
        fps0, _ = loader_throughput(root, 0)
        print(
            f"  MultiViewClipDataset, main process: {fps0:7.1f} frames/s = {fps0 / lim[1, SIZE]:.2f}x the "
            f"1-process limit with resize ({fps0 / lim[1, None]:.2f}x without)"
        )
        idx = np.arange(0, 60)
        cvf = cv2_seek_baseline(paths[0], idx)
        print(
            f"  baseline cv2.VideoCapture per-frame seek ({len(idx)} frames, 1 process): {cvf:7.1f} frames/s "
            f"-> loader (main process) is {fps0 / cvf:.1f}x faster"
        )
        tc, why = torchcodec_baseline(paths[0], s.pts_s(s.camera_ids[0])[:120])
        if tc is None:
            print(f"  torchcodec per-timestamp decode: could not run ({why})")
        else:
            print(
                f"  torchcodec per-timestamp decode (approximate seek, 120 frames): {tc:7.1f} frames/s "
                f"-> loader (main process) is {fps0 / tc:.2f}x"
            )

    if args.skip_random:
        return
    print(f"part 2: random access, {args.clips} random 2 s clips (T=4 at 2 fps) on 4 x 256x144@60, 20 s, main process")
    small = make_root(args.work, "small", size=(256, 144), n_frames=1200, crf=23, gop=30)
    r = random_access(small, args.clips)
    print(f"  {r['clips']} candidate clips; latency p50 {r['p50_ms']:.1f} ms, p95 {r['p95_ms']:.1f} ms")
    print(f"  RSS every 100 clips (MB): {' '.join(f'{x:.0f}' for x in r['rss_mb'])}")
    print(
        f"  RSS trend over clips 300..{args.clips}: {r['slope_mb_per_1000']:+.1f} MB per 1000 clips; "
        f"peak RSS {r['peak_rss_mb']:.0f} MB"
    )


if __name__ == "__main__":
    main()
