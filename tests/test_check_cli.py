"""caltennis check: exit codes, JSON/text/HTML reports, overrides files, and a crashing check."""

from __future__ import annotations

import json
import re
import shutil
from datetime import timedelta
from pathlib import Path

import pytest

from caltennis_data.checking import check_recording
from caltennis_data.cli.main import main
from caltennis_data.errors import UsageError
from caltennis_data.protocol import checks as checks_pkg
from caltennis_data.protocol.codes import FINDING_CODES, codes_markdown
from caltennis_data.protocol.config import CheckConfig, load_check_config
from caltennis_data.protocol.report import CheckReport
from caltennis_data.testing.protocol import (
    _T0,
    small_protocol,
    write_recording,
    write_small_protocol,
    write_test_video,
    write_tool_outputs,
)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def base(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    rec = write_tool_outputs(write_recording(d / "rec", layout="2"))
    proto = write_small_protocol(d / "small.yaml")
    return rec, proto


@pytest.fixture
def rec(base, tmp_path):
    return shutil.copytree(base[0], tmp_path / "rec"), base[1]


def run(capsys, *argv):
    code = main(["check", *map(str, argv)])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_exit_0_text_summary_ends_with_pass(rec, capsys):
    root, proto = rec
    for mode in (["--quick"], []):
        code, out, _ = run(capsys, root, "--protocol", proto, *mode)
        assert code == 0
        last = out.strip().splitlines()[-1]
        assert re.fullmatch(r"PASS: 0 error\(s\), 0 warning\(s\), \d+ info, 0 ignored", last), last
        assert "\033[" not in out  # not a TTY: no colour


def test_strict_makes_warnings_fail(rec, capsys):
    root, proto = rec
    shutil.rmtree(root / "calib")
    code, out, _ = run(capsys, root, "--protocol", proto, "--quick")
    assert code == 0 and "[WARNING] CALIB_MISSING (2)" in out and "calibration:" in out
    code, out, _ = run(capsys, root, "--protocol", proto, "--quick", "--strict")
    assert code == 1 and out.strip().splitlines()[-1].startswith("FAIL: 0 error(s), 2 warning(s)")


def test_exit_1_json_report_schema(rec, capsys, tmp_path):
    root, proto = rec
    write_test_video(root / "X2.mov", audio=False, start=_T0 + timedelta(seconds=1))
    code, out, _ = run(capsys, root, "--protocol", proto, "--format", "json", "-o", tmp_path / "check.json")
    assert code == 1
    doc = json.loads(out)
    assert doc == json.loads((tmp_path / "check.json").read_text())
    assert {"valid", "tool_version", "protocol_version", "cameras", "findings", "complete", "counts"} <= set(doc)
    assert doc["valid"] is False and doc["complete"] is True and doc["exit_code"] == 1
    assert doc["protocol_version"] == "1.0+small" and doc["layout"] == "2"
    assert set(doc["cameras"]) == {"X1", "X2"} and doc["cameras"]["X2"]["has_audio"] is False
    (f,) = [f for f in doc["findings"] if f["code"] == "AUDIO_MISSING"]
    assert f["severity"] == "error" and f["camera"] == "X2" and f["file"] == "X2.mov"
    assert f["message"] and f["suggestion"] == FINDING_CODES["AUDIO_MISSING"].suggestion
    assert doc["counts"]["error"] == sum(x["severity"] == "error" for x in doc["findings"]) == 1
    code2, out2, _ = run(capsys, root, "--protocol", proto, "--json")
    assert code2 == 1 and json.loads(out2)["counts"] == doc["counts"]
    # round trip
    again = CheckReport.from_dict(doc)
    assert again.exit_code == 1 and again.codes("error") == ["AUDIO_MISSING"]


def test_for_packing_and_colour(rec, capsys):
    root, proto = rec
    shutil.rmtree(root / "anonymized")
    code, out, _ = run(capsys, root, "--protocol", proto, "--quick")
    assert code == 0 and "[WARNING] PRIVACY_NOT_VERIFIED (2)" in out
    code, out, _ = run(capsys, root, "--protocol", proto, "--quick", "--for-packing")
    assert code == 1 and "[ERROR] PRIVACY_NOT_VERIFIED (2)" in out
    r = check_recording(root, protocol=small_protocol(), quick=True, for_packing=True)
    coloured = r.to_text(color=True)
    assert "\033[31m[ERROR]\033[0m" in coloured and "\033[1;31mFAIL\033[0m" in coloured


def test_usage_errors_exit_2(rec, capsys, tmp_path):
    root, proto = rec
    assert run(capsys, tmp_path / "nope")[0] == 2
    assert run(capsys, root / "X1.mov")[0] == 2  # a file, not a folder
    bad = tmp_path / "bad.yaml"
    bad.write_text("ignore:\n  - {code: NOT_A_CODE}\n")
    code, _, err = run(capsys, root, "--config", bad)
    assert code == 2 and "NOT_A_CODE" in err
    bad.write_text("ignore: [\n")
    assert run(capsys, root, "--config", bad)[0] == 2
    assert run(capsys, root, "--config", tmp_path / "missing.yaml")[0] == 2
    assert run(capsys, root, "--protocol", tmp_path / "missing.yaml")[0] == 2
    assert main(["check", str(root), "--format", "xml"]) == 2  # argparse's own usage error, returned


def test_overrides_ignore_and_reclassify(rec, tmp_path):
    root, _ = rec
    shutil.rmtree(root / "calib")  # CALIB_MISSING warnings to reclassify
    write_test_video(root / "X2.mov", audio=False, start=_T0 + timedelta(seconds=1))
    cfg_path = tmp_path / "overrides.yaml"
    cfg_path.write_text("ignore:\n  - {code: AUDIO_MISSING, location: 'X2.*'}\nerror:\n  - {code: 'CALIB_*'}\n")
    r = check_recording(root, config=cfg_path, protocol=small_protocol(), quick=True)
    (audio,) = [f for f in r.findings if f.code == "AUDIO_MISSING"]
    assert audio.severity == "ignore" and audio.default_severity == "error"
    assert {f.severity for f in r.findings if f.code == "CALIB_MISSING"} == {"error"}
    assert r.codes("error") == ["CALIB_MISSING"] and r.counts["ignore"] == 1
    assert any(f["severity"] == "ignore" for f in r.to_dict()["findings"])  # still in the JSON
    # a location glob that does not match leaves the finding alone
    cfg = CheckConfig.from_dict({"ignore": [{"code": "AUDIO_MISSING", "location": "X1*"}]})
    r2 = check_recording(root, config=cfg, protocol=small_protocol(), quick=True)
    assert [f.severity for f in r2.findings if f.code == "AUDIO_MISSING"] == ["error"]


def test_config_validation():
    assert load_check_config(None).rules == ()
    with pytest.raises(UsageError, match="unknown keys"):
        CheckConfig.from_dict({"ignores": []})
    with pytest.raises(UsageError, match="needs a 'code'"):
        CheckConfig.from_dict({"warning": [{"location": "X1"}]})
    with pytest.raises(UsageError, match="unknown finding code"):
        CheckConfig.from_dict({"warning": ["NOPE_*"]})


def test_a_crashing_check_exits_3_and_is_not_valid(rec, capsys, monkeypatch):
    root, proto = rec

    def boom(ctx):
        yield from ()
        raise RuntimeError("simulated bug")

    registry = list(checks_pkg._REGISTRY)
    crashing = checks_pkg.RegisteredCheck("sync", "sync.boom", boom)
    monkeypatch.setattr(checks_pkg, "_REGISTRY", registry + [crashing])
    ignore_all = CheckConfig.from_dict({"ignore": [{"code": "CHECK_*"}]})
    r = check_recording(root, protocol=small_protocol(), quick=True, config=ignore_all)
    assert not r.complete and not r.valid and r.exit_code == 3
    (f,) = [f for f in r.findings if f.code == "CHECK_CRASHED"]
    assert f.severity == "error" and "simulated bug" in f.message  # overrides cannot hide it
    code, out, _ = run(capsys, root, "--protocol", proto, "--quick")
    assert code == 3 and out.strip().splitlines()[-1].startswith("INCOMPLETE")


def test_html_report(rec, capsys, tmp_path):
    root, proto = rec
    (root / "sync.json").unlink()
    code, _, _ = run(capsys, root, "--protocol", proto, "--quick", "--html", tmp_path / "r.html")
    page = (tmp_path / "r.html").read_text()
    assert code == 0 and "PASS" in page
    assert page.count("<img src='data:image/png;base64,") == 3  # 2 thumbnails + the placement diagram
    assert "SYNC_MISSING" in page and "X2" in page
    shutil.copy(ROOT / "docs" / "formats.md", root / "sync.json")  # not JSON: an error
    code, _, _ = run(capsys, root, "--protocol", proto, "--html", tmp_path / "f.html")
    full = (tmp_path / "f.html").read_text()  # thumbnails sampled by the decode pass instead
    assert code == 1 and "FAIL" in full and "SYNC_INVALID" in full
    assert full.count("<img src='data:image/png;base64,") == 3


def test_code_table_is_documented_and_well_formed():
    doc = (ROOT / "docs" / "checker.md").read_text()
    assert codes_markdown() in doc, "docs/checker.md is stale: python -m caltennis_data.protocol.codes"
    for code, row in FINDING_CODES.items():
        assert re.fullmatch(r"[A-Z][A-Z0-9]*(_[A-Z0-9]+)*", code)
        assert row.reason.endswith(".") and row.suggestion
    # every code a check module emits is in the table (and every table code is emitted somewhere)
    src = "".join(p.read_text() for p in (ROOT / "caltennis_data" / "protocol").rglob("*.py") if p.name != "codes.py")
    src += (ROOT / "caltennis_data" / "privacy" / "verify.py").read_text()  # the verification's findings
    emitted = set(re.findall(r'"([A-Z][A-Z0-9_]+)"', src)) & set(FINDING_CODES)
    assert emitted == set(FINDING_CODES)


def test_guide_layout_section_and_diagrams_follow_protocol_yaml():
    from caltennis_data.protocol.diagrams import GUIDE_BEGIN, GUIDE_END, layouts_markdown
    from caltennis_data.protocol.spec import load_protocol

    guide = (ROOT / "protocol" / "GUIDE.md").read_text()
    section = guide.split(GUIDE_BEGIN, 1)[1].split(GUIDE_END, 1)[0]
    assert section == "\n" + layouts_markdown(load_protocol()), "re-run python protocol/render_diagrams.py"
    for name in load_protocol().layouts:
        png = ROOT / "protocol" / "diagrams" / f"layout_{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
