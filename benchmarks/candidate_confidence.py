"""Does the confidence separate right labellings from wrong ones? Measured on every candidate.

Reads the candidate rows of ``bench_calibration_real.py --audit --json ROWS.json`` (each row's
``candidates``, judged by the hand keypoints: correct <= 0.6 % of the diagonal, wrong > 1 %) and of
``bench_calibration.py --audit CANDS.json`` (judged by the synthetic truth: wrong = centre > 30 cm,
rotation > 1 deg beyond the principal-point offset, or focal > 5 %). For two confidences, the
reported one (``labelling_confidence`` x the RMSE term, margin over every other candidate), the
same without its margin term (the verification evidence alone) and :func:`headroom_confidence`
(margin over the other candidates that pass the gates), it gives the AUC
(probability that a right candidate scores above a wrong one, ties half) and the threshold with
the fewest right-below plus wrong-at-or-above, over all candidates and over those that pass every
gate (the ones a calibration could report). Writes a histogram PNG and a markdown table.

Usage::

    python benchmarks/candidate_confidence.py --real ROWS.json [ROWS.json ...] --synth CANDS.json
        --png benchmarks/results/candidate_confidence.png --out benchmarks/results/candidate_confidence.md
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def auc(right: list[float], wrong: list[float]) -> float:
    """P(a right candidate's confidence > a wrong one's), ties counted half."""
    if not right or not wrong:
        return float("nan")
    r, w = np.asarray(right)[:, None], np.asarray(wrong)[None, :]
    return float(np.mean((r > w) + 0.5 * (r == w)))


def best_threshold(right: list[float], wrong: list[float]) -> tuple[float, int, int]:
    """(threshold, right below it, wrong at or above it) minimising the sum of the two."""
    cands = sorted(set(right) | set(wrong) | {1.01})
    best = None
    for t in cands:
        rb, wa = sum(x < t for x in right), sum(x >= t for x in wrong)
        if best is None or rb + wa < best[1] + best[2]:
            best = (t, rb, wa)
    return best


def headroom_confidence(
    worst_support: float, unexplained_frac: float, coverage: float, margin: float, n_checked: int
) -> float:
    """Confidence in [0, 1] as the headroom of each piece of evidence over the gate that refuses it.

    ``h(worst, MIN_LINE_SUPPORT, FULL_SUPPORT) * (1 - unexplained / MAX_UNEXPLAINED)
    * h(coverage, MIN_COVERAGE, FULL_COVERAGE) * (1 - exp(-margin / 0.05)) * min(1, n_checked / 4)``,
    clipped to [0, 1], with ``h(x, lo, hi) = (x - lo) / (hi - lo)``: each factor is 0 where its
    gate refuses the labelling and 1 where the evidence is full. No parameter is fitted: the bounds
    are the gates' and ``labelling_confidence``'s. ``margin`` is over the other candidates that
    pass the gates. The RMSE is left out (it did not separate right from wrong results, issue 16).
    """
    from caltennis_data.calibration.verify import (
        FULL_COVERAGE,
        FULL_SUPPORT,
        MAX_UNEXPLAINED,
        MIN_COVERAGE,
        MIN_LINE_SUPPORT,
    )

    def h(x: float, lo: float, hi: float) -> float:
        return float(np.clip((x - lo) / (hi - lo), 0.0, 1.0))

    terms = (
        h(worst_support, MIN_LINE_SUPPORT, FULL_SUPPORT),
        float(np.clip(1.0 - unexplained_frac / MAX_UNEXPLAINED, 0.0, 1.0)),
        h(coverage, MIN_COVERAGE, FULL_COVERAGE),
        1.0 - float(np.exp(-max(margin, 0.0) / 0.05)),
        min(1.0, n_checked / 4),
    )
    return float(np.prod(terms))


def evidence_only(c: dict, height: int) -> float:
    """The reported confidence without its margin term: line evidence, coverage, lines checked, RMSE."""
    from caltennis_data.calibration.pipeline import _rmse_term  # noqa: PLC2701 - the same term

    w = min(1.0, c["worst_support"] / 0.6)
    cov = min(1.0, max(c["coverage"], 0.0) / 0.7)
    return w * cov * min(1.0, c["n_checked"] / 4) * _rmse_term(c["rmse_px"], height)


def candidates(real: list[Path], synth: Path | None) -> dict[str, list[dict]]:
    sets: dict[str, list[dict]] = {"real": [], "synthetic": []}
    for f in real:
        for row in json.loads(f.read_text()):
            for c in row.get("candidates", []):
                height = int(row["size"].split("x")[1])
                sets["real"].append(dict(c, item=row["id"], condition=row["condition"], height=height))
    if synth is not None:
        sets["synthetic"] = [
            dict(c, item=f"{c['session']}/{c['camera']}", height=int(c["session"].split("_")[2].split("x")[1]))
            for c in json.loads(synth.read_text())
        ]
    for cs in sets.values():
        for c in cs:
            c["headroom"] = headroom_confidence(
                c["worst_support"],
                c.get("unexplained_frac", c.get("unexplained")),
                c["coverage"],
                c["margin_surviving"],
                c["n_checked"],
            )
            c["evidence"] = evidence_only(c, c["height"])
    return sets


CONFIDENCES = (
    ("confidence", "reported confidence"),
    ("evidence", "reported, without its margin term"),
    ("headroom", "headroom confidence"),
)


def table(sets: dict[str, list[dict]]) -> str:
    out = [
        "| set | candidates | confidence | right / wrong (imprecise left out) | AUC | best threshold: right below / wrong at or above "
        "| right: min, median | wrong: median, max |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, cs in sets.items():
        for subset, sel in (("all", cs), ("passing every gate", [c for c in cs if c["refusal"] is None])):
            for key, label in CONFIDENCES:
                r = [c[key] for c in sel if c["verdict"] == "correct"]
                w = [c[key] for c in sel if c["verdict"] == "wrong"]
                if not r and not w:
                    continue
                t, rb, wa = best_threshold(r, w) if r and w else (float("nan"), 0, 0)
                out.append(
                    f"| {name} | {subset} | {label} | {len(r)} / {len(w)} | {auc(r, w):.3f} | "
                    f"{t:.2f}: {rb} / {wa} | "
                    + (f"{min(r):.2f}, {np.median(r):.2f}" if r else "-")
                    + " | "
                    + (f"{np.median(w):.2f}, {max(w):.2f}" if w else "-")
                    + " |"
                )
    return "\n".join(out)


def plot(sets: dict[str, list[dict]], png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n, cs in sets.items() if cs]
    fig, axes = plt.subplots(len(names), len(CONFIDENCES), figsize=(15, 3.4 * len(names)), squeeze=False)
    bins = np.linspace(0, 1, 21)
    for i, name in enumerate(names):
        cs = sets[name]
        for j, (key, label) in enumerate(CONFIDENCES):
            ax = axes[i, j]
            for verdict, colour in (("correct", "tab:green"), ("wrong", "tab:red")):
                for passed, hatch in ((True, None), (False, "//")):
                    x = [c[key] for c in cs if c["verdict"] == verdict and (c["refusal"] is None) == passed]
                    if x:
                        ax.hist(
                            x,
                            bins=bins,
                            alpha=0.55 if passed else 0.3,
                            color=colour,
                            hatch=hatch,
                            label=f"{'right' if verdict == 'correct' else 'wrong'}, "
                            f"{'passes the gates' if passed else 'refused'} ({len(x)})",
                        )
            ax.set_title(f"{name}: {label}", fontsize=9)
            ax.set_xlabel(label)
            ax.set_ylabel("candidates")
            ax.set_yscale("log")
            ax.legend(fontsize=7)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=90)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--real", type=Path, nargs="*", default=[])
    ap.add_argument("--synth", type=Path)
    ap.add_argument("--png", type=Path)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    sets = candidates(args.real, args.synth)
    text = table(sets)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")
    if args.png:
        plot(sets, args.png)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
