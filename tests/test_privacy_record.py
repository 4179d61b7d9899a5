"""The verification record (``<anonymized stem>.verify.json``): schema 3 and the schema 2 it replaced.

Schema 3 stores the checker's findings (:class:`caltennis_data.protocol.findings.Finding`) and
the unblurred faces that locate them; schema 2 stored the verification's own finding shape. Both
bind the same files and settings, so :func:`record_problems` (the gate, ``push`` and the checker)
must refuse exactly the same things in both; schema 3 findings must be the code table's.
"""

from __future__ import annotations

import copy

import pytest

from caltennis_data.errors import FormatError
from caltennis_data.privacy.proof import (
    READABLE_SCHEMA_VERSIONS,
    RECORD_SCHEMA_VERSION,
    VERIFY_RECORD_TYPE,
    record_problems,
    searched_frames,
    verification_minimum,
)
from caltennis_data.privacy.verify import UnblurredFace, VerifyResult
from caltennis_data.protocol.findings import make_finding

ORIG, ANON, LOG = "a" * 64, "b" * 64, "c" * 64
N_FRAMES = 240


def _record(schema: int) -> dict:
    m = verification_minimum()
    rec = {
        "type": VERIFY_RECORD_TYPE,
        "schema_version": schema,
        "passed": True,
        "original": "/r/W_01.mov",
        "anonymized": "/r/anonymized/W_01.mov",
        "mask_log": "/r/anonymized/W_01.masks.jsonl",
        "original_sha256": ORIG,
        "anonymized_sha256": ANON,
        "mask_log_sha256": LOG,
        "camera_id": "W_01",
        "tool_version": "0",
        "settings": {
            "threshold": m.max_threshold,
            "scale": m.min_scale,
            "frame_step": m.max_frame_step,
            "cover_fraction": m.min_cover_fraction,
            "model_sha256": m.model_sha256,
        },
        "counts": {"frames": N_FRAMES, "frames_checked_for_faces": searched_frames(m.max_frame_step, N_FRAMES)},
        "findings": [],
    }
    if schema == 3:
        rec["unblurred_faces"] = []
    return rec


def _problems(rec: dict) -> list[str]:
    return record_problems(rec, video_sha256=ANON, camera_id="W_01", original_sha256=ORIG, mask_log_sha256=LOG)


def _error(schema: int) -> dict:
    """An unmasked face as each schema writes it."""
    if schema == 2:
        return {"code": "FACES_UNMASKED", "severity": "error", "message": "face", "frame": 31, "pts": 0.5,
                "box": [1.0, 2.0, 3.0, 4.0], "value": 0.9, "thumbnail": None}  # fmt: skip
    return make_finding("FACES_UNMASKED", "face", camera="W_01", start_s=0.5, end_s=0.5).to_dict()


def test_versions():
    assert RECORD_SCHEMA_VERSION == 3 and READABLE_SCHEMA_VERSIONS == (2, 3)


EDITS = {
    "genuine": lambda r, s: None,
    "other camera": lambda r, s: r.update(camera_id="W_02"),
    "other file": lambda r, s: r.update(anonymized_sha256="d" * 64),
    "other original": lambda r, s: r.update(original_sha256="e" * 64),
    "mask log changed": lambda r, s: r.update(mask_log_sha256="f" * 64),
    "weak settings": lambda r, s: r["settings"].update(threshold=0.5),
    "too few frames searched": lambda r, s: r["counts"].update(frames_checked_for_faces=1),
    "failed": lambda r, s: r.update(passed=False, findings=[_error(s)]),
    "passed with an error": lambda r, s: r.update(findings=[_error(s)]),
    "no findings": lambda r, s: r.pop("findings"),
    "no camera": lambda r, s: r.pop("camera_id"),
}


@pytest.mark.parametrize("edit", list(EDITS))
def test_schema_2_and_3_records_are_refused_for_the_same_reasons(edit):
    got = {}
    for schema in (2, 3):
        rec = _record(schema)
        EDITS[edit](rec, schema)
        got[schema] = _problems(rec)
    assert got[2] == got[3]
    assert (got[3] == []) == (edit == "genuine"), got[3]


@pytest.mark.parametrize("schema", [1, 4, None, "3"])
def test_other_schema_versions_are_refused(schema):
    rec = _record(3)
    rec["schema_version"] = schema
    (p,) = _problems(rec)
    assert "schema_version" in p and "re-run the verification" in p


def test_schema_3_findings_must_be_the_code_tables():
    for bad in (
        {**_error(3), "severity": "warning"},  # an error downgraded by hand
        {**_error(3), "code": "NO_SUCH_CODE"},
        {"severity": "error"},
        "FACES_UNMASKED",
    ):
        rec = _record(3)
        rec["findings"] = [bad]
        (p,) = _problems(rec)
        assert "malformed findings" in p, p
    rec = _record(3)
    del rec["unblurred_faces"]
    assert "malformed findings" in _problems(rec)[0]
    # a genuine warning is fine in a passing record
    rec = _record(3)
    rec["findings"] = [make_finding("PSNR_LOW", "frame 3: 39 dB", camera="W_01").to_dict()]
    assert _problems(rec) == []


def test_verify_result_round_trip_and_schema_2_conversion():
    face = UnblurredFace("FACES_UNMASKED", 31, 0.5, (1.0, 2.0, 3.0, 4.0), 0.9, "t.png")
    rec = _record(3)
    rec.update(findings=[_error(3)], unblurred_faces=[face.to_dict()], passed=False)
    r = VerifyResult.from_dict(rec)
    assert r.unblurred_faces == [face] and [f.code for f in r.errors] == ["FACES_UNMASKED"]
    assert r.to_dict()["findings"] == rec["findings"] and r.to_dict()["schema_version"] == 3
    old = _record(2)
    frames = {"code": "FRAMES_MISMATCH", "severity": "error", "message": "17 frames, original has 18"}
    old.update(findings=[_error(2), frames], passed=False)
    r2 = VerifyResult.from_dict(copy.deepcopy(old))
    assert [(f.code, f.severity, f.start_s, f.camera) for f in r2.findings] == [
        ("FACES_UNMASKED", "error", 0.5, "W_01"),
        ("FRAMES_MISMATCH", "error", None, "W_01"),
    ]
    assert r2.unblurred_faces == [UnblurredFace("FACES_UNMASKED", 31, 0.5, (1.0, 2.0, 3.0, 4.0), 0.9, None)]
    for schema in (1, 4):
        old["schema_version"] = schema
        with pytest.raises(FormatError, match="re-run `caltennis deface --verify`"):
            VerifyResult.from_dict(old)


def test_file_level_findings_name_what_differs():
    from types import SimpleNamespace

    import numpy as np

    from caltennis_data.privacy.verify import _file_findings

    plan = SimpleNamespace(finding=lambda code, message, **kw: make_finding(code, message, camera="W_01", **kw))
    pts = np.arange(5) / 60.0

    def probe(**kw):
        return SimpleNamespace(**{"width": 320, "height": 180, "frame_count": 5, "pts_s": pts, "rotation": 0, **kw})

    a = probe()
    assert _file_findings(plan, a, probe(), 1.0, 1.0) == []
    shifted = pts.copy()
    shifted[3] += 0.001
    got = _file_findings(plan, a, probe(width=318, pts_s=shifted, rotation=90), None, 1.0)
    assert [(f.code, f.severity, f.measured, f.expected, f.start_s) for f in got] == [
        ("FRAMES_MISMATCH", "error", [318, 180], [320, 180], None),
        ("FRAMES_MISMATCH", "error", float(shifted[3]), float(pts[3]), float(pts[3])),
        ("FRAMES_MISMATCH", "error", 90, 0, None),
        ("AUDIO_MISMATCH", "error", 1.0, None, None),
    ]
    (f,) = _file_findings(plan, a, probe(frame_count=4), 1.0, 1.0)  # a frame count mismatch hides the PTS one
    assert (f.measured, f.expected, f.camera) == (4, 5, "W_01")


def test_a_malformed_record_is_a_format_error_saying_to_re_run():
    rec = _record(2)
    rec["findings"] = [{"code": "NO_SUCH_CODE", "severity": "error", "message": "x"}]
    with pytest.raises(FormatError, match="malformed verification record.*re-run"):
        VerifyResult.from_dict(rec)
    rec = _record(3)
    rec["unblurred_faces"] = [{"code": "FACES_UNMASKED"}]
    with pytest.raises(FormatError, match="malformed verification record.*re-run"):
        VerifyResult.from_dict(rec)
