"""Loading a CalTennis dataset root with Hugging Face ``datasets`` (no loading script).

    python examples/load_with_datasets.py DATASET_ROOT

Shows the three configs, a filter on the clips table, streaming, and how to hand the filtered
clips to the torch loader.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import datasets

import caltennis_data


def main() -> None:
    tmp = tempfile.TemporaryDirectory()
    if len(sys.argv) > 1:
        root = Path(sys.argv[1])
    else:
        from train_loop import demo_root  # the same tiny synthetic session

        root = demo_root(Path(tmp.name))
    sessions = datasets.load_dataset(str(root), "sessions", split="train")
    videos = datasets.load_dataset(str(root), "videos", split="train")
    clips = caltennis_data.load_dataset(root, "clips", split="train")   # same rows, checks the format version
    print(sessions)
    print(videos.select_columns(["session_id", "camera_id", "fps", "num_frames", "offset_s"]).to_pandas())
    four_view = clips.filter(lambda c: c["num_cameras"] >= 3)
    print(f"{len(four_view)} of {len(clips)} clips are seen by >= 3 cameras")
    stream = caltennis_data.load_dataset(root, "clips", split="train", streaming=True)
    print("first streamed clip:", next(iter(stream))["clip_id"])
    ds = caltennis_data.MultiViewClipDataset(root, clip_seconds=2.0, target_fps=15.0, clips=four_view)
    item = ds[0]
    print("frames", tuple(item["frames"].shape), "valid", item["valid"].float().mean().item())


if __name__ == "__main__":
    main()
