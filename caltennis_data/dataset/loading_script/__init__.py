"""The ``GeneratorBasedBuilder`` of the CalTennis configs and the dataset card template.

``card_template.md`` is filled in by :mod:`caltennis_data.dataset.card` on every pack.
Importing this package imports ``datasets``.
"""

from caltennis_data.dataset.loading_script.builder import CalTennisBuilder

__all__ = ["CalTennisBuilder"]
