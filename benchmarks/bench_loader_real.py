"""The clip loader on footage like an iPhone's, against the decode limit of the same files (issue 23).

    python benchmarks/bench_loader_real.py [--seconds 60] [--clips 200] [--workers 0 2 4]
        [--codecs h264 hevc] [--fps 30 60] [--cache DIR] [--repeats 1]

Footage: 4 views x ``--seconds`` of 1920x1080 at 60 fps, procedural with natural-image texture,
moving players and temporal sensor noise (``caltennis_data.testing.footage``), encoded at
``--mbps`` (default 24 Mbit/s, x264 veryfast / x265 ultrafast, GOP 60 = 1 s), packed into a dataset
root, and a 512x288 proxy of every video (``caltennis proxies``). Everything is cached under
``--cache`` (default ``~/.cache/caltennis-bench``) and reused by later runs.

Measured, in one run:

* **decode limit**: threaded PyAV (``thread_type=AUTO``), every frame of the 4 files in sequence, to
  RGB at the output size (one swscale call, area), the loader's work without the loader;
* **loader**: ``MultiViewClipDataset`` over ``--clips`` random 2-s clips (uniform random starts,
  the same clips for every configuration) at 30 and 60 fps, ``DataLoader`` with 0, 2, 4 workers,
  at 960x540 from the originals, and at 512x288 from the proxies and from the originals;
* per configuration: delivered frames/s, CPU ms per delivered frame (this process and its reaped
  workers), clip latency p50/p95 (time per item in the main process with 0 workers; time between
  items with workers), RSS growth of the process that decodes (0 workers) from clip 10 on;
* proxy quality: PSNR of proxy frames against the originals resized (OpenCV area) at the same
  frame, and the frame codes of both.

The default ``--clips 200`` is what fits a short run on a small machine, not the issue's 2,000
(give ``--clips 2000``). Prints the machine, the load average before and after, and every figure.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import time
import warnings
from pathlib import Path

import numpy as np

CAMERAS = ("W_01", "W_02", "E_03", "E_04")
ORIG_SIZE = (960, 540)
PROXY_SIZE = (512, 288)


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def cpu_s() -> float:
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def faults() -> int:
    """Minor page faults of this process and its reaped children (fresh memory touched)."""
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_minflt + b.ru_minflt


def make_root(cache: Path, codec: str, seconds: float, mbps: float) -> Path:
    """The packed 4-view root (cached), with 512x288 proxies."""
    from caltennis_data.dataset.pack import pack_recording
    from caltennis_data.dataset.proxies import make_proxies
    from caltennis_data.testing.dataset import make_recording

    base = cache / f"{codec}_{seconds:g}s_{mbps:g}mbps_copies"
    root = base / "root"
    if not (root / "meta" / "info.json").is_file():
        t0 = time.perf_counter()
        rec = make_recording(
            base / "rec",
            cameras=CAMERAS,
            n_frames=int(round(seconds * 60)),
            fps=60.0,
            size=(1920, 1080),
            gop=60,
            anonymized=False,
            footage="natural",
            codec=codec,
            bitrate=int(mbps * 1e6),
            offsets_s={c: 0.0 for c in CAMERAS},
            same_video=True,  # one encode copied to the 4 views: the same decode work, 1/4 the encode time
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            pack_recording(
                rec.recording, root, allow_protocol_errors=True, allow_unverified_faces=True, clip_seconds=2.0
            )
        print(f"  encoded and packed {codec}: {time.perf_counter() - t0:.0f} s")
    t0 = time.perf_counter()
    res = make_proxies(root, size=PROXY_SIZE)
    if res.written:
        print(f"  proxies {codec}: {len(res.written)} written in {time.perf_counter() - t0:.0f} s")
    return root


def decode_limit(paths: list[str], size, *, two_step: bool | None = None) -> dict:
    """Threaded PyAV, sequential, every frame to RGB at ``size``: in one swscale call, or
    (``two_step``) RGB at the stored size then ``cv2.resize``. ``None``: as the loader does
    (two steps for an integer downscale such as 1920x1080 -> 960x540, else one call)."""
    import av
    import cv2
    from av.video.reformatter import VideoReformatter

    n, c0, f0, t0 = 0, cpu_s(), faults(), time.perf_counter()
    for p in paths:
        with av.open(p) as c:
            st = c.streams.video[0]
            st.codec_context.thread_type = "AUTO"
            fmt = VideoReformatter()
            for frame in c.decode(st):
                if two_step is None:
                    two_step = frame.width % size[0] == 0 and frame.width // size[0] == frame.height / size[1] > 1
                if two_step:
                    rgb = fmt.reformat(frame, format="rgb24", threads=1).to_ndarray()
                    cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
                else:
                    fmt.reformat(
                        frame, width=size[0], height=size[1], format="rgb24", interpolation="AREA", threads=1
                    ).to_ndarray()
                n += 1
    dt = time.perf_counter() - t0
    return {"fps": n / dt, "cpu_ms": (cpu_s() - c0) / n * 1e3, "frames": n, "faults": (faults() - f0) / n}


def random_clips(root: Path, n: int, seed: int) -> list[dict]:
    from caltennis_data.dataset.reader import DatasetRoot

    s = next(DatasetRoot(root).sessions())
    t = [s.session_times(c) for c in s.camera_ids]
    lo, hi = max(x[0] for x in t), min(x[-1] for x in t) - 2.0
    rng = np.random.default_rng(seed)
    return [{"session_id": s.session_id, "start_time_s": float(x)} for x in rng.uniform(lo, hi, n)]


def run_loader(
    root: Path,
    clips: list[dict],
    fps: float,
    size,
    workers: int,
    *,
    proxies: bool,
    decode_threads: int | None = None,
    backend: str | None = None,
) -> dict:
    import torch

    from caltennis_data.dataset.torch_dataset import MultiViewClipDataset, collate_clips

    ds = MultiViewClipDataset(
        root,
        clips=clips,
        clip_seconds=2.0,
        target_fps=fps,
        min_views=1,
        size=size,
        proxies=proxies,
        decode_threads=decode_threads,
        backend=backend,
    )
    frames, lat, rss = 0, [], []
    c0, f0 = cpu_s(), faults()
    if workers == 0:
        t0 = time.perf_counter()
        for i in range(len(ds)):
            t = time.perf_counter()
            item = ds[i]
            lat.append(time.perf_counter() - t)
            frames += int(item["valid"].sum())
            del item
            rss.append(rss_mb())
    else:
        dl = torch.utils.data.DataLoader(
            ds,
            batch_size=1,
            num_workers=workers,
            collate_fn=collate_clips,
            prefetch_factor=2,
            multiprocessing_context="fork",
        )
        t0 = time.perf_counter()
        t = t0
        for batch in dl:
            now = time.perf_counter()
            lat.append(now - t)
            t = now
            frames += int(batch["valid"].sum())
        del dl
    dt = time.perf_counter() - t0
    lat_ms = np.array(lat) * 1e3
    out = {
        "fps": frames / dt,
        "cpu_ms": (cpu_s() - c0) / max(frames, 1) * 1e3,
        "frames": frames,
        "faults": (faults() - f0) / max(frames, 1),
        "p50_ms": float(np.percentile(lat_ms, 50)),
        "p95_ms": float(np.percentile(lat_ms, 95)),
    }
    if rss and len(rss) > 10:
        out["rss_growth_pct"] = 100.0 * (max(rss[10:]) - rss[10]) / rss[10]
        out["rss_mb"] = rss[-1]
    return out


def proxy_quality(root: Path, n: int = 12) -> dict:
    import cv2

    from caltennis_data.dataset.reader import DatasetRoot
    from caltennis_data.media.decode import VideoReader
    from caltennis_data.media.framecode import read_frame_code

    s = next(DatasetRoot(root).sessions())
    psnr, same = [], 0
    for cam in s.camera_ids[:2]:
        idx = np.linspace(0, len(s.pts_s(cam)) - 1, n).astype(int)
        with VideoReader(s.video_path(cam)) as o, VideoReader(s.proxy_path(cam, PROXY_SIZE)) as p:
            a, b = o.get_frames(idx), p.get_frames(idx)
        for i, fa, fb in zip(idx, a, b):
            ref = cv2.resize(fa, PROXY_SIZE, interpolation=cv2.INTER_AREA).astype(np.float64)
            psnr.append(10 * np.log10(255.0**2 / np.mean((ref - fb) ** 2)))
            same += read_frame_code(fa) == read_frame_code(fb) == i
    return {"psnr_min": min(psnr), "psnr_mean": float(np.mean(psnr)), "codes_equal": f"{same}/{len(psnr)}"}


def fmt(r: dict) -> str:
    extra = f", RSS +{r['rss_growth_pct']:.1f} % ({r['rss_mb']:.0f} MB)" if "rss_growth_pct" in r else ""
    return (
        f"{r['fps']:7.1f} frames/s, {r['cpu_ms']:5.2f} CPU ms/frame, {r['faults']:6.0f} page faults/frame, "
        f"p50 {r['p50_ms']:6.0f} ms, "
        f"p95 {r['p95_ms']:6.0f} ms{extra}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "caltennis-bench")
    ap.add_argument("--seconds", type=float, default=60.0, help="length of each camera video, s (issue: >= 60)")
    ap.add_argument("--mbps", type=float, default=24.0, help="encoder bit rate, Mbit/s (iPhone: 20-50)")
    ap.add_argument("--clips", type=int, default=200, help="random 2-s clips per configuration (issue: 2,000)")
    ap.add_argument("--workers", type=int, nargs="+", default=[0, 2, 4])
    ap.add_argument("--codecs", nargs="+", default=["h264", "hevc"], choices=["h264", "hevc"])
    ap.add_argument("--fps", type=float, nargs="+", default=[30.0, 60.0])
    ap.add_argument("--repeats", type=int, default=1, help="repeat the 960x540 2-worker ratio this many times")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-proxy-compare", action="store_true", help="skip the 512x288 proxies-vs-originals runs")
    args = ap.parse_args()
    print(
        f"machine: {platform.platform()}, {platform.processor() or platform.machine()}, "
        f"os.cpu_count()={os.cpu_count()}, load average {' '.join(f'{x:.1f}' for x in os.getloadavg())}"
    )
    print(
        f"settings: {len(CAMERAS)} views x {args.seconds:g} s 1080p60, {args.mbps:g} Mbit/s, {args.clips} random "
        f"2-s clips per configuration, workers {args.workers}, clip rates {args.fps}"
    )
    try:
        import torchcodec.decoders  # noqa: F401

        print("torchcodec: imports (not measured here)")
    except Exception as exc:  # noqa: BLE001 - say why it cannot be measured
        print(f"torchcodec: does not import ({type(exc).__name__}: {str(exc).splitlines()[0][:140]})")
    args.cache.mkdir(parents=True, exist_ok=True)
    for codec in args.codecs:
        print(f"\n== {codec} ==")
        root = make_root(args.cache, codec, args.seconds, args.mbps)
        from caltennis_data.dataset.reader import DatasetRoot

        s = next(DatasetRoot(root).sessions())
        paths = [str(s.video_path(c)) for c in s.camera_ids]
        dur = len(s.pts_s(s.camera_ids[0])) / 60.0
        mbps = [os.path.getsize(p) * 8 / dur / 1e6 for p in paths]
        pmb = [os.path.getsize(s.proxy_path(c, PROXY_SIZE)) * 8 / dur / 1e6 for c in s.camera_ids]
        print(f"  files: {len(paths)} x {dur:.0f} s, {np.mean(mbps):.1f} Mbit/s each (proxies {np.mean(pmb):.2f})")
        print(f"  proxy quality (CRF 20, 512x288 vs the original resized): {proxy_quality(root)}")
        clips = random_clips(root, args.clips, args.seed)
        lim = {size: decode_limit(paths, size) for size in (ORIG_SIZE, PROXY_SIZE)}
        plim = decode_limit([str(s.proxy_path(c, PROXY_SIZE)) for c in s.camera_ids], PROXY_SIZE)
        for size in (ORIG_SIZE, PROXY_SIZE):
            old = decode_limit(paths[:1], size, two_step=True)
            new = decode_limit(paths[:1], size, two_step=False)
            print(
                f"  one view to {size[0]}x{size[1]}: RGB at 1080p + cv2.resize {old['cpu_ms']:5.2f} CPU ms/frame "
                f"({old['faults']:.0f} page faults); one swscale call {new['cpu_ms']:5.2f} CPU ms/frame "
                f"({new['faults']:.0f} page faults)"
            )
        for size, r in lim.items():
            print(
                f"  decode limit, originals -> {size[0]}x{size[1]}: {r['fps']:7.1f} frames/s, "
                f"{r['cpu_ms']:5.2f} CPU ms/frame, {r['faults']:.0f} page faults/frame"
            )
        print(
            f"  decode limit, proxies  -> 512x288: {plim['fps']:7.1f} frames/s, {plim['cpu_ms']:5.2f} CPU ms/frame, "
            f"{plim['faults']:.0f} page faults/frame"
        )
        for fps in args.fps:
            for w in args.workers:
                r = run_loader(root, clips, fps, ORIG_SIZE, w, proxies=False)
                print(
                    f"  loader {fps:g} fps, originals -> 960x540, {w} workers: {fmt(r)}; "
                    f"{r['fps'] / lim[ORIG_SIZE]['fps']:.2f}x the decode limit"
                )
            for w in [] if args.skip_proxy_compare else args.workers:
                o = run_loader(root, clips, fps, PROXY_SIZE, w, proxies=False)
                p = run_loader(root, clips, fps, PROXY_SIZE, w, proxies=True)
                print(f"  loader {fps:g} fps, 512x288, {w} workers: originals {fmt(o)}")
                print(
                    f"  loader {fps:g} fps, 512x288, {w} workers: proxies   {fmt(p)}; "
                    f"{p['fps'] / o['fps']:.2f}x the originals"
                )
        if 2 in args.workers:
            for rep in range(max(args.repeats - 1, 0)):
                r = run_loader(root, clips, 60.0, ORIG_SIZE, 2, proxies=False)
                print(
                    f"  repeat {rep + 2}: loader 60 fps, originals -> 960x540, 2 workers: {fmt(r)}; "
                    f"{r['fps'] / lim[ORIG_SIZE]['fps']:.2f}x"
                )
        one = run_loader(root, clips[: max(args.clips // 4, 4)], 60.0, ORIG_SIZE, 0, proxies=False, decode_threads=1)
        par = run_loader(root, clips[: max(args.clips // 4, 4)], 60.0, ORIG_SIZE, 0, proxies=False)
        print(
            f"  views in parallel threads (0 workers, 60 fps, 960x540): 1 thread {one['fps']:.1f}, "
            f"{len(CAMERAS)} threads {par['fps']:.1f} frames/s ({par['fps'] / one['fps']:.2f}x)"
        )
        if codec == "h264":
            d = run_loader(root, clips[: max(args.clips // 4, 4)], 60.0, ORIG_SIZE, 0, proxies=False, backend="decord")
            print(f"  decord backend (0 workers, 60 fps, 960x540): {fmt(d)}; {d['fps'] / par['fps']:.2f}x PyAV")
    print(f"\nload average at the end: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
