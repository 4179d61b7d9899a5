"""The demo as a step list: order, dependencies, failure handling, and a real step on a small recording."""

from __future__ import annotations

import json

from caltennis_data.demo import STEPS, DemoRun, DemoStep, Step, probe_step, run_demo
from caltennis_data.testing.videos import make_test_video


def test_steps_need_only_earlier_steps_and_are_numbered_in_order():
    names = [s.name for s in STEPS]
    assert len(set(names)) == len(names)
    for i, step in enumerate(STEPS):
        assert step.title.startswith(f"{i + 1}. "), step.title
        assert set(step.needs) <= set(names[:i]), f"{step.name} needs a later step: {step.needs}"
    assert names[0] == "synth" and dict(zip(names, (s.needs for s in STEPS)))["pack"] == (
        "calibrate",
        "sync",
        "deface",
        "check",
    )


def test_a_failed_step_skips_what_needs_it_and_the_rest_runs(tmp_path):
    ran = []

    def ok(name):
        def fn(run, st):
            ran.append(name)
            st.outputs["file"] = name
            return f"{name} done"

        return fn

    def boom(run, st):
        ran.append("b")
        raise RuntimeError("no court")

    steps = (
        Step("a", "1. a", ok("a")),
        Step("b", "2. b", boom, ("a",)),
        Step("c", "3. c", ok("c"), ("b",)),
        Step("d", "4. d", ok("d"), ("a",)),
    )
    lines = []
    report = run_demo(tmp_path, echo=lines.append, steps=steps)
    assert ran == ["a", "b", "d"]
    assert [(s.name, s.status) for s in report.steps] == [("a", "ok"), ("b", "failed"), ("c", "skipped"), ("d", "ok")]
    assert report.steps[1].detail == "RuntimeError: no court" and report.steps[2].detail == "needs b"
    assert not report.ok
    saved = json.loads((tmp_path / "demo_report.json").read_text())
    assert [s["status"] for s in saved["steps"]] == ["ok", "failed", "skipped", "ok"]
    assert "   -> file: a" in lines and lines[-1].startswith("\ncaltennis demo: 2/4 steps ok")


def test_probe_step_lists_every_camera_of_the_recording(tmp_path):
    run = DemoRun(tmp_path)
    run.rec.mkdir()
    for cam, n in (("W_01", 12), ("E_01", 20)):
        make_test_video(run.rec / f"{cam}.mov", n_frames=n)
    text = probe_step(run, DemoStep("probe"))
    rows = {line.split()[0]: line.split() for line in text.splitlines()[1:]}
    assert set(rows) == {"W_01", "E_01"}
    assert rows["W_01"][4] == "12" and rows["E_01"][4] == "20" and rows["W_01"][2] == "128x96"


def test_proxies_step_builds_a_proxy_of_every_video_and_loads_from_it(tmp_path):
    import warnings

    from caltennis_data.dataset.pack import pack_recording
    from caltennis_data.dataset.reader import DatasetRoot
    from caltennis_data.demo import proxies_step
    from caltennis_data.testing.dataset import make_recording

    run = DemoRun(tmp_path)
    truth = make_recording(tmp_path / "rec", cameras=("W_01", "W_02"), n_frames=32, anonymized=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pack_recording(truth.recording, run.dataset, allow_protocol_errors=True, allow_unverified_faces=True)
    st = DemoStep("proxies")
    text = proxies_step(run, st, size=(64, 48))
    s = DatasetRoot(run.dataset).session(truth.session_id)
    assert all(s.proxy_path(cam, (64, 48)).is_file() for cam in ("W_01", "W_02"))
    assert "2 written" in text and "from the proxies (2 of 2 views)" in text and "same frames and K: True" in text
    assert st.outputs["proxies"] == str(run.dataset / "sessions")
