"""What a random 2-s 4-view clip costs to decode from 512x288 proxies, whatever their encoding (issue 23).

    python benchmarks/bench_proxy_decode.py PROXY.mp4 [--work DIR] [--frames N]

PROXY.mp4 is one proxy as ``caltennis proxies`` writes it (e.g. from the cache of
``bench_loader_real.py``: ``.../root/sessions/*/proxies/W_01_512x288.mp4``). It is transcoded (into
``--work``, outside the repository) to the cheaper encodings a training set could choose, and each
is decoded in the same run the way the loader does (threaded PyAV, RGB at 512x288):

- ``yuv444p``: the project's proxy, as given (x264 CRF 20, GOP 8, no B-frames, 4:4:4 for the PSNR
  target);
- ``yuv420p``: the same settings at 4:2:0 (half the chroma to decode and convert);
- ``yuv420p fastdecode``: 4:2:0 with x264's ``tune=fastdecode`` (CAVLC, no deblocking, no weighted
  prediction): the cheapest H.264 to decode.

Per encoding: bit rate, delivered frames/s (wall), CPU ms per frame (this process: decoder threads
and conversion), and what the issue's clip costs: a random 2-s clip of 4 views at 60 fps decodes
up to 491 frames with its GOP lead-ins (``bench_loader_real.py``), so ``491 x CPU ms`` is the CPU
time a clip needs, and that over 60 ms the number of fully used cores the p95 <= 60 ms target
needs at the least (decode only: no seek, no item assembly). CPU per frame is the figure to read on
a loaded machine; frames/s wall depends on the load. Prints the machine and the load average.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from fractions import Fraction
from pathlib import Path

#: Frames a random 2-s 4-view 60-fps clip decodes from GOP-8 proxies, at most (bench_loader_real.py).
CLIP_FRAMES = 491
#: The issue's latency target for such a clip, ms.
TARGET_MS = 60.0
VARIANTS = (("yuv420p", "yuv420p", {}), ("yuv420p fastdecode", "yuv420p", {"tune": "fastdecode"}))


def transcode(src: Path, dst: Path, pix_fmt: str, options: dict) -> None:
    """``src`` re-encoded with the proxy settings at ``pix_fmt`` (written once, atomically)."""
    import av

    if dst.is_file():
        return
    tmp = dst.with_suffix(".tmp.mp4")
    rate = Fraction(1, 60)
    with av.open(str(src)) as i, av.open(str(tmp), "w") as o:
        vin = i.streams.video[0]
        st = o.add_stream("libx264", rate=60)
        st.width, st.height, st.pix_fmt, st.time_base = vin.codec_context.width, vin.codec_context.height, pix_fmt, rate
        st.options = {"crf": "20", "g": "8", "bf": "0", **options}
        for k, frame in enumerate(i.decode(vin)):
            f = frame.reformat(format=pix_fmt)
            f.pts, f.time_base = k, rate
            for packet in st.encode(f):
                o.mux(packet)
        for packet in st.encode():
            o.mux(packet)
    os.replace(tmp, dst)


def decode_cost(path: Path, frames: int) -> tuple[float, float, int]:
    """(frames/s wall, CPU ms per frame, frames) decoding ``path`` to RGB at its size, threaded."""
    import av

    c0, t0, n = time.process_time(), time.perf_counter(), 0
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        s.thread_type = "AUTO"
        w, h = s.codec_context.width, s.codec_context.height
        for frame in c.decode(s):
            frame.to_ndarray(format="rgb24", width=w, height=h)
            n += 1
            if n >= frames:
                break
    wall = time.perf_counter() - t0
    return n / wall, (time.process_time() - c0) / n * 1e3, n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("proxy", type=Path, help="a proxy written by caltennis proxies")
    ap.add_argument("--work", type=Path, default=Path.home() / ".cache" / "caltennis-bench" / "proxy_variants")
    ap.add_argument("--frames", type=int, default=1800, help="frames decoded per encoding")
    args = ap.parse_args()
    if not args.proxy.is_file():
        ap.error(f"{args.proxy}: no such file (a proxy written by caltennis proxies)")
    args.work.mkdir(parents=True, exist_ok=True)
    files = {"yuv444p (the project's)": args.proxy}
    for name, pix_fmt, opts in VARIANTS:
        files[name] = args.work / f"{args.proxy.stem}_{name.replace(' ', '_')}.mp4"
        transcode(args.proxy, files[name], pix_fmt, opts)
    print(f"machine: {platform.platform()}, os.cpu_count()={os.cpu_count()}")
    print(f"load average at the start: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    print(
        "| encoding | Mbit/s | frames/s (wall) | CPU ms/frame | CPU ms per 2-s 4-view clip | cores for p95 <= 60 ms |"
    )
    print("|---|---|---|---|---|---|")
    import av

    with av.open(str(args.proxy)) as c:
        seconds = float(c.duration) / 1e6 if c.duration else float("nan")
    for name, path in files.items():
        fps, cpu_ms, n = decode_cost(path, args.frames)
        clip = CLIP_FRAMES * cpu_ms
        mbps = os.path.getsize(path) * 8 / seconds / 1e6
        print(f"| {name} | {mbps:.2f} | {fps:.0f} | {cpu_ms:.2f} | {clip:.0f} | {clip / TARGET_MS:.1f} |")
    print(f"load average at the end: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
