"""Render the contributor guide's layout diagrams from the court model and protocol.yaml.

    python protocol/render_diagrams.py   # writes protocol/diagrams/layout_<n>.png and GUIDE.md's layout section

Re-run after changing a layout in protocol.yaml; the pictures are committed with the guide.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from caltennis_data.protocol.diagrams import GUIDE_BEGIN, GUIDE_END, layouts_markdown, save_layout_png
from caltennis_data.protocol.spec import load_protocol


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("diagrams"), help="output folder")
    args = parser.parse_args(argv)
    protocol = load_protocol()
    for name, layout in protocol.layouts.items():
        path = save_layout_png(layout, args.out / f"layout_{name}.png",
                               title=f"{name}-camera layout (protocol {protocol.version}): {layout.description}")
        print(path)
    guide = Path(__file__).with_name("GUIDE.md")
    text = guide.read_text()
    head, rest = text.split(GUIDE_BEGIN, 1)
    _, tail = rest.split(GUIDE_END, 1)
    guide.write_text(f"{head}{GUIDE_BEGIN}\n{layouts_markdown(protocol)}{GUIDE_END}{tail}")
    print(guide)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
