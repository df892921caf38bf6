"""`BatchSampler`: one rank's batches of an epoch plan, with O(1) exact resume.

It follows the protocol of `torch.utils.data.Sampler` used as a `batch_sampler`
(`__iter__` yields lists of dataset indices, `__len__` is the number of batches) and the
`set_epoch` convention of `DistributedSampler`; torch is not required.

Every rank gets the same number of batches (`plan.steps(epoch)`), the ranks' slices of a
global batch are disjoint and cover it, and batch `b` of an epoch is a pure function of
(plan, epoch, b): resuming at step `s` costs nothing and reproduces the rest exactly.

Each index is a tuple `(pair_index, short_side)`: all pairs of a batch share one bucket.

Example::

    sampler = geloc.BatchSampler(plan, rank=0, world=1)
    sampler.set_epoch(3)
    for step, batch in enumerate(sampler):
        ...
        state = sampler.state_dict(step + 1)   # after finishing `step`
"""

from __future__ import annotations

from typing import Any, Iterator


class BatchSampler:
    """One rank's batches of `plan` (see the module docs)."""

    def __init__(self, plan: Any, rank: int = 0, world: int = 1, epoch: int = 0) -> None:
        if world < 1 or not 0 <= rank < world:
            raise ValueError(f"rank {rank} / world {world}: need 0 <= rank < world")
        if plan.global_batch % world != 0:
            raise ValueError(
                f"world {world} must divide the global batch {plan.global_batch}"
            )
        self.plan = plan
        self.rank = rank
        self.world = world
        self.epoch = epoch
        self._start = 0
        self._next = 0

    @property
    def batch_size(self) -> int:
        """Pairs per rank per batch."""
        return self.plan.global_batch // self.world

    def set_epoch(self, epoch: int) -> None:
        """Select the epoch (a new permutation); resets the start step to 0."""
        self.epoch = int(epoch)
        self._start = 0
        self._next = 0

    def __len__(self) -> int:
        return self.plan.steps(self.epoch) - self._start

    def batch(self, step: int) -> list[tuple[int, int]]:
        """Batch `step` of the current epoch for this rank."""
        short, idx = self.plan.rank_batch(self.epoch, step, self.rank, self.world)
        return [(i, short) for i in idx]

    def __iter__(self) -> Iterator[list[tuple[int, int]]]:
        steps = self.plan.steps(self.epoch)
        start = self._start
        for step in range(start, steps):
            self._next = step + 1
            yield self.batch(step)
        # A finished epoch resumes from its start if iterated again.
        self._start = 0

    def state_dict(self, step: int | None = None) -> dict[str, int]:
        """Resume state: plan hash, epoch and the next step to run.

        Pass `step` = the number of batches the trainer has finished in this epoch (a
        DataLoader prefetches, so the sampler's own position runs ahead of the trainer);
        without it the position of this iterator is used.
        """
        nxt = self._next if step is None else int(step)
        return {
            "plan_hash": self.plan.hash,
            "epoch": self.epoch,
            "step": nxt,
            "rank": self.rank,
            "world": self.world,
        }

    def load_state_dict(self, state: dict[str, int]) -> None:
        """Continue at `state` (O(1)); raises PlanError if it belongs to another plan."""
        self.plan.check_resume(int(state["plan_hash"]), int(state["epoch"]), int(state["step"]))
        self.epoch = int(state["epoch"])
        self._start = int(state["step"])
        self._next = self._start
