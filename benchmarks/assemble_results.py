"""Copy benchmark result files into their sections of ``benchmarks/RESULTS.md``.

Run: ``python benchmarks/assemble_results.py calibration privacy``

Each per-capability section of RESULTS.md starts with ``## <title>`` and a line
``Source: `benchmarks/results/<name>.md`.``; its body up to the next ``## `` heading is replaced by
that file (its own ``# `` title dropped, headings demoted one level). The summary table at the top
is written by hand: it states the targets and whether they are met.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def section_body(results_file: Path) -> str:
    lines = results_file.read_text().splitlines()
    if lines and lines[0].startswith("# "):
        lines = lines[1:]
    return "\n".join("#" + line if line.startswith("#") else line for line in lines).strip("\n")


def assemble(names: list[str], results_md: Path = HERE / "RESULTS.md") -> str:
    text = results_md.read_text()
    for name in names:
        source = f"Source: `benchmarks/results/{name}.md`."
        pattern = re.compile(r"(^## [^\n]*\n\n" + re.escape(source) + r"\n)(.*?)(?=^## |\Z)", re.S | re.M)
        if not pattern.search(text):
            raise SystemExit(f"{results_md}: no section with the line {source!r}")
        body = section_body(HERE / "results" / f"{name}.md")
        text = pattern.sub(lambda m: m.group(1) + "\n" + body + "\n\n", text, count=1)
    return text


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="+", help="result file stems, e.g. calibration privacy")
    args = ap.parse_args(argv)
    out = assemble(args.names)
    (HERE / "RESULTS.md").write_text(out)
    print(f"updated sections: {', '.join(args.names)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
