"""geloc: training shards, epoch plans and GCR geometry for PyTorch trainers.

* `Shards`, `PairDataset`, `collate`, `view_key` (geloc.dataset): DUSt3R / ReLoc3R view dicts.
* `Plan`, `BatchSampler` (geloc.sampler): epoch plans, rank slices, O(1) exact resume.
* `correspondences_3d2d`, `weighted_ransac_pnp`, `PnpResult`: geometry, GIL released.
* Exceptions: `GelocError` > `ShardError` > `CorruptRecordError`; `KeyNotFoundError`,
  `PlanError`, `SolverError` (also `ValueError`).

Importing starts no threads: the rayon pool of batched solves starts on first use.
Large returned arrays live in recycled memory (`buffer_pool_stats`, `clear_buffer_pool`):
geloc never writes an array it has returned; its memory is reused once Python frees it.
"""

from ._errors import (
    CorruptRecordError,
    GelocError,
    KeyNotFoundError,
    PlanError,
    ShardError,
    SolverError,
)
from ._geloc import (
    Plan,
    PnpResult,
    Reader,
    buffer_pool_stats,
    clear_buffer_pool,
    correspondences_3d2d,
    problem_seed,
    weighted_ransac_pnp,
    write_synthetic_set,
)
from .dataset import PairDataset, Shards, collate, view_key
from .sampler import BatchSampler

__all__ = [
    "BatchSampler",
    "CorruptRecordError",
    "GelocError",
    "KeyNotFoundError",
    "PairDataset",
    "Plan",
    "PlanError",
    "PnpResult",
    "Reader",
    "ShardError",
    "Shards",
    "SolverError",
    "buffer_pool_stats",
    "clear_buffer_pool",
    "collate",
    "correspondences_3d2d",
    "problem_seed",
    "view_key",
    "weighted_ransac_pnp",
    "write_synthetic_set",
]
