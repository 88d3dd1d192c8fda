"""The one status vocabulary of the library: plans, grid paths, closed-loop runs, replanning walks.

Every outcome is a :class:`Status`, a ``str`` (it compares equal to its word and is written to JSON
as it). Batched results keep statuses as ``long`` tensors of :attr:`Status.code`; ``Status.decode``
turns them back into members.

>>> Status.REACHED == "reached goal", Status.UNREACHABLE.code
(True, 1)
>>> Status.decode(torch.tensor([0, 2]))
[<Status.OK: 'ok'>, <Status.NOT_CONVERGED: 'did not converge'>]
"""

from __future__ import annotations

import enum

import torch
from torch import Tensor


class Status(enum.StrEnum):
    """The outcome of a plan, a path, a run or a walk."""

    OK = "ok"  #: a plan whose map converged and whose goal is reachable
    UNREACHABLE = "unreachable"  #: no free path joins start and goal
    NOT_CONVERGED = "did not converge"  #: spreading stopped at its sweep limit above the tolerance
    RUNNING = "running"  #: a run or walk still under way
    REACHED = "reached goal"  #: the plant, path or walker got to the goal
    STUCK = "stuck"  #: a descent stopped short of the goal (a local minimum of the map)
    LEFT = "left the state space"  #: the plant crossed the state space's boundary
    COLLISION = "collision"  #: the plant (or a planned path) went into an obstacle
    OUT_OF_TIME = "out of time"  #: the run or walk used up its time or steps

    @property
    def code(self) -> int:
        """The member's integer code in status tensors (its position in the enum)."""
        return _CODES[self]

    @classmethod
    def decode(cls, codes: Tensor) -> list[Status]:
        """The members of a ``(B,)`` tensor of codes."""
        members = list(cls)
        return [members[int(c)] for c in codes.reshape(-1).tolist()]

    @classmethod
    def fill(cls, status: Status, batch: int, device: torch.device | str | None = None) -> Tensor:
        """A ``(batch,)`` ``long`` tensor of ``status``'s code."""
        return torch.full((batch,), status.code, dtype=torch.long, device=device)


_CODES = {member: i for i, member in enumerate(Status)}
