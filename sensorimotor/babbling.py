"""Motor babbling: experience samples ``(q, u, q′)`` from any plant (1997 paper §5.1).

Positions are drawn uniformly over the state space (or follow a random walk), commands uniformly
over the control box, and the plant makes one step of ``duration`` seconds with the command held.
Samples whose next position leaves the state space are dropped and drawn again, so every sample
is a movement the retina can see (if fewer than 1% stay inside, babbling stops with an error).
All draws come from the given seeded generator.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import torch
from torch import Tensor

from sensorimotor.plants import Plant


@dataclass
class Babbling:
    """Where and how to babble.

    Attributes:
        duration: seconds of plant motion per sample (``0.2`` at speed 1 is two pixels of 20×20).
        control: commands are drawn from ``[-control, control]^m``.
        walk: follow a random walk (each sample starts where the last one ended) instead of
            drawing every start position afresh.
        substeps: plant integration steps per sample.
    """

    duration: float = 0.2
    control: float = 1.0
    walk: bool = False
    substeps: int = 1

    def __post_init__(self):
        if not (0 < self.duration < float("inf") and 0 < self.control < float("inf")):
            raise ValueError(f"duration and control must be positive and finite, got {self.duration}, {self.control}")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ValueError(f"substeps must be a positive integer, got {self.substeps}")


def babble(
    plant: Plant, samples: int, generator: torch.Generator, batch: int = 4096, how: Babbling | None = None,
    dtype: torch.dtype = torch.float32,
) -> Iterator[tuple[Tensor, Tensor, Tensor]]:  # fmt: skip
    """Yield batches ``(q (b, n), u (b, m), q′ (b, n))``, ``samples`` in all, ``b ≤ batch``."""
    if not (isinstance(samples, int) and samples > 0 and isinstance(batch, int) and batch > 0):
        raise ValueError(f"samples and batch must be positive integers, got {samples} and {batch}")
    how = how or Babbling()
    low, high = plant.low.to(dtype), plant.high.to(dtype)
    dt = how.duration / how.substeps

    def positions(n: int) -> Tensor:
        return low + (high - low) * torch.rand(n, plant.state_dim, generator=generator, dtype=dtype)

    walkers = positions(batch) if how.walk else None
    done = drawn = 0
    while done < samples:
        if drawn >= 10 * batch and done < 0.01 * drawn:
            raise ValueError(
                f"babbling: {done} of {drawn} movements stayed inside the state space; shorten the duration "
                f"({how.duration} s) or the control range ({how.control})"
            )
        n = min(batch, samples - done)
        q = walkers[:n].clone() if walkers is not None else positions(n)
        u = how.control * (2 * torch.rand(n, plant.control_dim, generator=generator, dtype=dtype) - 1)
        moved = q
        for s in range(how.substeps):
            moved = plant.step(s * dt, moved, u, dt)
        inside = plant.contains(moved)
        drawn += n
        if walkers is not None:  # walkers that would leave start afresh somewhere else
            walkers[:n] = torch.where(inside[:, None], moved, positions(n))
        if not bool(inside.all()):  # an index, not a mask: boolean indexing waits for every thread
            keep = inside.nonzero().squeeze(1)
            q, u, moved = (x.index_select(0, keep) for x in (q, u, moved))
        if len(q):
            done += len(q)
            yield q, u, moved
