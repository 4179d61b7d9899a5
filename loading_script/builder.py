"""A ``datasets.GeneratorBasedBuilder`` for the CalTennis configs (``sessions``, ``videos``, ``clips``, ``proxies``).

For tools that want a builder object, and for any ``datasets`` version (scripts loaded by
``load_dataset(path)`` were removed in ``datasets`` 4.0, but builder classes imported from a
package still work)::

    from loading_script import CalTennisBuilder
    b = CalTennisBuilder(config_name="clips", data_dir="data/caltennis", cache_dir="/tmp/hf")
    b.download_and_prepare()
    clips = b.as_dataset(split="train")

This file lives in the repository's ``loading_script/`` (installed as a package), never at a dataset root: a ``<root name>.py`` there makes
``datasets.load_dataset(root)`` refuse the folder. Rows and features are the same as those of
``datasets.load_dataset(root, name)`` (both come from :mod:`caltennis_data.dataset.features`).
``proxies`` (the training proxies of ``caltennis proxies``) has rows only in a root that has them.
"""

from __future__ import annotations

import glob
import os

import datasets

from caltennis_data.dataset import layout
from caltennis_data.dataset.features import hf_features
from caltennis_data.dataset.reader import read_table

__all__ = ["CalTennisBuilder"]


class CalTennisBuilder(datasets.GeneratorBasedBuilder):
    """Builds the ``sessions``, ``videos``, ``clips`` or ``proxies`` table of a local dataset root (``data_dir``)."""

    VERSION = datasets.Version(f"{layout.FORMAT_VERSION}.0.0")
    BUILDER_CONFIGS = [
        datasets.BuilderConfig(
            name=name,
            version=datasets.Version(f"{layout.FORMAT_VERSION}.0.0"),
            description=f"the {name} table of a CalTennis dataset root",
        )
        for name in layout.CONFIGS + layout.OPTIONAL_CONFIGS
    ]
    DEFAULT_CONFIG_NAME = "clips"

    def _info(self) -> datasets.DatasetInfo:
        return datasets.DatasetInfo(
            description="CalTennis multi-view tennis video benchmark (metadata tables).",
            features=hf_features(self.config.name),
            license="cc-by-nc-4.0",
        )

    def _split_generators(self, dl_manager):
        root = self.config.data_dir
        if not root:
            raise ValueError("pass data_dir=<dataset root> to CalTennisBuilder")
        layout.read_info(root)
        gens = []
        for split in layout.SPLITS:
            files = sorted(glob.glob(os.path.join(root, layout.meta_glob(self.config.name, split))))
            if files:
                gens.append(datasets.SplitGenerator(name=split, gen_kwargs={"files": files}))
        return gens

    def _generate_examples(self, files):
        for path in files:
            for i, row in enumerate(read_table(path, self.config.name, what=f"{self.config.name} table")):
                yield f"{os.path.basename(os.path.dirname(os.path.dirname(path)))}/{i}", row
