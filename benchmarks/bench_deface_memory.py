"""Benchmark: peak RSS of one deface task and one verify task at 1080p, base commit vs this tree.

Run: ``nice python benchmarks/bench_deface_memory.py [--frames 61] [--base 9996058] [--out benchmarks/results/deface_memory.md]``

Issue 18 target: peak RSS per deface/verify task <= 2 GB at 1080p (declared as
``caltennis_data.privacy.DEFACE_TASK_MEMORY_BYTES`` / ``VERIFY_TASK_MEMORY_BYTES``).

In one run, on one synthetic 1920x1080 @ 60 fps clip (three faces of 14-40 px on moving
players; ``--frames`` 61 = two of the detector's full 2x passes, at frames 0 and 60, and one
frame of the verifier's sensitive search):

1. the **baseline** is the code of the base commit, exported with ``git archive`` into a
   temporary folder (the real old code, not a switch in the new one);
2. the **target** is this working tree.

Each of the four stages (deface and verify, old and new) runs in its own fresh process with one
inference thread (as a pool or Ray worker), which reports wall time, CPU time and its peak RSS
(``ru_maxrss``). The outputs of old and new are compared byte for byte: the anonymized video,
the mask log, and the verification record (with its paths, creation time and timings
removed, the only fields that may differ, and its findings compared by content across the
schema 2 -> 3 change, see ``_record``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tarfile
import tempfile
from io import BytesIO
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_MAKE = r"""
import sys
from caltennis_data.testing.privacy import FaceSpec, write_face_video
faces = [FaceSpec(14, 400, 300, 2, 0, 1), FaceSpec(40, 1200, 500, -1.5, 0.5, 0), FaceSpec(22, 1600, 700, 0, -1, 5)]
write_face_video(sys.argv[1], 1920, 1080, int(sys.argv[2]), faces)
"""

_STAGE = r"""
import json, resource, sys, time
stage, src, out = sys.argv[1], sys.argv[2], sys.argv[3]
t0, c0 = time.perf_counter(), time.process_time()
if stage == "deface":
    from caltennis_data.privacy import deface_video
    r = deface_video(src, out, num_threads=1)
    info = {"frames": r.n_frames, "masks": r.n_masks}
else:
    from caltennis_data.privacy import verify_anonymization
    r = verify_anonymization(src, out, num_threads=1)
    info = {"passed": r.passed, "faces": r.counts["faces_in_original"], "masks_checked": r.counts["masks_checked"]}
info["seconds"] = time.perf_counter() - t0
info["cpu_seconds"] = time.process_time() - c0
info["peak_rss_gb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / 1e9
print(json.dumps(info))
"""

#: Fields of the verification record that name paths or times (the rest must match exactly).
_RECORD_VARIABLE = ("original", "anonymized", "mask_log", "record_path", "created_utc")


def _run(code: str, tree: Path, *args: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    p = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, env=env, check=False, cwd=str(tree)
    )
    if p.returncode != 0:
        raise RuntimeError(f"{args[0]} in {tree} failed:\n{p.stderr[-3000:]}")
    last = p.stdout.strip().splitlines()[-1] if p.stdout.strip() else "{}"
    return json.loads(last)


def _export(rev: str, dest: Path) -> str:
    """Write the tree of ``rev`` into ``dest``; returns the full commit id."""
    commit = subprocess.run(
        ["git", "rev-parse", rev], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.strip()
    data = subprocess.run(["git", "archive", commit], cwd=ROOT, capture_output=True, check=True).stdout
    with tarfile.open(fileobj=BytesIO(data)) as tar:
        tar.extractall(dest, filter="data")
    return commit


def _record(path: Path) -> dict:
    """The record without paths, times and schema: schema 3 (issue 21) changed the findings'
    shape, so they are compared by code, severity and PTS, and its ``unblurred_faces`` by code,
    frame and box (schema 2 kept those in its findings)."""
    d = json.loads(path.read_text())
    for k in _RECORD_VARIABLE:
        d.pop(k, None)
    for k in ("seconds", "seconds_detection"):
        d["counts"].pop(k, None)
    old = d.pop("schema_version") == 2
    found = d.pop("findings")
    d["findings"] = [(f["code"], f["severity"], f.get("pts" if old else "start_s")) for f in found]
    faces = [f for f in found if f.get("box") is not None] if old else d.pop("unblurred_faces", [])
    d["faces"] = [(f["code"], f["frame"], f["box"]) for f in faces]
    return d


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=61, help="clip length in frames (default 61)")
    ap.add_argument("--base", default="9996058", help="baseline commit (default 9996058, before issue 18)")
    ap.add_argument("--out", default=None, help="markdown file to write")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        base_tree = tmp / "base"
        base_tree.mkdir()
        commit = _export(args.base, base_tree)
        src = tmp / "clip.mov"
        _run(_MAKE, ROOT, str(src), str(args.frames))
        res, loads = {}, {}
        for name, tree in (("old", base_tree), ("new", ROOT)):
            out = tmp / name / "anon.mov"
            out.parent.mkdir()
            for stage in ("deface", "verify"):
                loads[name, stage] = os.getloadavg()[0]
                res[name, stage] = _run(_STAGE, tree, stage, str(src), str(out))
        same = {
            "video": (tmp / "old/anon.mov").read_bytes() == (tmp / "new/anon.mov").read_bytes(),
            "mask log": (tmp / "old/anon.masks.jsonl").read_bytes() == (tmp / "new/anon.masks.jsonl").read_bytes(),
            "verification record": _record(tmp / "old/anon.verify.json") == _record(tmp / "new/anon.verify.json"),
        }
    from caltennis_data.privacy import DEFACE_TASK_MEMORY_BYTES, VERIFY_TASK_MEMORY_BYTES

    bound = {"deface": DEFACE_TASK_MEMORY_BYTES / 1e9, "verify": VERIFY_TASK_MEMORY_BYTES / 1e9}
    lines = [
        f"# Memory of one deface / verify task at 1080p (base commit {commit[:10]} vs this tree)",
        "",
        f"`python benchmarks/bench_deface_memory.py --frames {args.frames}` on {platform.platform()}, "
        f"os.cpu_count()={os.cpu_count()}, Python {platform.python_version()}. One synthetic 1920x1080 @ 60 fps clip "
        f"({args.frames} frames, three faces of 14-40 px on moving players), each stage in a fresh process with one "
        f"inference thread. Baseline: the base commit `{commit[:10]}` exported with `git archive` and run from there; "
        "target: this tree; same run, same clip.",
        "",
        "| stage | code | peak RSS (GB) | wall (s) | CPU (s) | 1-min load before | notes |",
        "|---|---|---|---|---|---|---|",
    ]
    for stage in ("deface", "verify"):
        for name in ("old", "new"):
            r = res[name, stage]
            note = f"{r['masks']} masks" if stage == "deface" else f"passed {r['passed']}, {r['faces']} faces"
            rss = f"**{r['peak_rss_gb']:.2f}**" if name == "new" else f"{r['peak_rss_gb']:.2f}"
            lines.append(
                f"| {stage} | {'base commit' if name == 'old' else 'this tree'} | {rss} | {r['seconds']:.1f} | "
                f"{r['cpu_seconds']:.1f} | {loads[name, stage]:.1f} | {note} |"
            )
    lines += [
        "",
        "Outputs of the two codes on the same clip: "
        + ", ".join(f"{k} {'byte-identical' if v else 'DIFFERENT'}" for k, v in same.items())
        + " (the record without its paths, creation time and timings; findings by content).",
    ]
    for stage in ("deface", "verify"):
        new, old = res["new", stage], res["old", stage]
        ok = new["peak_rss_gb"] <= bound[stage]
        lines.append(
            f"- **{stage}: {new['peak_rss_gb']:.2f} GB** (base commit {old['peak_rss_gb']:.2f} GB; declared bound "
            f"{bound[stage]:.2f} GB, target <= 2 GB): {'met' if ok else 'NOT met'}; CPU time new / old "
            f"{new['cpu_seconds'] / old['cpu_seconds']:.2f}x."
        )
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        Path(args.out).write_text(text)
    return 0 if all(same.values()) and all(res["new", s]["peak_rss_gb"] <= bound[s] for s in bound) else 1


if __name__ == "__main__":
    sys.exit(main())
