"""The Gymnasium environments: the checker, seeding, clipping, and SDS driving them."""

import warnings

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import sensorimotor.environments  # noqa: F401  (registers the environments)
from sensorimotor.models import AnalyticModel
from sensorimotor.plants.arm import NOMINAL, PERTURBED, Arm
from sensorimotor.sds import SDS
from sensorimotor.tasks import Task

IDS = ["sensorimotor/Bioreactor-v0", "sensorimotor/Arm3-v0"]


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_checker_passes(env_id):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(gymnasium.make(env_id).unwrapped)
    # the one recommendation we decline: actions stay in physical units, not [-1, 1]
    others = [str(w.message) for w in caught if "symmetric and normalized" not in str(w.message)]
    assert others == []


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_rollout_and_clipping(env_id):
    def rollout(seed):
        env = gymnasium.make(env_id)
        env.action_space.seed(seed)
        obs = [env.reset(seed=seed)[0]]
        for _ in range(5):
            obs.append(env.step(env.action_space.sample())[0])
        return np.array(obs)

    assert np.array_equal(rollout(4), rollout(4)) and not np.array_equal(rollout(4), rollout(5))
    env = gymnasium.make(env_id).unwrapped
    env.reset(seed=0)
    state = env.state.clone()
    beyond = env.step(env.action_space.high * 10)[0]
    env.state = state
    env.steps = 0
    assert np.array_equal(beyond, env.step(env.action_space.high)[0])


def test_sds_drives_the_arm_environment_to_the_goal():
    env = gymnasium.make("sensorimotor/Arm3-v0", params=PERTURBED)
    obs, _ = env.reset(seed=0)
    controller = SDS(AnalyticModel(Arm(NOMINAL.scaled(0.9)), simplified=True), gain=30.0, differencing=0.3)
    task = Task.reach([0.1044, 1.1156, 0.6828], gain=2.0, acceleration_gain=8.0)
    state = controller.start(1)
    for _ in range(1000):
        out = controller(torch.from_numpy(obs)[None], 0.01, task, state)
        state = out.state
        obs, reward, terminated, truncated, info = env.step(out.u[0].numpy())
        if terminated or truncated:
            break
    assert terminated and not info["left_state_space"] and env.unwrapped.steps * 0.01 < 3.0
    assert -reward < 0.05


def test_leaving_the_state_space_terminates():
    env = gymnasium.make("sensorimotor/Arm3-v0").unwrapped
    env.reset(seed=0)
    for _ in range(300):
        obs, _, terminated, _, info = env.step(np.array([600.0, 600.0, -600.0]))
        if terminated:
            break
    assert terminated and info["left_state_space"] and env.observation_space.contains(obs)


def test_bad_settings():
    with pytest.raises(ValueError, match="need period > 0"):
        gymnasium.make("sensorimotor/Bioreactor-v0", period=0.0)
