"""The clip loader on footage like an iPhone's, against the decode limit of the same files (issue 23).

    python benchmarks/bench_loader_real.py --cache DIR --build-only      # once: encode, pack, proxies
    python benchmarks/bench_loader_real.py --cache DIR [--plan idle25]   # the measurement, <= 24 min wall

Footage (``--build-only``, cached in ``--cache`` and reused): 4 views x ``--seconds`` (60) of
1920x1080 at 60 fps, procedural with natural-image texture, moving players and temporal sensor
noise (``caltennis_data.testing.footage``), H.264 (x264 veryfast) and HEVC (x265 ultrafast) at
``--mbps`` (24 Mbit/s), GOP 60 = 1 s, B-frames as the encoders choose; packed into a dataset root
with a 512x288 proxy of every video (``caltennis proxies``' encoder, CRF 20, GOP 8). The 4 views
are byte copies of one encoded file, and so are their proxies: the same decode work per view
for a quarter of the encode time (which on 2 shared cores is most of an hour per codec).

The plan (``PLANS``) runs, most important first, and skips (listing it) any job whose estimate,
from the decode limits measured earlier in the same run, would overrun its time budget:

1. per codec, ``repeats`` x (the **decode limit** -- threaded PyAV, every frame of the first
   ``limit_seconds`` of each file in sequence, to RGB at 960x540 the way the loader converts --
   then ``MultiViewClipDataset`` with 2 workers on random 2-s 60-fps clips at 960x540), each
   repeat with its own limit; the decode limits at 512x288 of the originals and of the proxies;
   originals vs proxies at 512x288 (2 workers, 60 fps); the latency of random 2-s 4-view clips
   from the proxies (0 workers, 60 and 30 fps, and 1-frame clips for the fixed cost per clip);
2. 0 and 4 workers at 60 fps, 0/2/4 workers at 30 fps, proxies vs originals at 30 fps and with
   0 workers, the conversion (one swscale call vs RGB + ``cv2.resize``), views in 4 threads vs 1,
   decord (H.264);
3. RSS of the proxies loader over as many random clips as the budget leaves (<= 2,000).

Per configuration: delivered frames/s, CPU ms per delivered frame (this process and its reaped
workers), page faults per frame, clip latency p50/p95 (time per item with 0 workers, time between
items with workers), RSS growth from clip 10 on (this process with 0 workers, the workers summed
with workers), wall time. Prints as it goes, and rewrites the markdown table (``--out``, default
``benchmarks/results/loader_real.md``) after every row, so an interrupted run keeps its figures.
``--plan smoke`` on a ``--seconds 4`` cache runs the same code in a few minutes.
``--plan rss2000`` runs only the originals' RSS target: the decode limit, then the 2-worker loader
(60 fps, 960x540) over 2,000 random clips, printing the workers' RSS every 100 clips; about 2 h
on 2 cores (the budget, 170 min, stops it early and the row says how many clips it got).
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import resource
import sys
import time
import warnings
from pathlib import Path

import numpy as np

CAMERAS = ("W_01", "W_02", "E_03", "E_04")
ORIG_SIZE = (960, 540)
PROXY_SIZE = (512, 288)
#: Originals that get proxies here. A proxy is H.264 at 512x288 whatever its original's codec, so
#: its decode cost does not depend on it; the HEVC originals are compared with the H.264
#: root's proxies of the same clips (making HEVC proxies here would cost another 3,600 HEVC decodes).
PROXY_CODECS = ("h264",)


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
    if codec not in PROXY_CODECS:
        return root
    t0 = time.perf_counter()
    _proxy_once(root)
    res = make_proxies(root, size=PROXY_SIZE)  # checks every row and file (kept), rebuilds the card
    if res.written:
        print(f"  proxies {codec}: {len(res.written)} written in {time.perf_counter() - t0:.0f} s")
    return root


def _proxy_once(root: Path) -> None:
    """The views are copies of one file: encode the first view's proxy with ``caltennis proxies``'
    own encoder and copy it for the others (rows as ``make_proxies`` writes them)."""
    import filecmp
    import shutil

    from caltennis_data.dataset import layout
    from caltennis_data.dataset import proxies as px
    from caltennis_data.dataset.reader import DatasetRoot

    s = next(DatasetRoot(root).sessions())
    first, *others = s.camera_ids
    if any(s.proxies.values()) or not all(
        filecmp.cmp(s.video_path(first), s.video_path(c), shallow=False) for c in others
    ):
        return  # done already, or not copies: make_proxies does every view
    gop, crf = 8, 20  # make_proxies' defaults
    rels = {c: layout.proxy_path(s.session_id, c, *PROXY_SIZE) for c in s.camera_ids}
    (root / rels[first]).parent.mkdir(parents=True, exist_ok=True)
    px._encode_proxy(s, first, PROXY_SIZE, gop, crf, root / rels[first])
    for c in others:
        shutil.copyfile(root / rels[first], root / rels[c])
    px._write_table(s, [px._row(s, c, rels[c], PROXY_SIZE, gop, crf, root / rels[c]) for c in s.camera_ids])


def decode_limit(paths: list[str], size, *, two_step: bool | None = None, seconds: float | None = None) -> dict:
    """Threaded PyAV, sequential, every frame (or the first ``seconds`` of each file) to RGB at
    ``size``, into one preallocated row: ``two_step=None`` converts as the loader does
    (:func:`caltennis_data.media.decode.pyav_backend.frame_to_rgb`, then the reader's resize),
    ``False`` in one swscale call, ``True`` RGB at the stored size + ``cv2.resize``."""
    import av
    import cv2
    from av.video.reformatter import VideoReformatter

    from caltennis_data.media.decode.base import resize_frame
    from caltennis_data.media.decode.pyav_backend import frame_to_rgb

    buf = np.empty((size[1], size[0], 3), np.uint8)
    n, c0, f0, t0 = 0, cpu_s(), faults(), time.perf_counter()
    for p in paths:
        with av.open(p) as c:
            st = c.streams.video[0]
            st.codec_context.thread_type = "AUTO"
            fmt = VideoReformatter()
            for k, frame in enumerate(c.decode(st)):
                if seconds is not None and k >= seconds * 60:
                    break
                if two_step is None:
                    resize_frame(frame_to_rgb(frame, size, fmt), size, buf)
                elif two_step:
                    rgb = fmt.reformat(frame, format="rgb24", threads=1).to_ndarray()
                    cv2.resize(rgb, size, dst=buf, interpolation=cv2.INTER_AREA)
                else:
                    buf[...] = fmt.reformat(
                        frame, width=size[0], height=size[1], format="rgb24", interpolation="AREA", threads=1
                    ).to_ndarray()
                n += 1
    dt = time.perf_counter() - t0
    return {
        "fps": n / dt,
        "cpu_ms": (cpu_s() - c0) / n * 1e3,
        "frames": n,
        "faults": (faults() - f0) / n,
        "wall_s": dt,
    }


def random_clips(root: Path, n: int, seed: int) -> list[dict]:
    from caltennis_data.dataset.reader import DatasetRoot

    s = next(DatasetRoot(root).sessions())
    t = [s.session_times(c) for c in s.camera_ids]
    lo, hi = max(x[0] for x in t), min(x[-1] for x in t) - 2.0
    rng = np.random.default_rng(seed)
    return [{"session_id": s.session_id, "start_time_s": float(x)} for x in rng.uniform(lo, hi, n)]


def _rss_of(pid: int) -> float:
    try:
        with open(f"/proc/{pid}/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6
    except OSError:
        return float("nan")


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
    deadline: float | None = None,
    num_frames: int | None = None,
    progress_every: int = 0,
    series_path: Path | None = None,
) -> dict:
    """``MultiViewClipDataset`` over ``clips`` (2-s clips at ``fps``, or ``num_frames`` frames),
    stopping early at ``deadline`` (``time.perf_counter()``). RSS: of this process with 0 workers,
    of the worker processes (summed) with workers, sampled after every item. With
    ``progress_every``, prints the clip count, time and RSS every that many items, and rewrites
    ``series_path`` (JSON: the RSS after every item, MB) each time, so an interrupted run keeps it.

    RSS growth (from clip 10 on): ``rss_growth_pct`` is the largest sample over the 10th; with
    workers the samples swing by up to an item's decoded frames (which worker holds one when the
    sample is taken), so ``rss_trend_pct`` compares medians instead: the last 100 samples against
    clips 10-110."""
    import torch

    from caltennis_data.dataset.torch_dataset import MultiViewClipDataset, collate_clips

    length = dict(num_frames=num_frames) if num_frames else dict(clip_seconds=2.0)
    ds = MultiViewClipDataset(
        root,
        clips=clips,
        target_fps=fps,
        min_views=1,
        size=size,
        proxies=proxies,
        decode_threads=decode_threads,
        backend=backend,
        **length,
    )
    frames, lat, rss, arrived, per_item = 0, [], [], [], []
    c0, f0 = cpu_s(), faults()
    t0 = time.perf_counter()
    if workers == 0:
        for i in range(len(ds)):
            t = time.perf_counter()
            item = ds[i]
            lat.append(time.perf_counter() - t)
            arrived.append(time.perf_counter())
            per_item.append(int(item["valid"].sum()))
            frames += per_item[-1]
            del item
            rss.append(rss_mb())
            if deadline is not None and time.perf_counter() > deadline:
                break
    else:
        dl = torch.utils.data.DataLoader(
            ds,
            batch_size=1,
            num_workers=workers,
            collate_fn=collate_clips,
            prefetch_factor=2,
            multiprocessing_context="fork",
        )
        it = iter(dl)
        pids = [w.pid for w in it._workers]
        t = t0
        for batch in it:
            now = time.perf_counter()
            lat.append(now - t)
            t = now
            arrived.append(now)
            per_item.append(int(batch["valid"].sum()))
            frames += per_item[-1]
            del batch
            rss.append(sum(_rss_of(pid) for pid in pids))
            if progress_every and len(rss) % progress_every == 0:
                print(f"    {len(rss)} clips, {now - t0:.0f} s, workers' RSS {rss[-1]:.0f} MB", flush=True)
                if series_path is not None:
                    tmp = series_path.with_suffix(".tmp")
                    tmp.write_text(json.dumps({"rss_mb_after_each_item": rss, "seconds": now - t0}))
                    os.replace(tmp, series_path)
            if deadline is not None and now > deadline:
                break
        del it, dl
    dt = time.perf_counter() - t0
    lat_ms = np.array(lat) * 1e3
    out = {
        "clips": len(lat),
        "fps": frames / dt,
        "cpu_ms": (cpu_s() - c0) / max(frames, 1) * 1e3,
        "frames": frames,
        "faults": (faults() - f0) / max(frames, 1),
        "p50_ms": float(np.percentile(lat_ms, 50)),
        "p95_ms": float(np.percentile(lat_ms, 95)),
        "wall_s": dt,
    }
    w = max(workers, 1)  # steady state: the items after the first round, over the time after it
    if len(arrived) > w + 1:
        out["fps_steady"] = sum(per_item[w:]) / (arrived[-1] - arrived[w - 1])
    if len(rss) > 20:
        # from clip 10 on (the first clips open the readers and fill the allocator's pools)
        out["rss_growth_pct"] = 100.0 * (max(rss[10:]) - rss[10]) / rss[10]
        out["rss_mb"] = rss[-1]
    if len(rss) >= 210:
        first, last = float(np.median(rss[10:110])), float(np.median(rss[-100:]))
        out["rss_trend_pct"] = 100.0 * (last - first) / first
    return out


@functools.lru_cache(maxsize=None)
def _keyframes(path: str) -> np.ndarray:
    from caltennis_data.media.decode import VideoReader

    return np.flatnonzero(VideoReader(path)._ensure_index().keyframe)


def decoded_per_clip(root: Path, clips: list[dict], fps: float, size, *, proxies: bool) -> float:
    """Frames a reader decodes per clip, all views: from the keyframe at or before each view's
    first frame to its last frame (the GOP lead-in included, non-reference frames not skipped)."""
    from caltennis_data.dataset.torch_dataset import MultiViewClipDataset

    ds = MultiViewClipDataset(root, clips=clips, clip_seconds=2.0, target_fps=fps, size=size, proxies=proxies)
    s = next(ds.root.sessions())
    keys = {}
    for cam in s.camera_ids:
        path = (s.proxy_path(cam, size) if proxies else None) or s.video_path(cam)
        keys[cam] = _keyframes(str(path))
    n = 0
    for i in range(len(ds)):
        info = ds.clip_info(i)
        for v, cam in enumerate(info.camera_ids):
            fi = info.frame_indices[v][info.valid[v]]
            k = keys[cam][np.searchsorted(keys[cam], fi[0], side="right") - 1]
            n += int(fi[-1] - k + 1)
    return n / len(ds)


def proxy_quality(root: Path, n: int = 12) -> str:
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
    return f"PSNR min {min(psnr):.1f} dB, mean {np.mean(psnr):.1f} dB, frame codes equal {same}/{len(psnr)}"


def fmt(r: dict) -> str:
    extra = f", RSS +{r['rss_growth_pct']:.2f} % ({r['rss_mb']:.0f} MB)" if "rss_growth_pct" in r else ""
    if "rss_trend_pct" in r:
        extra += f", median of the last 100 vs clips 10-110 {r['rss_trend_pct']:+.2f} %"
    lat = f", p50 {r['p50_ms']:.0f} ms, p95 {r['p95_ms']:.0f} ms" if "p50_ms" in r else ""
    n = f"{r['clips']} clips, " if "clips" in r else f"{r['frames']} frames, "
    return f"{n}{r['fps']:7.1f} frames/s, {r['cpu_ms']:5.2f} CPU ms/frame, {r['faults']:4.0f} faults/frame{lat}{extra}"


def rss_blocks(rss: list[float], block: int = 200) -> str:
    """Markdown table of an RSS series (MB after each item) per block of items: min, median, max.

    With workers a sample holds 0 to 2 decoded items depending on timing, so the block minimum
    (no item in flight) is the baseline a leak would raise, and the median the typical level.
    """
    r = np.asarray(rss, float)
    rows = ["| clips | min MB | median MB | max MB |", "|---|---|---|---|"]
    for a in range(10, len(r), block):
        b = min(a + block, len(r))
        rows.append(f"| {a + 1}-{b} | {r[a:b].min():.0f} | {np.median(r[a:b]):.0f} | {r[a:b].max():.0f} |")
    return "\n".join(rows)


#: What each plan runs, per codec: ``repeats`` of (decode limit + loader, 60 fps, 960x540, 2
#: workers) on ``clips`` clips; the other loader configurations on ``clips_more``; proxy latency
#: on ``latency_clips``. ``limit_seconds``: the decode limit reads the first that many seconds of
#: each of the 4 files. The last job (RSS of the proxies loader) fills what is left of
#: ``budget_min``, up to 2,000 clips. Jobs whose estimate (from the decode limits measured earlier
#: in the same run) would overrun the budget are skipped and listed as skipped.
PLANS = {
    "idle25": {
        "budget_min": 23.5,
        "limit_seconds": 10.0,
        "h264": dict(repeats=3, clips=16, clips_more=8, latency_clips=100, extras=True),
        "hevc": dict(repeats=3, clips=8, clips_more=4, latency_clips=0, extras=False),
    },
    # The originals' RSS target alone: 2-worker loader, 60 fps, 960x540, 2,000 clips (~2 h here).
    "rss2000": {"budget_min": 170.0, "limit_seconds": 10.0, "rss_only": True},
    "smoke": {  # the code path in a few minutes (a short cache: --seconds 4)
        "budget_min": 10.0,
        "limit_seconds": 1.0,
        "h264": dict(repeats=2, clips=2, clips_more=2, latency_clips=4, extras=True),
        "hevc": dict(repeats=1, clips=2, clips_more=2, latency_clips=0, extras=False),
    },
}


class Report:
    """Rows printed as they come and the markdown table rewritten after each (an interrupted run
    keeps what it measured)."""

    def __init__(self, path: Path | None, head: list[str]):
        self.path, self.head, self.rows, self.notes = path, head, [], []
        self.t0 = time.perf_counter()

    def add(self, codec: str, what: str, r: dict | None, ratio: str = "", note: str = "") -> None:
        self.rows.append((codec, what, r, ratio, note))
        print(
            f"  [{time.perf_counter() - self.t0:6.0f} s] {codec} {what}: "
            + (fmt(r) if r else note)
            + (f"; {ratio}" if ratio else ""),
            flush=True,
        )
        self.write()

    def note(self, text: str) -> None:
        self.notes.append(text)
        print(f"  {text}", flush=True)
        self.write()

    def write(self) -> None:
        if self.path is None:
            return
        out = list(self.head)
        out += [
            f"- load average now: {' '.join(f'{x:.1f}' for x in os.getloadavg())}, "
            f"{time.perf_counter() - self.t0:.0f} s into the run",
            "",
            "| codec | configuration | clips | frames/s | CPU ms/frame | page faults/frame | "
            "clip p50 / p95 ms | RSS growth | ratio | wall s |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for codec, what, r, ratio, note in self.rows:
            if r is None:
                out.append(f"| {codec} | {what} | | | | | | | {note} | |")
                continue
            lat = f"{r['p50_ms']:.0f} / {r['p95_ms']:.0f}" if "p50_ms" in r else ""
            rss = f"{r['rss_growth_pct']:+.2f} % over {r['clips'] - 10} clips" if "rss_growth_pct" in r else ""
            if "rss_trend_pct" in r:
                rss += f" (medians, last 100 vs 10-110: {r['rss_trend_pct']:+.2f} %)"
            out.append(
                f"| {codec} | {what} | {r.get('clips', '')} | {r['fps']:.1f} | {r['cpu_ms']:.2f} | "
                f"{r['faults']:.0f} | {lat} | {rss} | {ratio} | {r['wall_s']:.0f} |"
            )
        out += [""] + [f"- {n}" for n in self.notes]
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text("\n".join(out) + "\n")
        os.replace(tmp, self.path)


def run_plan(args, roots: dict[str, Path], rep: Report) -> None:
    """The plan's jobs, most important first: per codec the headline ratio in its repeats, the
    proxies against the originals and the proxies' latency; then the other configurations; then
    the RSS run in what is left of the budget."""
    from caltennis_data.dataset.reader import DatasetRoot

    plan = dict(PLANS[args.plan])
    if args.budget_min is not None:
        plan["budget_min"] = args.budget_min
    budget_end = rep.t0 + plan["budget_min"] * 60.0
    L = plan["limit_seconds"]
    speed: dict[tuple, float] = {}  # (codec, source, size) -> decode-limit frames/s measured in this run
    lims: dict[tuple, dict] = {}  # (codec, source, size) -> the latest decode limit

    def fits(est_s: float, codec: str, what: str) -> bool:
        if time.perf_counter() + est_s <= budget_end:
            return True
        rep.add(codec, what, None, note=f"skipped: estimated {est_s:.0f} s, past the {plan['budget_min']:g}-min budget")
        return False

    def limit(codec, size, *, proxies=False, label=""):
        s = next(DatasetRoot(roots[codec]).sessions())
        paths = [str(s.proxy_path(c, PROXY_SIZE) if proxies else s.video_path(c)) for c in s.camera_ids]
        src = "proxies" if proxies else "originals"
        what = (
            f"decode limit{label}, {src} -> {size[0]}x{size[1]} (threaded PyAV, sequential, first {L:g} s of each file)"
        )
        if not fits(len(paths) * L * 60 / speed.get((codec, src, size), 60.0) + 2.0, codec, what):
            return None
        r = decode_limit(paths, size, seconds=L)
        speed[codec, src, size], lims[codec, src, size] = r["fps"], r
        rep.add(codec, what, r)
        return r

    def loader(codec, clips, fps, size, workers, *, proxies=False, label="", **kw):
        src = "proxies" if proxies else "originals"
        what = f"loader{label} {fps:g} fps, {src} -> {size[0]}x{size[1]}, {workers} workers"
        lim = lims.get((codec, src, size))
        per_clip = decoded_per_clip(roots[codec], clips[:4], fps, size, proxies=proxies)
        v = speed.get((codec, src, size)) or speed.get((codec, src, ORIG_SIZE)) or 40.0
        if lim is None or not fits(len(clips) * per_clip / v / (0.8 if workers else 0.6) + 5.0, codec, what):
            if lim is None:
                rep.add(codec, what, None, note="skipped: its decode limit was not measured")
            return None
        r = run_loader(roots[codec], clips, fps, size, workers, proxies=proxies, **kw)
        r["decoded_per_clip"] = per_clip
        ratio = ""
        if kw.get("num_frames") is None:
            ratio = f"{r['fps'] / lim['fps']:.2f}x the decode limit"
            if "fps_steady" in r:
                ratio += f" ({r['fps_steady'] / lim['fps']:.2f}x after the first round of items)"
        rep.add(codec, what, r, ratio)
        return r

    def versus(codec, fps, workers, clips):
        pc = codec if codec in PROXY_CODECS else PROXY_CODECS[0]  # the same clips (same starts)
        o = loader(codec, clips, fps, PROXY_SIZE, workers)
        p = loader(pc, clips, fps, PROXY_SIZE, workers, proxies=True)
        if o and p:
            rep.note(
                f"{codec} 512x288, {fps:g}-fps clips, {workers} workers: proxies{'' if pc == codec else f' (of the {pc} root)'} "
                f"{p['fps'] / o['fps']:.2f}x the frames/s of the same clips from the 1080p originals (target >= 4x)"
            )

    clips = {c: random_clips(roots[c], 2000, args.seed) for c in args.codecs}
    if plan.get("rss_only"):
        for codec in args.codecs:
            if limit(codec, ORIG_SIZE) is None:
                continue
            r = run_loader(
                roots[codec],
                clips[codec],
                60.0,
                ORIG_SIZE,
                2,
                proxies=False,
                deadline=budget_end - 10.0,
                progress_every=100,
                series_path=args.out.with_suffix(".rss.json"),
            )
            rep.add(
                codec,
                "RSS run: loader 60 fps, originals -> 960x540, 2 workers, 2,000 clips or until the budget ends",
                r,
                f"{r['fps'] / lims[codec, 'originals', ORIG_SIZE]['fps']:.2f}x the decode limit",
            )
        return
    rep.note(
        f"{args.codecs[0]} proxy quality (CRF 20, 512x288 vs the original frame resized, OpenCV area): "
        f"{proxy_quality(roots[args.codecs[0]])}"
    )
    for codec in args.codecs:  # 1. the targets
        cp, cl = plan[codec], clips[codec]
        for k in range(cp["repeats"]):  # each repeat with its own decode limit, right before it
            limit(codec, ORIG_SIZE, label=f" (repeat {k + 1})")
            loader(codec, cl[: cp["clips"]], 60.0, ORIG_SIZE, 2, label=f" (repeat {k + 1})")
        limit(codec, PROXY_SIZE)
        if codec in PROXY_CODECS:
            limit(codec, PROXY_SIZE, proxies=True)
        versus(codec, 60.0, 2, cl[: cp["clips_more"]])
        if cp["latency_clips"]:  # random 2-s 4-view clips from the proxies, in the main process
            lp = lims.get((codec, "proxies", PROXY_SIZE))
            for fps in (60.0, 30.0):
                r = loader(codec, cl[: cp["latency_clips"]], fps, PROXY_SIZE, 0, proxies=True)
                if r:
                    rep.note(
                        f"{codec} proxies, {fps:g}-fps clips, 0 workers: p95 latency {r['p95_ms']:.0f} ms (target <= 60 ms);"
                        f" {r['decoded_per_clip']:.0f} frames decoded per clip at most (GOP lead-in included), "
                        f"{r['decoded_per_clip'] / lp['fps'] * 1e3:.0f} ms at the proxies' decode limit"
                    )
            one = loader(
                codec,
                cl[: cp["latency_clips"]],
                60.0,
                PROXY_SIZE,
                0,
                proxies=True,
                num_frames=1,
                label=" (1-frame clips)",
            )
            if one:
                rep.note(
                    f"{codec} proxies, the fixed cost of a clip (4 views x 1 frame: seek + GOP lead-in + item): "
                    f"p50 {one['p50_ms']:.1f} ms, p95 {one['p95_ms']:.1f} ms"
                )
    for codec in args.codecs:  # 2. the other configurations
        cp, cl = plan[codec], clips[codec]
        m = cl[: cp["clips_more"]]
        for fps, ws in ((60.0, (0, 4)), (30.0, (0, 2, 4) if cp["extras"] else (2,))):
            for w in ws:
                loader(codec, m, fps, ORIG_SIZE, w)
        if not cp["extras"]:
            continue
        versus(codec, 30.0, 2, m)
        versus(codec, 60.0, 0, m[: max(len(m) // 2, 2)])
        s = next(DatasetRoot(roots[codec]).sessions())
        for size in (ORIG_SIZE, PROXY_SIZE):
            a = decode_limit([str(s.video_path(s.camera_ids[0]))], size, two_step=True, seconds=L / 2)
            b = decode_limit([str(s.video_path(s.camera_ids[0]))], size, two_step=False, seconds=L / 2)
            rep.note(
                f"{codec} one view to {size[0]}x{size[1]}, threaded decode + conversion: RGB at 1080p + cv2.resize "
                f"{a['cpu_ms']:.2f} CPU ms/frame, one swscale call {b['cpu_ms']:.2f}"
            )
        few = m[: max(len(m) // 2, 2)]
        one = loader(codec, few, 60.0, ORIG_SIZE, 0, decode_threads=1, label=" (views in 1 thread)")
        par = loader(codec, few, 60.0, ORIG_SIZE, 0, label=" (views in 4 threads)")
        if one and par:
            rep.note(
                f"{codec} views in 4 threads vs 1 (0 workers): {par['fps'] / one['fps']:.2f}x frames/s, "
                f"{par['cpu_ms'] / one['cpu_ms']:.2f}x CPU per frame"
            )
        if codec == "h264":
            d = loader(codec, few, 60.0, ORIG_SIZE, 0, backend="decord", label=" (decord)")
            if d and par:
                rep.note(f"decord vs PyAV (H.264, 0 workers, 960x540): {d['fps'] / par['fps']:.2f}x frames/s")
    # 3. RSS over as many random clips as the budget leaves (<= 2,000), from the proxies
    codec = args.codecs[0]
    if budget_end - time.perf_counter() > 60:
        r = run_loader(
            roots[codec],
            random_clips(roots[codec], 2000, args.seed + 1),
            60.0,
            PROXY_SIZE,
            0,
            proxies=True,
            deadline=budget_end - 10.0,
        )
        rep.add(
            codec, "RSS run: loader 60 fps, proxies -> 512x288, 0 workers, until the budget ends (<= 2,000 clips)", r
        )
    else:
        rep.add(codec, "RSS run (proxies)", None, note="skipped: no budget left")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "caltennis-bench")
    ap.add_argument("--seconds", type=float, default=60.0, help="length of each camera video, s (issue: >= 60)")
    ap.add_argument("--mbps", type=float, default=24.0, help="encoder bit rate, Mbit/s (iPhone: 20-50)")
    ap.add_argument("--codecs", nargs="+", default=["h264", "hevc"], choices=["h264", "hevc"])
    ap.add_argument("--plan", choices=sorted(PLANS), default="idle25", help="what to run and the time budget")
    ap.add_argument("--budget-min", type=float, default=None, help="override the plan's time budget, minutes")
    ap.add_argument("--build-only", action="store_true", help="encode, pack and make proxies into --cache, then stop")
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results" / "loader_real.md")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--rss-blocks",
        type=Path,
        metavar="SERIES.json",
        help="print the per-block RSS table of an RSS run's series (the .rss.json beside --out) and stop",
    )
    args = ap.parse_args()
    if args.rss_blocks is not None:
        print(rss_blocks(json.loads(args.rss_blocks.read_text())["rss_mb_after_each_item"]))
        return
    warnings.filterwarnings("ignore", message="This DataLoader will create")  # 4 workers on 2 cores: on purpose
    args.cache.mkdir(parents=True, exist_ok=True)
    if args.build_only:
        for codec in args.codecs:
            print(f"{codec}: {make_root(args.cache, codec, args.seconds, args.mbps)}")
        return
    roots, missing = {}, []
    for codec in args.codecs:
        base = args.cache / f"{codec}_{args.seconds:g}s_{args.mbps:g}mbps_copies"
        if not (base / "root" / "meta" / "info.json").is_file():
            missing.append(f"{codec} NOT MEASURED: no cached footage in {base} (make it with --build-only)")
            if codec == PROXY_CODECS[0]:
                raise SystemExit(missing[-1])
            print(missing[-1])
            continue
        roots[codec] = make_root(args.cache, codec, args.seconds, args.mbps)  # (re)makes missing proxies only
    args.codecs = list(roots)
    load0 = os.getloadavg()
    try:
        import torchcodec.decoders  # noqa: F401

        tc = "imports (not measured here)"
    except Exception as exc:  # noqa: BLE001 - say why it cannot be measured
        tc = f"does not import ({type(exc).__name__}: {str(exc).splitlines()[0][:140]})"
    from caltennis_data.dataset.reader import DatasetRoot

    files = []
    for codec, root in roots.items():
        s = next(DatasetRoot(root).sessions())
        dur = len(s.pts_s(s.camera_ids[0])) / 60.0
        mb = np.mean([os.path.getsize(s.video_path(c)) * 8 / dur / 1e6 for c in s.camera_ids])
        pmb = [
            os.path.getsize(s.proxy_path(c, PROXY_SIZE)) * 8 / dur / 1e6
            for c in s.camera_ids
            if s.proxy_path(c, PROXY_SIZE)
        ]
        prox = f" (proxies {np.mean(pmb):.2f} Mbit/s)" if pmb else ""
        files.append(f"{codec} {len(s.camera_ids)} x {dur:.0f} s, {mb:.1f} Mbit/s each{prox}")
    head = [
        "# Loader on iPhone-like footage (`benchmarks/bench_loader_real.py`, issue 23)",
        "",
        f"Written by `python benchmarks/bench_loader_real.py {' '.join(sys.argv[1:])}` "
        f"(plan {args.plan}, budget {args.budget_min or PLANS[args.plan]['budget_min']:g} min).",
        "",
        f"- machine: {platform.platform()}, {platform.processor() or platform.machine()}, os.cpu_count()={os.cpu_count()}",
        f"- load average at the start: {' '.join(f'{x:.1f}' for x in load0)}",
        f"- footage: 1920x1080 at 60 fps, procedural natural-image texture + moving players + sensor noise, "
        f"GOP 60; the 4 views are copies of one encoded file (the same decode work per view); {'; '.join(files)}",
        "- clips: 2 s, uniform random starts, the same clips in every configuration of a codec; frames/s are "
        "delivered frames; CPU ms/frame counts this process and its reaped workers; latency is time per item "
        "(0 workers) or between items (workers); RSS growth from clip 10 on (0 workers: this process; "
        "workers: the workers, summed)",
        f"- torchcodec: {tc}",
        *(f"- {m}" for m in missing),
    ]
    print("\n".join(head), flush=True)
    rep = Report(args.out, head)
    run_plan(args, roots, rep)
    rep.note(f"load average at the end: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
