"""What reaching among obstacles needs of a robot: its arms, its nominal model, its links.

:func:`chapter_arm` is the Lagrangian 3-joint arm of chapter §3.2 (its three arms batched in one plant);
:func:`mujoco_robot` is any MuJoCo model with 3 joints (one plant per arm, stepped by MuJoCo).
The links are the robot's capsules as segments ``(B, L, 2, 3)`` in metres; the scene gives them
its own radius (:class:`sensorimotor.scene.Scene`).

The arms: ``nominal``; ``perturbed``, the chapter's doubled masses (for a MuJoCo model, every
mass, inertia and rotor inertia doubled); ``grasp``, a payload picked up during the motion (the
chapter's ``M₂`` from 10 to ``grasp_mass`` kg; for a MuJoCo model the last moving body's mass
doubles, :func:`end_body`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import torch
from torch import Tensor

from pda import checks
from sensorimotor.plants import NOMINAL, PERTURBED, Arm, ArmParams, MujocoPlant, Plant, Scheduled
from sensorimotor.plants.mujoco import actuated_joints as mujoco_actuated_joints
from sensorimotor.scene import arm_links

ARMS = ("nominal", "perturbed", "grasp")


@dataclass(frozen=True)
class Robot:
    """A robot for :func:`sensorimotor.reach.reach`.

    Attributes:
        name: what the results call it.
        nominal: the plant the controllers model (computed torque's exact inverse).
        links: joint angles ``(B, n)`` → link segments ``(B, L, 2, 3)``, m.
        batches: ``(arm names, config)`` → ``[(plant, names)]``, the plants the runs drive, each
            holding the named arms in its rows.
        joint_names: ``(n,)`` for the pictures.
    """

    name: str
    nominal: Plant
    links: Callable[[Tensor], Tensor]
    batches: Callable[[list[str], float, float], list[tuple[Plant, list[str]]]]
    joint_names: tuple[str, ...]

    @property
    def dim(self) -> int:
        """``n``, the number of joints."""
        return self.nominal.state_dim // 2

    @property
    def reach(self) -> float:
        """The farthest any link point gets from the origin, m (the links' total length)."""
        segments = self.links(torch.zeros(1, self.dim, dtype=torch.float64))[0]
        return float((segments[:, 1] - segments[:, 0]).norm(dim=1).sum() + segments[0, 0].norm())


def _check_arms(names: list[str]) -> None:
    unknown = [n for n in names if n not in ARMS]
    if unknown:
        raise ValueError(f"unknown arm {unknown[0]!r}; choose one of {', '.join(ARMS)}")


def chapter_arm() -> Robot:
    """The Lagrangian 3-joint arm; its arms in one batched plant."""
    arm = Arm()  # kinematics only: the lengths are the same for every arm

    def batches(names: list[str], grasp_time: float, grasp_mass: float) -> list[tuple[Plant, list[str]]]:
        _check_arms(names)
        grasped = replace(NOMINAL, M2=grasp_mass)
        before = {"nominal": NOMINAL, "perturbed": PERTURBED, "grasp": NOMINAL}
        after = {"nominal": NOMINAL, "perturbed": PERTURBED, "grasp": grasped}
        phases = [(0.0, ArmParams.stack([before[n] for n in names]))]
        if "grasp" in names:
            phases.append((grasp_time, ArmParams.stack([after[n] for n in names])))
        return [(Scheduled(Arm(), tuple(phases)), list(names))]

    return Robot("arm", Arm(NOMINAL), lambda theta: arm_links(arm, theta), batches, ("base", "upper arm", "forearm"))


def mujoco_robot(plant: MujocoPlant) -> Robot:
    """A MuJoCo model as a robot: its capsule geoms on moving bodies are the links; one plant per arm
    (MuJoCo steps each, the grasping arm too)."""
    if not isinstance(plant, MujocoPlant):
        raise TypeError(f"mujoco_robot needs a MujocoPlant, got {type(plant).__name__}")
    capsules = capsule_geoms(plant)
    if not capsules:
        raise ValueError(f"{plant.name} has no capsule geoms on its moving bodies: reaching needs them as its links")

    def links(theta: Tensor) -> Tensor:
        return capsule_segments(plant, theta, capsules)

    def batches(names: list[str], grasp_time: float, grasp_mass: float) -> list[tuple[Plant, list[str]]]:
        _check_arms(names)
        model, last = plant.model, end_body(plant)
        heavy = plant.perturbed(payload={last: float(model.body(last).mass[0])})
        arms: dict[str, Plant] = {
            "nominal": plant,
            "perturbed": plant.perturbed(mass_scale=2.0, armature_scale=2.0),
            "grasp": Scheduled(plant, ((0.0, model), (grasp_time, heavy.model))),
        }
        return [(arms[n], [n]) for n in names]

    return Robot(plant.name, plant, links, batches, plant.joint_names)


def capsule_geoms(plant: MujocoPlant) -> list[int]:
    """The capsule geoms of the model's moving bodies (not welded to the world)."""
    import mujoco

    model = plant.model
    kind = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
    moving = model.body_weldid[model.geom_bodyid] != 0
    return [g for g in range(model.ngeom) if int(model.geom_type[g]) == kind and moving[g]]


def end_body(plant: MujocoPlant) -> str:
    """The last body an actuated joint moves (the end of the driven chain): where a grasp adds its payload."""

    model = plant.model
    driven = {model.joint(name).id for name in mujoco_actuated_joints(plant)}
    for b in range(model.nbody - 1, 0, -1):
        body = b
        while body > 0:
            first = model.body_jntadr[body]
            if any(j in driven for j in range(first, first + model.body_jntnum[body])):
                return model.body(b).name
            body = model.body_parentid[body]
    raise ValueError(f"{plant.name} has no body that an actuator moves")


def capsule_segments(plant: MujocoPlant, theta: Tensor, geoms: list[int]) -> Tensor:
    """The axes ``(B, L, 2, 3)`` of the capsule ``geoms`` at configurations ``theta (B, n)``
    (``mj_kinematics``; a capsule's axis is its frame's z, half-length ``size[1]``), each from the
    end nearer its body's frame (the joint) to the other."""
    import mujoco

    checks.as_batch("configurations theta", theta, plant.model.nq)
    model, x = plant.model, theta.detach().to("cpu", torch.float64).numpy()
    data = mujoco.MjData(model)
    centre, frame = np.empty((len(x), model.ngeom, 3)), np.empty((len(x), model.ngeom, 9))
    pivot = np.empty((len(x), model.nbody, 3))
    for b in range(len(x)):  # the kinematics row by row; the geometry below in one go
        data.qpos[:] = x[b]
        mujoco.mj_kinematics(model, data)
        centre[b], frame[b], pivot[b] = data.geom_xpos, data.geom_xmat, data.xpos
    half = model.geom_size[geoms, 1][None, :, None]
    axis = frame[:, geoms].reshape(len(x), len(geoms), 3, 3)[..., 2]
    a, z = centre[:, geoms] - half * axis, centre[:, geoms] + half * axis
    joint = pivot[:, model.geom_bodyid[geoms]]
    flip = (np.linalg.norm(z - joint, axis=2) < np.linalg.norm(a - joint, axis=2))[..., None]
    out = np.stack([np.where(flip, z, a), np.where(flip, a, z)], axis=2)
    return theta.new_tensor(out).to(torch.float64)
