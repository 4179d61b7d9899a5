"""Rebuild a real court set (pictures and ``manifest.json``) from a recipe and git mirrors of its sources.

A recipe (``benchmarks/real_sets/*.json``) holds no pixels: per picture, where it comes from
(``source``: ``repo``, ``commit``, ``path`` or, for a per-pixel median, ``paths``, the git
``blob`` id to check it by, an optional ``crop`` ``[x, y, width, height]``) and our own marks
(``keypoints_px``, ``line_segments_px``, ``reference_camera``) with the view description. The
pictures are third-party and unlicensed, so the folder is built **outside** the repository:
``bench_calibration_real.py --set DIR`` then runs on it unchanged.

Each source is read from a git mirror of its repository, ``MIRROR_ROOT/<owner>+<name>/repo``
(the layout the ``fetch`` tool writes, ``fetch github:<owner>/<name>``; for some repositories it
writes a non-bare clone, whose git directory is ``repo/.git``) or ``MIRROR_ROOT/<owner>+<name>``,
with ``git --git-dir ... show``-style reads (``git cat-file``).
A picture without a crop or median step is written byte for byte; every file is written
atomically. A missing mirror, commit or file stops the build with a message naming the
repository, commit and path and the ``fetch`` call to make.

Usage::

    python benchmarks/build_real_set.py --recipe benchmarks/real_sets/heldout.json \\
        --mirror-root /work/.mirror --out ../heldout_courts [--only ID,ID]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[1]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: The dev set's item keys, in its order (README of the set).
MANIFEST_KEYS = (
    "id",
    "image",
    "source_repo",
    "source_path",
    "source_commit",
    "width",
    "height",
    "view",
    "view_type",
    "keypoints_px",
    "line_segments_px",
    "reference_camera",
)


class BuildError(Exception):
    """The set cannot be built as the recipe says (missing mirror, commit, file; wrong size)."""


def fetch_hint(repo: str) -> str:
    return f"get it with the fetch tool: fetch github:{repo}"


def mirror_git_dir(mirror_root: Path, repo: str) -> Path:
    """The git directory of ``repo``'s mirror under ``mirror_root``."""
    base = Path(mirror_root) / repo.replace("/", "+")
    for cand in (base / "repo", base / "repo" / ".git", base):
        if (cand / "objects").is_dir() and (cand / "HEAD").is_file():
            return cand
    raise BuildError(f"no git mirror of {repo} at {base}/repo (or {base}); {fetch_hint(repo)}")


def _git(git_dir: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["git", f"--git-dir={git_dir}", *args], capture_output=True)


def read_source_file(git_dir: Path, repo: str, commit: str, path: str, blob: str | None = None) -> bytes:
    """The bytes of ``path`` at ``commit`` in the mirror (``git show commit:path``), checked against ``blob``."""
    where = f"{repo} @ {commit}: {path}"
    if _git(git_dir, "cat-file", "-e", f"{commit}^{{commit}}").returncode != 0:
        raise BuildError(
            f"{where}: commit not in the mirror {git_dir}; {fetch_hint(repo)} (a newer snapshot), or use the "
            f"nearest commit that has the file (git --git-dir={git_dir} log --all -- {path}) and record it in the recipe"
        )
    rev = _git(git_dir, "rev-parse", "--verify", "--quiet", f"{commit}:{path}")
    if rev.returncode != 0:
        raise BuildError(
            f"{where}: no such file at that commit in {git_dir} "
            f"(git --git-dir={git_dir} log --all -- {path} lists the commits that have it)"
        )
    found = rev.stdout.decode().strip()
    if blob and found != blob:
        raise BuildError(f"{where}: blob {found} is not the recipe's {blob}; the recipe or the mirror is wrong")
    data = _git(git_dir, "cat-file", "blob", found)
    if data.returncode != 0 or not data.stdout:
        raise BuildError(
            f"{where}: the mirror lists the file but cannot give its content "
            f"(a snapshot lacks files of 4 MiB and more and Git LFS content); {fetch_hint(repo)}"
        )
    return data.stdout


def _decode(data: bytes, what: str) -> np.ndarray:
    import cv2

    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise BuildError(f"{what}: not a readable image")
    return img


def picture_bytes(source: dict, mirror_root: Path) -> bytes:
    """The PNG bytes of one item: the file as is, or the median of ``paths`` and/or the ``crop`` applied."""
    import cv2

    repo, commit = source["repo"], source["commit"]
    paths = source.get("paths") or [source["path"]]
    blobs = source.get("blobs") or [source.get("blob")] * len(paths)
    git_dir = mirror_git_dir(mirror_root, repo)
    files = [read_source_file(git_dir, repo, commit, p, b) for p, b in zip(paths, blobs)]
    crop = source.get("crop")
    if len(files) == 1 and crop is None and files[0].startswith(PNG_SIGNATURE):
        return files[0]
    imgs = [_decode(f, f"{repo} @ {commit}: {p}") for f, p in zip(files, paths)]
    if len({i.shape for i in imgs}) != 1:
        raise BuildError(f"{repo} @ {commit}: the median's pictures differ in size: {[i.shape for i in imgs]}")
    img = imgs[0] if len(imgs) == 1 else np.median(np.stack(imgs), axis=0).round().astype(np.uint8)
    if crop is not None:
        x, y, w, h = (int(v) for v in crop)
        if x < 0 or y < 0 or x + w > img.shape[1] or y + h > img.shape[0]:
            raise BuildError(f"{repo} @ {commit}: crop {crop} outside the {img.shape[1]}x{img.shape[0]} picture")
        img = img[y : y + h, x : x + w]
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise BuildError(f"{repo} @ {commit}: PNG encoding failed")
    return buf.tobytes()


def source_path_text(source: dict) -> str:
    """The manifest's ``source_path``: the path, or the paths of a median, and the crop."""
    paths = source.get("paths") or [source["path"]]
    text = paths[0] if len(paths) == 1 else ", ".join(paths) + f" (median of {len(paths)})"
    if source.get("crop") is not None:
        text += " (crop x, y, w, h = {})".format(", ".join(str(v) for v in source["crop"]))
    return text


def manifest_item(item: dict) -> dict:
    """One manifest item in the dev set's schema (keys and order), from a recipe item."""
    src = item["source"]
    out = {
        "id": item["id"],
        "image": f"images/{item['id']}.png",
        "source_repo": src["repo"],
        "source_path": source_path_text(src),
        "source_commit": src["commit"],
    }
    for key in MANIFEST_KEYS[5:]:
        if key not in item:
            raise BuildError(f"recipe item {item['id']}: no {key!r}")
        out[key] = item[key]
    return out


def manifest_from_recipe(recipe: dict, only: set[str] | None = None) -> dict:
    """The whole ``manifest.json`` content (``type``, ``keypoint_names``, ``items``)."""
    items = [manifest_item(it) for it in recipe["items"] if not only or it["id"] in only]
    return {"type": "real_court_set", "keypoint_names": recipe["keypoint_names"], "items": items}


def readme_text(recipe: dict, manifest: dict) -> str:
    """A README for the built folder: what it is, the sources, how the marks were made."""
    counts: dict[str, int] = {}
    for it in manifest["items"]:
        counts[it["view_type"]] = counts.get(it["view_type"], 0) + 1
    lines = [
        f"# Real tennis-court pictures with hand-marked keypoints ({recipe.get('name', 'set')})",
        "",
        recipe.get("description", ""),
        "",
        f"{len(manifest['items'])} pictures: " + ", ".join(f"{n} {k}" for k, n in sorted(counts.items())) + ".",
        "",
        recipe.get("licence_note", "Third-party pictures: never copy them into the project repository."),
        "Built by `benchmarks/build_real_set.py` from the recipe; `manifest.json` has the dev set's schema.",
        "",
        "## How the keypoints were made",
        "",
        recipe.get("marking", ""),
        "",
        "## Sources",
        "",
        "| id | view type | repository | commit | path |",
        "|---|---|---|---|---|",
    ]
    for it in manifest["items"]:
        lines.append(
            f"| {it['id']} | {it['view_type']} | {it['source_repo']} | {it['source_commit'][:10]} | {it['source_path']} |"
        )
    lines += ["", "Views:", ""] + [f"- {it['id']}: {it['view']}" for it in manifest["items"]]
    return "\n".join(lines) + "\n"


def check_out_dir(out: Path) -> Path:
    """``out`` resolved; refused when it is inside this repository (the pictures are third-party)."""
    res = Path(out).resolve()
    if res == REPO_ROOT or REPO_ROOT in res.parents:
        raise BuildError(f"--out {out} is inside the repository {REPO_ROOT}: third-party pictures stay outside it")
    return res


def build(recipe_path: Path, mirror_root: Path, out: Path, only: set[str] | None = None) -> dict:
    """Write ``out/images/<id>.png``, ``out/manifest.json`` and ``out/README.md``; return the manifest."""
    from caltennis_data._atomic import write_bytes_atomic, write_text_atomic

    out = check_out_dir(out)
    recipe = json.loads(Path(recipe_path).read_text())
    manifest = manifest_from_recipe(recipe, only)
    if only and len(manifest["items"]) != len(only):
        raise BuildError(f"--only: not in the recipe: {sorted(only - {it['id'] for it in manifest['items']})}")
    by_id = {it["id"]: it for it in recipe["items"]}
    for it in manifest["items"]:
        data = picture_bytes(by_id[it["id"]]["source"], mirror_root)
        h, w = _decode(data, it["id"]).shape[:2]
        if (w, h) != (it["width"], it["height"]):
            raise BuildError(f"{it['id']}: the picture is {w}x{h}, the recipe says {it['width']}x{it['height']}")
        write_bytes_atomic(out / it["image"], data)
        print(f"{it['id']:16s} {w}x{h}  {it['source_repo']} @ {it['source_commit'][:10]}: {it['source_path']}")
    write_text_atomic(out / "manifest.json", json.dumps(manifest, indent=1, ensure_ascii=False) + "\n")
    write_text_atomic(out / "README.md", readme_text(recipe, manifest))
    return manifest


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--recipe", type=Path, required=True, help="benchmarks/real_sets/<name>.json")
    ap.add_argument("--mirror-root", type=Path, required=True, help="folder of git mirrors, <owner>+<name>/repo")
    ap.add_argument("--out", type=Path, required=True, help="folder to build (outside the repository)")
    ap.add_argument("--only", help="comma-separated item ids")
    args = ap.parse_args(argv)
    try:
        manifest = build(args.recipe, args.mirror_root, args.out, set(args.only.split(",")) if args.only else None)
    except BuildError as exc:
        print(f"build_real_set: error: {exc}", file=sys.stderr)
        return 2  # a missing mirror, commit or file, or a recipe that does not match them: missing input
    print(f"{len(manifest['items'])} pictures and manifest.json written to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
