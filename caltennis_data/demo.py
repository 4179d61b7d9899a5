"""``caltennis demo``: the whole chain on a built-in synthetic session.

Generate a synthetic recording (with its separate truth sidecar), probe it, calibrate the
cameras from the court, synchronize them from the audio, blur and verify every face, check the
recording against the capture protocol, pack it into a dataset root, load synchronized clips,
score two synthetic "models" with the paper's metrics, compute the dataset statistics and
the failure analysis, and write the session viewer (a browser page). Each step is a library
call; the demo only strings them together and prints what came out, next to the truth where
the synthetic session gives one (the truth is read here for display only, never by the tools).

Everything is left in ``out_dir``: ``recording/``, ``truth/``, ``predictions/<model>/``,
``dataset/``, ``eval/``, ``stats/``, ``analysis/``, ``viewer/`` and the pictures.
"""

from __future__ import annotations

import json
import logging
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from caltennis_data.recording import (
    ANONYMIZED_DIR,
    CALIB_DIR,
    SESSION_NOTES,
    SYNC_FILE,
    open_recording,
    read_session_notes,
)
from caltennis_data.units import Pathlike

__all__ = ["run_demo", "DemoReport", "DemoRun", "DemoStep", "Step", "STEPS", "run_step", "DEMO_MODELS"]

#: The two synthetic "models" the demo scores: name -> synthetic prediction profile.
DEMO_MODELS = {"SynthHMR-A": "realistic", "SynthHMR-B": "depth_heavy"}


@dataclass
class DemoStep:
    name: str
    status: str = "pending"  # ok | failed | skipped
    seconds: float = 0.0
    detail: str = ""
    outputs: dict[str, str] = field(default_factory=dict)


@dataclass
class DemoReport:
    out_dir: Path
    steps: list[DemoStep] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(s.status == "ok" for s in self.steps)

    def to_dict(self) -> dict[str, Any]:
        return {
            "out_dir": str(self.out_dir),
            "ok": self.ok,
            "steps": [
                {
                    "name": s.name,
                    "status": s.status,
                    "seconds": round(s.seconds, 2),
                    "detail": s.detail,
                    "outputs": s.outputs,
                }
                for s in self.steps
            ],
        }


@dataclass
class DemoRun:
    """What the steps of one demo run share: the settings, the folders and what earlier steps found.

    Attributes:
        out: The output folder; ``rec`` and ``truth`` are its recording and truth sidecar.
        cameras, seconds, players, size, seed: The run's settings (see :func:`run_demo`).
        echo: Prints a line.
        done: Names of the steps that succeeded.
        faces_verified, faces_failed: The deface step's verdict (every camera passed; those that did not).
        check_valid: The protocol check's verdict.
    """

    out: Path
    cameras: int = 4
    seconds: float = 10.0
    players: int = 2
    size: tuple[int, int] = (1920, 1080)
    seed: int = 0
    echo: Callable[[str], None] = print
    done: set[str] = field(default_factory=set)
    faces_verified: bool = False
    faces_failed: list[str] = field(default_factory=list)
    check_valid: bool = False

    @property
    def rec(self) -> Path:
        return self.out / "recording"

    @property
    def truth(self) -> Path:
        return self.out / "truth"

    @property
    def dataset(self) -> Path:
        return self.out / "dataset"

    def predictions(self) -> list[Path]:
        return [self.out / "predictions" / m for m in DEMO_MODELS]


@dataclass(frozen=True)
class Step:
    """One demo step: ``fn(run, step)`` does the work and returns what to print; it runs only when
    every step in ``needs`` succeeded."""

    name: str
    title: str
    fn: Callable[[DemoRun, DemoStep], str | None]
    needs: tuple[str, ...] = ()


def run_step(run: DemoRun, step: Step, report: DemoReport) -> DemoStep:
    """Run ``step`` (or skip it when a step it needs did not succeed), timing it and catching its failure."""
    st = DemoStep(step.name)
    report.steps.append(st)
    missing = [n for n in step.needs if n not in run.done]
    run.echo(f"\n== {step.title} ==")
    if missing:
        st.status, st.detail = "skipped", f"needs {', '.join(missing)}"
        run.echo(f"   skipped: it needs {', '.join(missing)}")
        return st
    t0 = time.perf_counter()
    try:
        text = step.fn(run, st)
        st.status = "ok"
        run.done.add(step.name)
        if text:
            run.echo(text)
    except Exception as exc:  # noqa: BLE001 - the demo reports every failure and goes on
        st.status, st.detail = "failed", f"{type(exc).__name__}: {exc}"
        run.echo(f"   FAILED: {st.detail}")
        logging.getLogger(__name__).debug("demo step %s failed", step.name, exc_info=True)
    st.seconds = time.perf_counter() - t0
    for k, v in st.outputs.items():
        run.echo(f"   -> {k}: {v}")
    run.echo(f"   ({st.seconds:.1f} s)")
    return st


def _truth_offsets(truth: Path) -> dict[str, float]:
    from caltennis_data.geometry import load_camera

    return {p.stem: load_camera(p).clock.offset_s for p in sorted((truth / "cameras").glob("*.json"))}


def _simulated_clicks(truth: Path, cameras: list[str], path: Path, seed: int) -> Path:
    """A manual-points JSON for ``cameras``: the visible court keypoints of the truth cameras, +-1 px."""
    from caltennis_data.calibration.manual import MANUAL_POINTS_TYPE
    from caltennis_data.geometry import COURT, load_camera

    rng = np.random.default_rng(seed)
    data: dict[str, Any] = {"type": MANUAL_POINTS_TYPE, "schema_version": 1, "cameras": {}}
    for cam in cameras:
        c = load_camera(truth / "cameras" / f"{cam}.json")
        pts = COURT.keypoints()
        seen = c.sees(pts, margin=5)
        uv = c.project(pts) + rng.normal(0, 1.0, (len(pts), 2))
        data["cameras"][cam] = {
            "points": {n: uv[i].round(1).tolist() for i, n in enumerate(COURT.keypoint_names) if seen[i]}
        }
    path.write_text(json.dumps(data, indent=2))
    return path


def synth_step(run: DemoRun, st: DemoStep) -> str:
    from caltennis_data.synth import synthesize_session
    from caltennis_data.synth.contact_sheet import contact_sheet

    res = synthesize_session(
        run.rec,
        cameras=run.cameras,
        seconds=run.seconds,
        players=run.players,
        size=run.size,
        seed=run.seed,
        truth_dir=run.truth,
        progress=True,
        workers=2,
    )
    sheet = contact_sheet(run.rec, run.out / "contact_sheet.png", time_s=run.seconds / 2)
    st.outputs.update(recording=str(run.rec), truth=str(run.truth), contact_sheet=str(sheet))
    notes = read_session_notes(run.rec / SESSION_NOTES)
    return (
        f"   session {res.session_id}: cameras {', '.join(notes.cameras)}, {run.seconds:g} s, "
        f"{len(notes.get('players', []))} players, surface {notes.get('surface')}"
    )


def probe_step(run: DemoRun, st: DemoStep) -> str:
    from caltennis_data.media import probe_video

    lines = ["   camera  codec  size       fps    frames  vfr    audio  creation date              f35"]
    for path in open_recording(run.rec).listed_videos.values():
        p = probe_video(path)
        lines.append(
            f"   {path.stem:<7} {p.codec:<6} {p.width}x{p.height:<5} {p.fps:6.2f} {p.frame_count:7d}  "
            f"{str(p.vfr):<6} {str(p.has_audio):<6} {str(p.creation_date):<26} {p.focal_length_35mm}"
        )
    return "\n".join(lines)


def _calibration_errors(run: DemoRun, cam: str) -> str:
    """One table row: the calibration of ``cam`` against the synthetic truth."""
    from caltennis_data.geometry import load_camera
    from caltennis_data.geometry.rotations import rotation_angle_between

    est, tru = load_camera(run.rec / CALIB_DIR / f"{cam}.json"), load_camera(run.truth / "cameras" / f"{cam}.json")
    return (
        f"   {cam:<7} {est.quality.method or '':<12} {est.quality.rmse_px if est.quality.rmse_px is not None else float('nan'):8.2f}  "
        f"{100 * np.linalg.norm(est.centre - tru.centre):15.1f}  "
        f"{np.degrees(rotation_angle_between(est.R_w2c, tru.R_w2c)):18.3f}  "
        f"{100 * (est.focal_px / tru.focal_px - 1):13.2f}"
    )


def calibrate_step(run: DemoRun, st: DemoStep) -> str:
    from caltennis_data.calibration import calibrate_recording

    results = calibrate_recording(run.rec)
    failed = [c for c, r in results.items() if isinstance(r, Exception)]
    for cam in failed:
        run.echo(f"   {cam}: automatic calibration failed: {results[cam]}")
    if failed:
        # What a contributor does then: click a few court keypoints (the manual fallback). The
        # demo has no person to click, so it writes the clicks a careful person would make --
        # the truth's keypoints projected into the image, with 1 px of click noise -- and says so.
        clicks = _simulated_clicks(run.truth, failed, run.out / "manual_clicks.json", run.seed)
        run.echo(
            f"   -> SIMULATED manual clicks for {', '.join(failed)} (from the synthetic truth, standing in "
            f"for a person): {clicks}"
        )
        results.update(calibrate_recording(run.rec, cameras=failed, manual=clicks))
        st.outputs["manual_clicks"] = str(clicks)
    lines = [
        "   camera  method        rmse px  centre err (cm)  rotation err (deg)  focal err (%)   "
        "[errors vs the synthetic truth]"
    ]
    still = [cam for cam, res in results.items() if isinstance(res, Exception)]
    for cam, res in sorted(results.items()):
        lines.append(f"   {cam:<7} FAILED: {res}" if cam in still else _calibration_errors(run, cam))
        if cam not in still:
            st.outputs[f"overlay {cam}"] = str(run.rec / CALIB_DIR / f"overlay_{cam}.png")
    st.outputs.update(
        calibration=str(run.rec / CALIB_DIR), court_diagram=str(run.rec / CALIB_DIR / "court_diagram.png")
    )
    st.detail = f"automatic: {len(results) - len(failed)}/{len(results)} cameras" + (
        f"; SIMULATED manual clicks (from the truth) for {', '.join(failed)}" if failed else ""
    )
    if failed:
        lines.append(
            f"   !! {len(failed)} of {len(results)} cameras ({', '.join(failed)}) are calibrated from "
            "SIMULATED manual clicks, not from the court lines"
        )
    if still:
        run.echo("\n".join(lines))
        raise RuntimeError(f"{len(still)} cameras could not be calibrated ({', '.join(sorted(still))})")
    return "\n".join(lines)


def sync_step(run: DemoRun, st: DemoStep) -> str:
    from caltennis_data.sync import sync_recording

    res = sync_recording(run.rec, source="audio")
    true = _truth_offsets(run.truth)
    ref = res.reference
    lines = [f"   camera  offset (ms)  truth (ms)  error (ms)   [relative to reference {ref}]"]
    for cam, c in res.cameras.items():
        est_rel = 1000 * (c.offset_s - res.cameras[ref].offset_s)
        true_rel = 1000 * (true[cam] - true[ref])
        lines.append(
            f"   {cam:<7} {est_rel:11.2f}  {true_rel:10.2f}  {est_rel - true_rel:10.2f}"
            + ("" if c.synchronized else "   NOT SYNCHRONIZED")
        )
    st.outputs["sync"] = str(run.rec / SYNC_FILE)
    return "\n".join(lines)


def deface_step(run: DemoRun, st: DemoStep) -> str:
    from caltennis_data.privacy import deface_recording, verify_recording

    anon = run.rec / ANONYMIZED_DIR
    deface_recording(run.rec, anon, workers=2)
    # Verification checks every logged mask on every frame (obscured, PSNR outside, PTS, audio)
    # and re-detects faces at the most sensitive setting (3x upsampled full frames) on every
    # 60th frame (every second) of the original, the protocol's settings (weaker ones never
    # pass the pack gate): a spot check of what the schedule may have missed.
    checks = verify_recording(run.rec, anon, workers=2, num_threads=1)
    lines = []
    for c in checks:
        k = c.counts
        lines.append(
            f"   {Path(c.anonymized).stem:<7} verification {'PASSED' if c.passed else 'FAILED'}: "
            f"{k['masks_checked']} masks checked, {k['masks_not_obscured']} not obscured; "
            f"{k['faces_in_original']} faces re-detected on {k['frames_checked_for_faces']} frames, "
            f"{k['faces_unmasked']} unmasked; PSNR outside masks >= {k['psnr_outside_masks_min_db']} dB; "
            f"{k['seconds']:.0f} s"
        )
        lines += [f"      {f}" for f in c.errors[:5]]
    st.outputs["anonymized"] = str(anon)
    run.faces_verified = all(c.passed for c in checks)
    run.faces_failed = [Path(c.anonymized).stem for c in checks if not c.passed]
    if not run.faces_verified:
        lines.append(
            "   verification FAILED for " + ", ".join(run.faces_failed) + ": see the findings and "
            f"thumbnails in {anon}/<camera>.verify.json and <camera>.verify/; the pack gate will refuse them"
        )
    return "\n".join(lines)


def check_step(run: DemoRun, st: DemoStep) -> str:
    from caltennis_data.checking import check_recording

    report = check_recording(run.rec)
    st.outputs["check_report"] = str(report.write_json(run.rec / "check.json"))
    run.check_valid = report.valid
    return report.summary()


def predict_step(run: DemoRun, st: DemoStep) -> str:
    from caltennis_data.synth import synthesize_predictions

    lines = []
    for i, ((model, profile), d) in enumerate(zip(DEMO_MODELS.items(), run.predictions())):
        synthesize_predictions(run.rec, run.truth, d, model=model, profile=profile, seed=run.seed + i)
        st.outputs[model] = str(d)
        lines.append(f"   {model}: synthetic profile {profile!r}")
    return "\n".join(lines)


def pack_step(run: DemoRun, st: DemoStep) -> str:
    from caltennis_data.dataset import pack_recording

    protocol_override, faces_override = not run.check_valid, not run.faces_verified
    if protocol_override:
        run.echo(
            "   !!! the protocol check FAILED (see above): the demo packs anyway with --allow-protocol-errors, "
            "which is recorded in the dataset's metadata. A real recording with these errors should be fixed first."
        )
    if faces_override:
        # only for a genuine verification failure (listed in the deface step): never silently
        run.echo("   " + "!" * 100)
        run.echo(
            "   !!! FACE VERIFICATION FAILED for " + ", ".join(run.faces_failed or ["?"]) + ": the demo packs "
            "its synthetic faces anyway with --allow-unverified-faces. The override is recorded in the dataset's "
            "metadata and `caltennis push` will refuse these videos. A real recording must be fixed instead."
        )
        run.echo("   " + "!" * 100)
    else:
        run.echo("   every anonymized video passed verification: packed through the privacy gate, no override")
    res = pack_recording(
        run.rec, run.dataset, allow_protocol_errors=protocol_override, allow_unverified_faces=faces_override
    )
    st.outputs["dataset"] = str(run.dataset)
    return f"   session {res.session_id}: cameras {', '.join(res.cameras)}, {res.num_clips} clips" + (
        f", overrides: {', '.join(res.overrides)}" if res.overrides else ""
    )


def load_step(run: DemoRun, st: DemoStep) -> str:
    import datasets

    from caltennis_data.dataset.torch_dataset import MultiViewClipDataset

    clips = datasets.load_dataset(str(run.dataset), "clips", split="train")
    ds = MultiViewClipDataset(run.dataset, clip_seconds=1.0, target_fps=30.0, size=(480, 270))
    item = ds[0]
    return (
        f"   datasets.load_dataset(root, 'clips'): {len(clips)} clips\n"
        f"   MultiViewClipDataset: {len(ds)} items; item 0: frames {tuple(item['frames'].shape)} "
        f"{item['frames'].dtype}, timestamps {tuple(item['timestamps'].shape)}, valid {int(item['valid'].sum())}"
        f"/{item['valid'].numel()}, cameras {item['camera_ids']}"
    )


def proxies_step(run: DemoRun, st: DemoStep, size: tuple[int, int] = (480, 270)) -> str:
    """Build a training proxy of every video and load the first clip from it and from the originals."""
    import time

    from caltennis_data.dataset.proxies import make_proxies
    from caltennis_data.dataset.torch_dataset import MultiViewClipDataset

    dataset = run.dataset
    res = make_proxies(dataset, size=size)
    items, seconds = [], []
    for use in (True, False):
        ds = MultiViewClipDataset(dataset, clip_seconds=1.0, target_fps=30.0, size=size, proxies=use)
        items.append(ds[0])  # opens the readers (a packet scan per video)
        t0 = time.perf_counter()
        ds[0]
        seconds.append(time.perf_counter() - t0)
    a, b = items
    same = bool((a["frame_indices"] == b["frame_indices"]).all() and (a["K"] == b["K"]).all())
    diff = float((a["frames"].float() - b["frames"].float()).abs().mean())
    s = ds.root.session(a["session_id"])  # the loader's own rule: which views a proxy serves
    served = sum(s.proxy_path(cam, size) is not None for cam in a["camera_ids"])
    st.outputs["proxies"] = str(dataset / "sessions")
    return (
        f"   caltennis proxies {dataset} --size {size[0]}x{size[1]}: {len(res.written)} written, "
        f"{len(res.kept)} already there, {len(res.skipped)} skipped\n"
        f"   item 0 (readers open) from the proxies ({served} of {len(a['camera_ids'])} views) in "
        f"{seconds[0]:.2f} s, from the originals in {seconds[1]:.2f} s; same frames and K: {same}; "
        f"mean pixel difference {diff:.2f} of 255"
    )


def evaluate_step(run: DemoRun, st: DemoStep) -> str:
    from caltennis_data.evaluation import evaluate

    eval_dir = run.out / "eval"
    res = evaluate(run.dataset, run.predictions(), out_dir=eval_dir)
    st.outputs.update(eval=str(eval_dir), summary=str(eval_dir / "summary.json"), plots=str(eval_dir / "plots"))
    return res.table()


def stats_step(run: DemoRun, st: DemoStep) -> str:
    from caltennis_data.stats import dataset_stats, save_dataset_stats

    s = dataset_stats(run.dataset, predictions=run.predictions()[0], k=100)
    paths = save_dataset_stats(s, run.out / "stats")
    st.outputs["stats"] = str(run.out / "stats")
    return s.markdown() + f"\n   ({len(paths)} files)"


def analyze_step(run: DemoRun, st: DemoStep) -> str:
    from caltennis_data.stats import analyze_evaluations

    res = analyze_evaluations([run.out / "eval"], out_dir=run.out / "analysis", dataset=run.dataset)
    st.outputs["analysis"] = str(run.out / "analysis")
    return res.markdown()


def view_step(run: DemoRun, st: DemoStep) -> str:
    from caltennis_data.viewer import build_viewer

    preds = run.predictions() if "predict" in run.done else []
    evaluated = run.out / "eval" if "evaluate" in run.done else None
    viewer = run.out / "viewer"
    b = build_viewer(run.dataset, viewer, predictions=preds, eval_dir=evaluated)
    st.outputs["viewer"] = str(b.index)
    again = " ".join(
        [
            f"caltennis view {run.dataset}",
            *(["--predictions", *map(str, preds)] if preds else []),
            *(["--eval", str(evaluated)] if evaluated else []),
            f"--out {viewer} --serve",
        ]
    )
    return f"   open {b.index.as_uri()} in a browser, or serve it on 127.0.0.1: {again}"


#: The demo, in order. A step runs only when the steps it needs succeeded.
STEPS: tuple[Step, ...] = (
    Step("synth", "1. Synthesize a recording (and its separate truth sidecar)", synth_step),
    Step("probe", "2. Probe the videos", probe_step, ("synth",)),
    Step("calibrate", "3. Calibrate every camera from the court lines", calibrate_step, ("synth",)),
    Step("sync", "4. Synchronize the cameras from the ball-hit sounds", sync_step, ("synth",)),
    Step("deface", "5. Blur every face and verify", deface_step, ("synth",)),
    Step("check", "6. Check the recording against the capture protocol", check_step, ("calibrate", "sync", "deface")),
    Step("predict", "7. Run two synthetic 'models' on every view", predict_step, ("synth",)),
    Step("pack", "8. Pack the recording into a dataset root", pack_step, ("calibrate", "sync", "deface", "check")),
    Step("load", "9. Load synchronized multi-view clips", load_step, ("pack",)),
    Step(
        "proxies",
        "10. Training proxies: a frame-exact 480x270 copy of every video, loaded from",
        proxies_step,
        ("pack",),
    ),
    Step(
        "evaluate",
        "11. Score both models (the paper's multi-view consistency table)",
        evaluate_step,
        ("pack", "predict"),
    ),
    Step("stats", "12. Dataset statistics", stats_step, ("pack", "predict")),
    Step("analyze", "13. Where do the models fail?", analyze_step, ("evaluate",)),
    Step(
        "view",
        "14. The session in the browser: every view in sync, overlays, where the models disagree",
        view_step,
        ("pack",),
    ),
)


def run_demo(
    out_dir: Pathlike | None = None,
    *,
    cameras: int = 4,
    seconds: float = 10.0,
    players: int = 2,
    size: tuple[int, int] = (1920, 1080),
    seed: int = 0,
    echo: Callable[[str], None] | None = None,
    steps: tuple[Step, ...] = STEPS,
) -> DemoReport:
    """Run the whole chain on a synthetic session and leave everything in ``out_dir``.

    Args:
        out_dir: Where to put the outputs (default: a new folder under the system temp dir).
        cameras: 2 to 6 (the protocol layout of that many cameras).
        seconds: Length of the synthetic session.
        size: Video size (width, height); the protocol asks for 1920x1080.
        steps: The steps to run (default :data:`STEPS`).

    Returns:
        A :class:`DemoReport`; ``.ok`` is False when any step failed.
    """
    echo = echo or (lambda s: print(s, flush=True))
    out = Path(out_dir) if out_dir is not None else Path(tempfile.mkdtemp(prefix="caltennis-demo-"))
    out.mkdir(parents=True, exist_ok=True)
    run = DemoRun(out, cameras=cameras, seconds=seconds, players=players, size=size, seed=seed, echo=echo)
    report = DemoReport(out)
    echo(f"caltennis demo: {cameras} cameras, {seconds:g} s, {size[0]}x{size[1]}, seed {seed}; outputs in {out}")
    for step in steps:
        run_step(run, step, report)
    (out / "demo_report.json").write_text(json.dumps(report.to_dict(), indent=2))
    n_ok = sum(s.status == "ok" for s in report.steps)
    echo(f"\ncaltennis demo: {n_ok}/{len(report.steps)} steps ok; everything is in {out}")
    return report
