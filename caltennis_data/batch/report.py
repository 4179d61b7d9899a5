"""The outcome of a batch: per session, which steps succeeded, which failed and why."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from caltennis_data.batch.tasks import STEPS

__all__ = ["BatchReport", "BATCH_REPORT_TYPE"]

BATCH_REPORT_TYPE = "caltennis.batch_report"


@dataclass
class BatchReport:
    """Every task's result (``run_task``'s dict plus ``node_id`` and ``driver``: when the driver
    submitted and collected it, wall clock), in plan order.

    A task is ``ok``, ``failed`` (its ``detail`` says why) or ``skipped`` (a task it needs failed).
    """

    steps: tuple[str, ...]
    root: str
    results: list[dict[str, Any]] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return all(r["status"] == "ok" for r in self.results)

    @property
    def exit_code(self) -> int:
        """0 when every task succeeded, else 1."""
        return 0 if self.ok else 1

    @property
    def failures(self) -> list[dict[str, Any]]:
        return [r for r in self.results if r["status"] != "ok"]

    def sessions(self) -> dict[str, dict[str, list[dict[str, Any]]]]:
        """session id -> step -> its tasks' results."""
        out: dict[str, dict[str, list[dict[str, Any]]]] = {}
        for r in self.results:
            out.setdefault(r["session_id"], {}).setdefault(r["step"], []).append(r)
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": BATCH_REPORT_TYPE,
            "schema_version": 1,
            "ok": self.ok,
            "root": self.root,
            "steps": list(self.steps),
            "seconds": round(self.seconds, 2),
            "counts": {s: sum(r["status"] == s for r in self.results) for s in ("ok", "failed", "skipped")},
            "reused": sum(bool(r.get("reused")) for r in self.results),
            "sessions": {
                sid: {
                    step: [
                        {
                            k: r.get(k)
                            for k in (
                                "camera",
                                "status",
                                "detail",
                                "reused",
                                "seconds",
                                "node_id",
                                "peak_rss_mb",
                                "usage",
                                "driver",
                            )
                        }
                        for r in rs
                    ]
                    for step, rs in steps.items()
                }
                for sid, steps in self.sessions().items()
            },
        }

    def table(self) -> str:
        """The summary table, then one line per failed or skipped task."""
        steps = [s for s in STEPS if s in self.steps]
        width = max([len("session"), *map(len, self.sessions())])
        lines = [f"{'session':<{width}}  " + "  ".join(f"{s:<10}" for s in steps)]
        for sid, by_step in self.sessions().items():
            cells = []
            for s in steps:
                rs = by_step.get(s, [])
                good = sum(r["status"] == "ok" for r in rs)
                cell = "-" if not rs else ("ok" if good == len(rs) else "FAILED")
                cells.append(f"{cell + (f' {good}/{len(rs)}' if len(rs) > 1 else ''):<10}")
            lines.append(f"{sid:<{width}}  " + "  ".join(cells))
        for r in self.failures:
            where = r["session_id"] + (f" {r['camera']}" if r.get("camera") else "")
            lines.append(f"  {r['status'].upper()} {r['step']} {where}: {r['detail']}")
        n_reused = sum(bool(r.get("reused")) for r in self.results)
        lines.append(
            f"{len(self.results) - len(self.failures)} of {len(self.results)} tasks ok"
            f" ({n_reused} up to date), {len(self.failures)} not; {self.seconds:.1f} s"
        )
        return "\n".join(lines)
