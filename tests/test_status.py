"""One status vocabulary: codes round-trip, words are unique, and every result speaks it."""

import json

import numpy as np
import torch
from hypothesis import given
from hypothesis import strategies as st

from pda import DiffusionPlanner, LateralGraph, Status
from sensorimotor.loop import simulate
from sensorimotor.maps.grid import GridMap
from sensorimotor.maps.planning import GridPlanner
from sensorimotor.models import AnalyticModel
from sensorimotor.plants import PointPlant
from sensorimotor.sds import SDS
from sensorimotor.tasks import Task


@given(st.lists(st.sampled_from(list(Status)), min_size=1, max_size=20))
def test_codes_round_trip(members):
    codes = torch.tensor([m.code for m in members])
    assert Status.decode(codes) == members
    assert Status.fill(members[0], 3).tolist() == [members[0].code] * 3


def test_words_are_unique_and_written_as_words():
    words = [str(s) for s in Status]
    assert len(set(words)) == len(words) == len(Status)
    assert json.loads(json.dumps({"status": Status.REACHED})) == {"status": "reached goal"}
    assert f"{Status.OUT_OF_TIME:>12s}" == " out of time"


def test_plans_grid_paths_and_runs_use_the_same_members():
    chain = LateralGraph(torch.tensor([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]), torch.tensor([[0, 1]]))
    plan = DiffusionPlanner(chain)(torch.tensor([[1.0, 0.0, 0.0]]), torch.tensor([[0.0, 0.0, 1.0]]))
    assert plan.statuses() == [Status.UNREACHABLE]  # node 2 is not connected
    free = np.ones((3, 5), bool)
    free[:, 2] = False
    [cut, ok] = GridPlanner(GridMap(free)).plan([(0, 0), (0, 0)], [(4, 0), (1, 2)])
    assert (cut.status, ok.status) == (Status.UNREACHABLE, Status.REACHED)
    run = simulate(
        PointPlant(),
        SDS(AnalyticModel(PointPlant()), gain=0.0),
        Task.reach([0.5, 0.0]),
        torch.tensor([[0.0, 0.0], [0.0, 0.9]]),
        duration=0.2,
    )
    assert run.status == [Status.OUT_OF_TIME, Status.OUT_OF_TIME]
    assert all(isinstance(s, Status) for s in run.status + run[0].to_dict()["plan_status"])
