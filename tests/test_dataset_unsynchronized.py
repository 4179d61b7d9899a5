"""A camera that `caltennis sync` could not place in time is packed, but never used as synchronized."""

import json
import math

import numpy as np
import pytest

from caltennis_data.dataset import DatasetRoot, pack_recording
from caltennis_data.dataset.sampling import clip_starts


def test_clip_starts_ignore_views_without_a_clock_offset():
    spans = [(0.0, 10.0), (float("nan"), float("nan"))]
    starts = clip_starts(spans, duration_s=2.0, stride_s=2.0, min_views=1)
    np.testing.assert_allclose(starts, [0, 2, 4, 6, 8])
    assert clip_starts(spans, duration_s=2.0, stride_s=2.0, min_views=2).size == 0
    assert clip_starts([(float("nan"), float("nan"))], 2.0, 2.0, 1).size == 0


def test_pack_keeps_an_unsynchronized_camera_out_of_the_clips(two_cam_recording, tmp_path, caplog):
    rec, truth = two_cam_recording
    cams = {p.stem: json.loads(p.read_text()) for p in sorted((truth / "cameras").glob("*.json"))}
    ref, other = sorted(cams)
    sync = {"type": "caltennis.sync", "schema_version": 1, "reference": ref, "pairs": [],
            "cameras": {ref: {"offset_s": 0.0, "drift_ppm": 0.0, "confidence": 1.0, "method": "audio",
                              "synchronized": True},
                        other: {"offset_s": None, "drift_ppm": 0.0, "confidence": 0.0, "method": "audio",
                                "synchronized": False, "reason": "no ball hit matched"}}}
    (tmp_path / "sync.json").write_text(json.dumps(sync))
    with pytest.warns(UserWarning):
        pack_recording(rec, tmp_path / "root", calib_dir=truth / "cameras", sync_file=tmp_path / "sync.json",
                       allow_unverified_faces=True, allow_protocol_errors=True, clip_seconds=0.5)
    assert f"camera {other} is NOT synchronized" in caplog.text
    s = next(DatasetRoot(tmp_path / "root").sessions())
    assert math.isnan(s.offset_s(other)) and s.offset_s(ref) == 0.0
    assert s.clips and all(other not in c["camera_ids"] for c in s.clips)
