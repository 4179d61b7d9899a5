"""benchmarks/build_real_set.py: a real set rebuilt from a recipe and a git mirror (a tiny self-made one here)."""

import importlib.util
import json
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "build_real_set.py"
_spec = importlib.util.spec_from_file_location("build_real_set", SCRIPT)
brs = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(brs)

REPO = "someone/courts"


def _git(cwd, *args):
    return subprocess.run(
        ["git", "-c", "user.name=t", "-c", "user.email=t@example.org", *args],
        cwd=cwd,
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()


@pytest.fixture()
def mirror(tmp_path):
    """A bare mirror at ROOT/someone+courts/repo with two 40x30 PNGs in one commit."""
    rng = np.random.default_rng(0)
    pics = {name: rng.integers(0, 255, (30, 40, 3), dtype=np.uint8) for name in ("a.png", "b.png")}
    src = tmp_path / "src"
    (src / "img").mkdir(parents=True)
    for name, img in pics.items():
        cv2.imwrite(str(src / "img" / name), img)
    _git(src, "init", "-q")
    _git(src, "add", ".")
    _git(src, "commit", "-q", "-m", "pictures")
    root = tmp_path / "mirrors"
    _git(tmp_path, "clone", "-q", "--bare", str(src), str(root / "someone+courts" / "repo"))
    return root, _git(src, "rev-parse", "HEAD"), pics, src


def _recipe(tmp_path, commit, **source):
    item = {
        "id": "x_a",
        "source": {"repo": REPO, "commit": commit, "path": "img/a.png", **source},
        "width": 40,
        "height": 30,
        "view": "made up",
        "view_type": "broadcast",
        "keypoints_px": {"near_t": [20.5, 15.25]},
        "line_segments_px": {"near_service_line": [[1, 15], [39, 15]]},
        "reference_camera": {"focal_px": 50.0, "f35_mm": 43.3, "centre_m": [0, -20, 8], "rms_px": 0.1, "note": "n"},
    }
    path = tmp_path / "recipe.json"
    path.write_text(json.dumps({"name": "t", "keypoint_names": "court-model names", "items": [item]}))
    return path


def test_manifest_in_the_dev_schema_and_the_picture_byte_for_byte(tmp_path, mirror):
    root, commit, _, src = mirror
    out = tmp_path / "set"
    manifest = brs.build(_recipe(tmp_path, commit), root, out)
    written = json.loads((out / "manifest.json").read_text())
    assert written == manifest and written["type"] == "real_court_set"
    (item,) = written["items"]
    assert tuple(item) == brs.MANIFEST_KEYS
    assert item["image"] == "images/x_a.png" and item["source_path"] == "img/a.png"
    assert item["source_commit"] == commit and item["keypoints_px"] == {"near_t": [20.5, 15.25]}
    assert (out / "images" / "x_a.png").read_bytes() == (src / "img" / "a.png").read_bytes()
    assert "x_a" in (out / "README.md").read_text()


def test_median_and_crop(tmp_path, mirror):
    root, commit, pics, _ = mirror
    recipe = _recipe(tmp_path, commit, paths=["img/a.png", "img/b.png", "img/a.png"], crop=[5, 2, 30, 20])
    data = json.loads(recipe.read_text())
    data["items"][0].update(width=30, height=20)
    recipe.write_text(json.dumps(data))
    manifest = brs.build(recipe, root, tmp_path / "set")
    got = cv2.imread(str(tmp_path / "set" / "images" / "x_a.png"))
    np.testing.assert_array_equal(got, pics["a.png"][2:22, 5:35])  # the median of a, b, a is a
    assert (
        manifest["items"][0]["source_path"]
        == "img/a.png, img/b.png, img/a.png (median of 3) (crop x, y, w, h = 5, 2, 30, 20)"
    )


def test_clear_errors(tmp_path, mirror):
    root, commit, _, _ = mirror
    with pytest.raises(brs.BuildError, match="fetch github:someone/courts"):
        brs.build(_recipe(tmp_path, commit), tmp_path / "nowhere", tmp_path / "set")
    with pytest.raises(brs.BuildError, match=r"someone/courts @ 0{40}: img/a\.png: commit not in the mirror"):
        brs.build(_recipe(tmp_path, "0" * 40), root, tmp_path / "set")
    with pytest.raises(brs.BuildError, match=r"img/c\.png: no such file"):
        brs.build(_recipe(tmp_path, commit, path="img/c.png"), root, tmp_path / "set")
    with pytest.raises(brs.BuildError, match="not the recipe's"):
        brs.build(_recipe(tmp_path, commit, blob="1" * 40), root, tmp_path / "set")
    with pytest.raises(brs.BuildError, match="inside the repository"):
        brs.build(_recipe(tmp_path, commit), root, SCRIPT.parent / "some_set")
    assert not (SCRIPT.parent / "some_set").exists() and not (tmp_path / "set").exists()
    assert (
        brs.main(
            ["--recipe", str(_recipe(tmp_path, commit)), "--mirror-root", str(tmp_path), "--out", str(tmp_path / "o")]
        )
        == 2
    )


def test_a_mirror_whose_git_directory_is_repo_dot_git(tmp_path, mirror):
    """fetch writes some snapshots as a non-bare clone: ROOT/<owner>+<name>/repo/.git."""
    _, commit, _, src = mirror
    root = tmp_path / "mirrors2"
    _git(tmp_path, "clone", "-q", str(src), str(root / "someone+courts" / "repo"))
    assert brs.mirror_git_dir(root, REPO) == root / "someone+courts" / "repo" / ".git"
    out = tmp_path / "set"
    brs.build(_recipe(tmp_path, commit), root, out)
    assert (out / "images" / "x_a.png").read_bytes() == (src / "img" / "a.png").read_bytes()
