"""The Hugging Face side of a CalTennis dataset: the card template and a ``GeneratorBasedBuilder``.

This folder sits beside ``caltennis_data/`` in the repository and is installed with it as the
top-level package ``loading_script``. It holds no loading script for a dataset root: a root
never holds one (current ``datasets`` refuses a repository with a ``<name>.py``), and its
configs are read from the card's YAML.

* :data:`CARD_TEMPLATE`: ``card_template.md``, the dataset card every ``caltennis pack`` fills in
  (:mod:`caltennis_data.dataset.card`). Importing this package imports nothing else.
* :class:`CalTennisBuilder` (``loading_script.builder``): the ``sessions``, ``videos`` and ``clips``
  configs through a ``datasets.GeneratorBasedBuilder``; imported on first access, since it
  imports ``datasets`` and :mod:`caltennis_data.dataset`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["CARD_TEMPLATE", "CalTennisBuilder"]

#: The dataset card template (``string.Template`` placeholders), shipped as package data.
CARD_TEMPLATE = Path(__file__).with_name("card_template.md")


def __getattr__(name: str) -> Any:
    if name == "CalTennisBuilder":
        from loading_script.builder import CalTennisBuilder

        return CalTennisBuilder
    raise AttributeError(f"module 'loading_script' has no attribute {name!r}")
