"""Iterable (streaming) clip loading over shards, for multi-node and ``datasets`` streaming.

Three ways to shard training over ``world_size`` ranks, none needing custom code:

1. **Map-style + DistributedSampler** (simplest, exact epochs)::

       ds = MultiViewClipDataset(root, clip_seconds=2, target_fps=30)
       sampler = torch.utils.data.DistributedSampler(ds, num_replicas=world_size, rank=rank, seed=0)
       loader = DataLoader(ds, batch_size=2, sampler=sampler, num_workers=2, collate_fn=collate_clips)

2. **IterableClipDataset over the root's precomputed clips**: each (rank, DataLoader worker)
   takes every ``world_size * num_workers``-th clip, after an optional seeded shuffle of the
   whole list (call :meth:`IterableClipDataset.set_epoch` each epoch)::

       it = IterableClipDataset(root, rank=rank, world_size=world_size, shuffle=True, seed=0, ...)

3. **Over a ``datasets`` stream** (``load_dataset(..., streaming=True)``), sharded with
   ``datasets.distributed.split_dataset_by_node``; ``datasets`` itself splits its shards (one
   Parquet file per session) over DataLoader workers::

       rows = caltennis_data.load_dataset(root, "clips", split="train", streaming=True)
       rows = split_dataset_by_node(rows, rank=rank, world_size=world_size)
       it = IterableClipDataset(root, rows=rows, ...)

Each yielded item is exactly what :class:`MultiViewClipDataset` returns for the same clip.
"""

from __future__ import annotations

from typing import Any, Iterable, Iterator, Mapping

import numpy as np
from torch.utils.data import IterableDataset, get_worker_info

from caltennis_data.dataset.reader import DatasetRoot
from caltennis_data.dataset.torch_dataset import MultiViewClipDataset
from caltennis_data.units import Pathlike

__all__ = ["IterableClipDataset", "shard_indices"]


def shard_indices(n: int, *, rank: int, world_size: int, worker: int = 0, num_workers: int = 1,
                  shuffle: bool = False, seed: int = 0, epoch: int = 0) -> np.ndarray:
    """Indices ``0..n-1`` of one (rank, worker): a strided slice of a (seeded) permutation.

    Every index goes to exactly one (rank, worker) pair; the slices of all pairs partition
    ``range(n)`` and differ in size by at most one.

    Example:
        >>> shard_indices(5, rank=1, world_size=2)
        array([1, 3])
    """
    if not 0 <= rank < world_size:
        raise ValueError(f"rank must be in [0, {world_size}), got {rank}")
    if not 0 <= worker < num_workers:
        raise ValueError(f"worker must be in [0, {num_workers}), got {worker}")
    order = np.random.default_rng([seed, epoch]).permutation(n) if shuffle else np.arange(n)
    return order[rank * num_workers + worker :: world_size * num_workers]


class IterableClipDataset(IterableDataset):
    """Synchronized multi-view clips as a ``torch.utils.data.IterableDataset``.

    Args:
        source: A dataset root (or Hub repo id, or :class:`DatasetRoot`), where the videos are.
        rows: Clip rows to decode, each with ``session_id`` and ``start_time_s`` (e.g. a
            ``datasets`` stream of the ``clips`` config, already split by node). Default: the
            root's precomputed clips (of ``split``), sharded here by ``rank``/``world_size``.
        rank, world_size: This process's rank when ``rows`` is not given.
        shuffle, seed: Shuffle the precomputed clips (per epoch, see :meth:`set_epoch`).
        **clip_kwargs: Passed to :class:`MultiViewClipDataset` (``num_frames``/``clip_seconds``,
            ``target_fps``, ``cameras``, ``size``, ``channels_first``, ``backend``, ``split``...).
    """

    def __init__(self, source: Pathlike | DatasetRoot, *, rows: Iterable[Mapping[str, Any]] | None = None,
                 rank: int = 0, world_size: int = 1, shuffle: bool = False, seed: int = 0, **clip_kwargs: Any):
        super().__init__()
        self.clips = MultiViewClipDataset(source, **clip_kwargs)
        self.rows = rows
        if rows is None:
            precomputed = self.clips.root.clips(clip_kwargs.get("split"))
            self._table = [(r["session_id"], float(r["start_time_s"])) for r in precomputed
                           if r["session_id"] in self.clips._sessions]
        else:
            self._table = None
        if not 0 <= rank < world_size:
            raise ValueError(f"rank must be in [0, {world_size}), got {rank}")
        self.rank, self.world_size, self.shuffle, self.seed, self.epoch = rank, world_size, shuffle, seed, 0

    def set_epoch(self, epoch: int) -> None:
        """Reshuffle for ``epoch`` (same seed and epoch = same order on every rank)."""
        self.epoch = int(epoch)
        if self.rows is not None and hasattr(self.rows, "set_epoch"):
            self.rows.set_epoch(epoch)

    def __len__(self) -> int:
        """Clips of this rank (all workers together), when the rows are the precomputed clips."""
        if self._table is None:
            raise TypeError("length unknown for a stream of rows")
        return len(shard_indices(len(self._table), rank=self.rank, world_size=self.world_size))

    def __iter__(self) -> Iterator[dict[str, Any]]:
        if self._table is None:
            # datasets' IterableDataset splits its shards over DataLoader workers itself.
            for i, row in enumerate(self.rows):
                yield self.clips.item_at(row["session_id"], float(row["start_time_s"]), i)
            return
        wi = get_worker_info()
        worker, num_workers = (wi.id, wi.num_workers) if wi is not None else (0, 1)
        idx = shard_indices(len(self._table), rank=self.rank, world_size=self.world_size, worker=worker,
                            num_workers=num_workers, shuffle=self.shuffle, seed=self.seed, epoch=self.epoch)
        for i in idx:
            sid, start = self._table[int(i)]
            yield self.clips.item_at(sid, start, int(i))
