"""``caltennis deface --crf``: every value the option accepts reaches the encoder, 0 (lossless) too."""

from __future__ import annotations

import json

import av
import pytest

from caltennis_data.cli.main import main
from caltennis_data.testing.videos import make_test_video


def _rate_control(path) -> str:
    """x264's rate control as its settings string (SEI ``x264 - core ...``) records it: ``crf=N``
    or, for lossless (CRF 0), ``qp=0``."""
    with av.open(str(path)) as c:
        for packet in c.demux(c.streams.video[0]):
            raw = bytes(packet)
            at = raw.find(b"x264 - core")
            if at >= 0:
                settings = raw[at:].split(b"\x00")[0].decode("ascii", "replace").split()
                rc = dict(s.split("=", 1) for s in settings if "=" in s)
                return f"qp={rc['qp']}" if rc["rc"] == "cqp" else f"crf={float(rc['crf']):g}"
    raise AssertionError(f"no x264 settings in {path}")


@pytest.mark.parametrize("crf, encoded", [(0, "qp=0"), (23, "crf=23")])
def test_the_given_crf_is_the_encoded_crf(tmp_path, capsys, crf, encoded):
    src = tmp_path / "X1.mov"
    make_test_video(src, n_frames=6)
    out = tmp_path / "anon" / "X1.mov"
    out.parent.mkdir()
    assert main(["deface", str(src), str(out), "--crf", str(crf), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)[0]["output"] == str(out)
    assert _rate_control(out) == encoded
