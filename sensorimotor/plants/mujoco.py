"""Any MuJoCo model as a plant (needs ``pip install 'pda-neurocontrol[mujoco]'``).

The state is ``q = (qpos, qvel)`` of the model's hinge and slide joints (``nq = nv = n``), the
controls ``u`` are the actuators' inputs (``ctrl``, clipped to ``ctrlrange`` by MuJoCo where the
model limits them). As a mechanical plant its controls act on the accelerations, rows ``n … 2n``
of ``q̇``, like :class:`~sensorimotor.plants.arm.Arm`'s torques, so SDS, :func:`~sensorimotor.loop.simulate`,
sign-properness and joint-space babbling use it unchanged.

* :meth:`MujocoPlant.step` is MuJoCo's own step (``mj_step``, the model's integrator and timestep):
  a loop for a few rows, :func:`mujoco.rollout.rollout` for more, on every thread for many
  (``tests/benchmarks/bench_mujoco.py``);
* :meth:`~MujocoPlant.dynamics` is ``(qvel, qacc)`` from ``mj_forward``;
* :meth:`~MujocoPlant.inverse` solves ``mj_inverse``'s generalised forces for the controls:
  with ``R (m, n)`` the actuator moments and an actuator force ``gain · u + bias`` (``gaintype``
  fixed, ``biastype`` none or affine), ``Rᵀ (gain · u + bias) = qfrc_inverse``, exactly where the
  model is fully actuated, in the least-squares sense otherwise;
* :meth:`~MujocoPlant.simplified_inverse` is the same at zero speed, ``φ₀(q, q̈) = M(q) q̈ + G(q)``
  (chapter §3.2): only the configuration matters;
* :meth:`~MujocoPlant.control_matrix` is ``∂q̈/∂u = M⁻¹ Rᵀ diag(gain) (B, n, m)``.

The state space is each joint's ``range`` (also when the model does not enforce it,
``limited="false"``; a hinge without one gets ``[−π, π]``) and ``|qvel| ≤ max_speed``.

**A wrong model of any robot** is :meth:`MujocoPlant.perturbed`: masses and inertias scaled,
rotor inertias (``armature``) and damping scaled, point payloads added to bodies (the combined
body's centre of mass and inertia follow the parallel-axis theorem). It edits a copy of the
compiled model, so the true plant and its wrong model keep the same structure.

Example:
    >>> plant = MujocoPlant.from_xml(ARM_XML)
    >>> plant.joint_names, plant.actuator_names
    (('base', 'shoulder', 'elbow'), ('base', 'shoulder', 'forearm_elevation'))
"""

from __future__ import annotations

import math
import numbers
import os
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import fields
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from torch import Tensor

from pda import checks
from sensorimotor.plants.arm import NOMINAL, ArmParams
from sensorimotor.plants.base import Plant
from sensorimotor.plants.coordinates import LinearCoordinates

#: The chapter's 3-joint arm as an MJCF file (relative joints; see the file's header).
ARM_XML = Path(str(resources.files("sensorimotor") / "data" / "models" / "arm.xml"))

_INTEGRATORS = ("euler", "rk4", "implicit", "implicitfast")
# measured by tests/benchmarks/bench_mujoco.py on 2 cores: a Python loop of mj_step wins below 8 rows,
# rollout on one thread from 8, on every thread from 32 (1.6×) to 64 rows (1.9×)
_LOOPED_ROWS, _THREADED_ROWS = 8, 64
_CACHED = 12  # per-model scratch entries kept (data, integrator variants, actuator constants)
#: which joints to keep: all (None), these names, or "actuated"
Joints = Sequence[str] | Literal["actuated"] | None


def _mujoco():
    try:
        import mujoco
        import mujoco.rollout  # noqa: F401  (a submodule, imported for the batched step)
    except ImportError as err:
        raise ImportError("MuJoCo plants need the mujoco package: pip install 'pda-neurocontrol[mujoco]'") from err
    return mujoco


def _one_line(err: Exception) -> str:
    return " ".join(str(err).split())


class MujocoPlant(Plant):
    """A MuJoCo model as a batched mechanical plant on ``q = (qpos, qvel) (B, 2n)``, controls ``(B, m)``.

    Build it with :meth:`from_xml` or :meth:`from_gymnasium`; the constructor takes a compiled model.

    Args:
        model: a ``mujoco.MjModel`` with hinge and slide joints only and at least one actuator.
        max_speed: the state space's bound on every joint speed (rad/s or m/s).
        threads: MuJoCo threads of the batched step (default: up to 2, never more than the CPUs).

    Attributes:
        model: the compiled model (``params``, the default of every query, is the same model).
        joint_names: ``(n,)`` the joints, in state order.
        actuator_names: ``(m,)`` the actuators, in control order.
        ctrl_low, ctrl_high: ``(m,)`` the control ranges (``±inf`` where unlimited).
        name: the model's name, or the name it was built from (:meth:`from_name`).
    """

    joint_names: tuple[str, ...]

    def __init__(self, model: Any, *, max_speed: float = 20.0, threads: int | None = None):
        mujoco = _mujoco()
        if not isinstance(model, mujoco.MjModel):
            raise TypeError(f"model must be a mujoco.MjModel, got {type(model).__name__}")
        if not 0 < max_speed < math.inf:
            raise ValueError(f"max_speed must be positive and finite, got {max_speed}")
        if threads is not None and not (isinstance(threads, int) and threads >= 1):
            raise ValueError(f"threads must be a positive integer or None, got {threads!r}")
        _check_model(mujoco, model)
        self.model = self.params = model
        n = model.nq
        self.state_dim, self.control_dim, self.actuated = 2 * n, model.nu, slice(n, 2 * n)
        self.joint_names = tuple(model.joint(j).name or f"joint{j}" for j in range(model.njnt))
        self.actuator_names = tuple(model.actuator(a).name or f"actuator{a}" for a in range(model.nu))
        box = []
        for j in range(model.njnt):
            j_low, j_high = (float(x) for x in model.jnt_range[j])
            if j_low >= j_high:
                if int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_SLIDE):
                    raise ValueError(
                        f'slide joint {self.joint_names[j]!r} has no range: give it range="LOW HIGH" in the model '
                        "(the state space must be bounded)"
                    )
                j_low, j_high = -math.pi, math.pi
            box.append((j_low, j_high))
        low = torch.tensor([lo for lo, _ in box] + [-max_speed] * n, dtype=torch.float64)
        high = torch.tensor([hi for _, hi in box] + [max_speed] * n, dtype=torch.float64)
        self.low, self.high = low, high
        limited = model.actuator_ctrllimited.astype(bool)
        self.ctrl_low = torch.tensor(np.where(limited, model.actuator_ctrlrange[:, 0], -np.inf))
        self.ctrl_high = torch.tensor(np.where(limited, model.actuator_ctrlrange[:, 1], np.inf))
        self.max_speed = max_speed
        self.name = model.names[: model.names.index(b"\0")].decode() or "model"  # from_name sets the CLI's name
        self.threads = threads or max(1, min(2, os.cpu_count() or 1))
        # per model: MjData scratch, integrator variants, actuator constants (see _cached)
        self._cache: OrderedDict[tuple[int, str], tuple[Any, Any]] = OrderedDict()

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_xml(cls, source: str | os.PathLike, *, joints: Joints = None, max_speed: float = 20.0) -> MujocoPlant:
        """The plant of an MJCF model: a file path, or the XML text itself (a string holding ``<mujoco``).

        Args:
            source: the MJCF file's path, or its XML text.
            joints: keep only these joints (by name); the others are removed, their bodies welded
                at the model's reference pose (e.g. Reacher's target). ``"actuated"`` keeps the
                joints some actuator drives (at the reference pose).
            max_speed: see the class.

        Raises:
            FileNotFoundError: no such file.
            ValueError: a malformed model, an unknown joint name, an unsupported joint or actuator.
        """
        mujoco = _mujoco()
        text = isinstance(source, str) and "<mujoco" in source
        try:
            found = text or Path(source).is_file()
        except (OSError, TypeError):  # not a path at all (too long, a number)
            found = False
        if not found:
            raise FileNotFoundError(f"no MJCF file at {str(source)[:200]} (give a path, or XML text holding <mujoco>)")
        try:
            spec = mujoco.MjSpec.from_string(source) if text else mujoco.MjSpec.from_file(str(source))
            if joints == "actuated":
                joints = _actuated_joints(mujoco, spec.copy().compile())
            if joints is not None:
                _keep_joints(mujoco, spec, joints)
            model = spec.compile()
        except ValueError as err:
            where = "the MJCF text" if text else str(source)
            raise ValueError(f"{where}: {_one_line(err)}") from None
        return cls(model, max_speed=max_speed)

    @classmethod
    def from_name(cls, name: str, *, joints: Joints = None) -> MujocoPlant:
        """The plant a command line names: ``mujoco:FILE.xml`` (``mujoco:arm`` is the shipped
        :data:`ARM_XML`) or ``gym:ENV_ID`` (a Gymnasium MuJoCo environment's model)."""
        kind, sep, rest = name.partition(":")
        if not sep or kind not in ("mujoco", "gym") or not rest:
            raise ValueError(f"{name!r}: a MuJoCo plant is named mujoco:FILE.xml, mujoco:arm or gym:ENV_ID")
        if kind == "gym":
            plant = cls.from_gymnasium(rest, joints=joints)
        else:
            plant = cls.from_xml(ARM_XML if rest == "arm" else rest, joints=joints)
        plant.name = name
        return plant

    @classmethod
    def from_gymnasium(cls, env_id: str, *, joints: Joints = None, max_speed: float = 20.0) -> MujocoPlant:
        """The plant of the model inside a Gymnasium MuJoCo environment, e.g. ``"Reacher-v5"``
        (``joints=("joint0", "joint1")`` keeps Reacher's arm and fixes its target)."""
        try:
            import gymnasium
        except ImportError as err:
            raise ImportError("from_gymnasium needs gymnasium: pip install 'pda-neurocontrol[mujoco]'") from err
        try:
            env = gymnasium.make(env_id)
        except gymnasium.error.Error as err:
            raise ValueError(f"Gymnasium has no environment {env_id!r}: {_one_line(err)}") from None
        except ImportError as err:
            missing = err.name or "a package"
            raise ImportError(f"{env_id} needs {missing}: pip install 'pda-neurocontrol[mujoco]'") from err
        path = getattr(env.unwrapped, "fullpath", None)
        env.close()
        if path is None:
            raise ValueError(f"{env_id!r} is not a MuJoCo environment (it has no model file)")
        return cls.from_xml(path, joints=joints, max_speed=max_speed)

    def perturbed(
        self,
        *,
        mass_scale: float = 1.0,
        armature_scale: float = 1.0,
        damping_scale: float = 1.0,
        payload: Mapping[str, float | tuple[float, Sequence[float]]] | None = None,
    ) -> MujocoPlant:
        """A wrong model (or a changed robot): a copy with every body's mass and inertia times
        ``mass_scale``, rotor inertias times ``armature_scale``, joint and tendon damping times
        ``damping_scale``, and point masses added: ``payload[body]`` is a mass in kg (placed at the
        body's centre of mass) or ``(kg, (x, y, z))``, the point in the body's frame, in metres. The
        combined body's centre of mass, inertia (parallel-axis theorem) and principal axes follow.

        Raises:
            ValueError: a factor that is not positive and finite, an unknown body, a negative payload.
        """
        mujoco = _mujoco()
        for name, factor in (("mass_scale", mass_scale), ("armature_scale", armature_scale),
                             ("damping_scale", damping_scale)):  # fmt: skip
            if not (_real(factor) and 0 < factor < math.inf):
                raise ValueError(f"{name} must be a positive finite number, got {factor!r}")
        model = self.model.__copy__()
        model.body_mass[1:] *= mass_scale
        model.body_inertia[1:] *= mass_scale
        model.dof_armature[:] *= armature_scale
        model.dof_damping[:] *= damping_scale
        model.tendon_damping[:] *= damping_scale
        bodies = [model.body(b).name for b in range(model.nbody)]
        for body, load in (payload or {}).items():
            if body not in bodies[1:]:
                raise ValueError(f"no body {body!r} to carry a payload; the model's bodies are {', '.join(bodies[1:])}")
            mass, at = _payload(body, load, model.body_ipos[bodies.index(body)])
            _add_point_mass(mujoco, model, bodies.index(body), mass, at)
        mujoco.mj_setConst(model, mujoco.MjData(model))
        plant = MujocoPlant(model, max_speed=self.max_speed, threads=self.threads)
        plant.name = f"{self.name} (perturbed)"
        return plant

    # ------------------------------------------------------------------ queries

    def dynamics(self, t: float, q: Tensor, u: Tensor, params: Any = None) -> Tensor:
        """``q̇ = (qvel, qacc) (B, 2n)`` from ``mj_forward`` for ``q (B, 2n)``, controls ``u (B, m)``."""
        x, c = self._pair(q, u, "controls u", self.control_dim)
        model, n = self._model(params), self.model.nq
        mujoco = _mujoco()
        qacc = np.empty((len(x), n))
        data = self._data(model)
        for b in range(len(x)):
            data.qpos[:], data.qvel[:], data.ctrl[:] = x[b, :n], x[b, n:], c[b]
            mujoco.mj_forward(model, data)
            qacc[b] = data.qacc
        return q.new_tensor(np.concatenate([x[:, n:], qacc], axis=1))

    def inverse(self, q: Tensor, qdot: Tensor, params: Any = None) -> Tensor:
        """The exact inverse: controls ``(B, m)`` giving the accelerations ``qdot[:, n:]`` at ``q (B, 2n)``
        (``mj_inverse``; least squares where the actuators cannot produce every force)."""
        return self._inverse(q, qdot, params, at_rest=False)

    def simplified_inverse(self, q: Tensor, qdot: Tensor, params: Any = None) -> Tensor:
        """``φ₀(q, q̈) = M(q) q̈ + G(q)`` as controls ``(B, m)``: the inverse at zero speed (Coriolis
        forces and damping left out; joint springs and active constraints, which the configuration
        alone sets, stay in), from the configuration ``q[:, :n]`` and ``q̈ = qdot[:, n:]``."""
        return self._inverse(q, qdot, params, at_rest=True)

    def control_matrix(self, q: Tensor, params: Any = None) -> Tensor:
        """``∂q̈/∂u = M(q)⁻¹ Rᵀ diag(gain) (B, n, m)``."""
        mass, force = self._mechanics(q, params, with_speed=True)
        return q.new_tensor(np.linalg.solve(mass, force))

    def inertia(self, q: Tensor, params: Any = None) -> Tensor:
        """The joint-space inertia matrix ``M(qpos) (B, n, n)`` (armature included) for states ``q (B, 2n)``."""
        return q.new_tensor(self._mechanics(q, params, with_speed=False)[0])

    def bias(self, q: Tensor, params: Any = None) -> Tensor:
        """``qfrc_bias (B, n)``: Coriolis, centripetal and gravity forces at states ``q (B, 2n)``
        (passive forces such as damping are not in it)."""
        mujoco = _mujoco()
        x = _rows("state q", q, self.state_dim)
        model, n = self._model(params), self.model.nq
        data, out = self._data(model), np.empty((len(x), n))
        for b in range(len(x)):
            data.qpos[:], data.qvel[:] = x[b, :n], x[b, n:]
            mujoco.mj_forward(model, data)
            out[b] = data.qfrc_bias
        return q.new_tensor(out)

    def step(self, t: float, q: Tensor, u: Tensor, dt: float, params: Any = None, method: str | None = None) -> Tensor:
        """``dt / timestep`` MuJoCo steps from ``q (B, 2n)`` with ``u (B, m)`` held, batched over rows.

        ``method`` None uses the model's integrator; ``"euler"`` (MuJoCo's semi-implicit Euler),
        ``"rk4"``, ``"implicit"`` or ``"implicitfast"`` override it.

        Raises:
            ValueError: ``dt`` is not a positive whole multiple of the model's timestep, an unknown method.
        """
        mujoco = _mujoco()
        x, c = self._pair(q, u, "controls u", self.control_dim)
        model = self._variant(self._model(params), method)
        h = float(model.opt.timestep)
        if not 0 < dt < math.inf:
            raise ValueError(f"dt must be a positive number of seconds, got {dt}")
        steps = round(dt / h)
        if steps < 1 or abs(steps * h - dt) > 1e-9 * max(1.0, dt):
            raise ValueError(f"dt = {dt:g} s must be a positive whole multiple of the model's timestep {h:g} s")
        n = self.model.nq
        datas = self._datas_of(model)
        if len(x) < _LOOPED_ROWS:
            out, data = np.empty_like(x), datas[0]
            for b in range(len(x)):
                mujoco.mj_resetData(model, data)  # no warm start or time carried over, as in a rollout
                data.qpos[:], data.qvel[:], data.ctrl[:] = x[b, :n], x[b, n:], c[b]
                for _ in range(steps):
                    mujoco.mj_step(model, data)
                out[b, :n], out[b, n:] = data.qpos, data.qvel
            return q.new_tensor(out)
        state = np.zeros((len(x), mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)))
        state[:, 1 : 1 + n], state[:, 1 + n : 1 + 2 * n] = x[:, :n], x[:, n:]  # (time, qpos, qvel)
        control = np.repeat(c[:, None], steps, axis=1)
        threads = datas if len(x) >= _THREADED_ROWS else datas[:1]
        rolled, _ = mujoco.rollout.rollout(model, threads, state, control)
        return q.new_tensor(rolled[:, -1, 1 : 1 + 2 * n])

    def body_positions(self, theta: Tensor, params: Any = None) -> Tensor:
        """World positions ``(B, nbody − 1, 3)`` of every body's frame (``mj_kinematics``) at
        configurations ``theta (B, n)``: the robot's kinematic chain."""
        mujoco = _mujoco()
        x = _rows("configurations theta", theta, self.model.nq)
        model = self._model(params)
        data, out = self._data(model), np.empty((len(x), model.nbody - 1, 3))
        for b in range(len(x)):
            data.qpos[:] = x[b]
            mujoco.mj_kinematics(model, data)
            out[b] = data.xpos[1:]
        return theta.new_tensor(out)

    def __repr__(self) -> str:
        return f"MujocoPlant({self.name!r}, joints={list(self.joint_names)}, actuators={list(self.actuator_names)})"

    # ------------------------------------------------------------------ internals

    def _pair(self, q: Tensor, x: Tensor, name: str, width: int) -> tuple[np.ndarray, np.ndarray]:
        """States ``q (B, 2n)`` and ``x (B, width)``, checked, as float64 arrays."""
        a, b = _rows("state q", q, self.state_dim), _rows(name, x, width)
        if len(b) != len(a):
            raise ValueError(f"{name} has {len(b)} rows, the states {len(a)}")
        return a, b

    def _model(self, params: Any) -> Any:
        """The model a query runs on: ``params`` (checked to be a model of the same structure) or the plant's."""
        if params is None:
            return self.model
        if not isinstance(params, _mujoco().MjModel):
            raise TypeError(f"params of a MujocoPlant must be a mujoco.MjModel, got {type(params).__name__}")
        if (params.nq, params.nv, params.nu) != (self.model.nq, self.model.nv, self.model.nu):
            theirs, ours = f"{params.nq} joints and {params.nu} actuators", f"{self.model.nq} and {self.model.nu}"
            raise ValueError(f"params has {theirs}, the plant {ours}")
        return params

    def _cached(self, model: Any, what: str, make: Callable[[], Any]) -> Any:
        """``make()`` for ``model``, kept for the last few models used. An entry holds its model, so
        the id cannot be reused while it is cached. Models are not to be changed in place once a
        plant uses them (:meth:`perturbed` makes changed copies)."""
        key = (id(model), what)
        if key in self._cache:
            self._cache.move_to_end(key)
        else:
            self._cache[key] = (model, make())
            while len(self._cache) > _CACHED:
                self._cache.popitem(last=False)
        return self._cache[key][1]

    def _data(self, model: Any) -> Any:
        return self._datas_of(model)[0]

    def _datas_of(self, model: Any) -> list:
        """Scratch ``MjData`` of ``model``, one per thread."""
        return self._cached(model, "data", lambda: [_mujoco().MjData(model) for _ in range(self.threads)])

    def _variant(self, model: Any, method: str | None) -> Any:
        if method is None:
            return model
        mujoco = _mujoco()
        if method not in _INTEGRATORS:
            raise ValueError(f"unknown integrator {method!r}; choose one of {', '.join(_INTEGRATORS)} (or None)")
        kind = getattr(mujoco.mjtIntegrator, f"mjINT_{method.upper()}")
        if int(model.opt.integrator) == int(kind):
            return model

        def copy() -> Any:
            variant = model.__copy__()
            variant.opt.integrator = kind
            return variant

        return self._cached(model, method, copy)

    def _actuators(self, model: Any) -> tuple:
        """The actuator constants of ``model`` (:func:`_actuator_constants`), computed once per model."""
        return self._cached(model, "actuators", lambda: _actuator_constants(_mujoco(), model))

    @staticmethod
    def _actuation(model: Any, data: Any, constants: tuple) -> tuple[np.ndarray, np.ndarray | None]:
        """``Rᵀ diag(gain) (n, m)`` and the control-free force ``Rᵀ bias (n,)`` (None: no bias) at
        ``data``'s state, from the model's actuator ``constants`` (:meth:`_actuators`)."""
        gain, bias, constant = constants
        if constant is not None and bias is None:
            return constant, None
        moment = np.zeros((model.nu, model.nv))
        _mujoco().mju_sparse2dense(moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr,
                                   data.moment_colind)  # fmt: skip
        free = None if bias is None else moment.T @ (bias[:, 0] + bias[:, 1] * data.actuator_length
                                                     + bias[:, 2] * data.actuator_velocity)  # fmt: skip
        return moment.T * gain, free

    def _mechanics(self, q: Tensor, params: Any, with_speed: bool) -> tuple[np.ndarray, np.ndarray]:
        """``M (B, n, n)`` and ``Rᵀ diag(gain) (B, n, m)`` at states ``q (B, 2n)``."""
        mujoco = _mujoco()
        x = _rows("state q", q, self.state_dim)
        model, n = self._model(params), self.model.nq
        data, constants = self._data(model), self._actuators(model)
        mass, force = np.empty((len(x), n, n)), np.empty((len(x), n, model.nu))
        for b in range(len(x)):
            data.qpos[:], data.qvel[:] = x[b, :n], x[b, n:] if with_speed else 0.0
            mujoco.mj_forward(model, data)
            mujoco.mj_fullM(model, data, mass[b])
            force[b] = self._actuation(model, data, constants)[0]
        return mass, force

    def _inverse(self, q: Tensor, qdot: Tensor, params: Any, at_rest: bool) -> Tensor:
        mujoco = _mujoco()
        x, acc = self._pair(q, qdot, "qdot", self.state_dim)
        model, n = self._model(params), self.model.nq
        acc = acc[:, n:]
        data, constants = self._data(model), self._actuators(model)
        force, needed = np.empty((len(x), n, model.nu)), np.empty((len(x), n))
        for b in range(len(x)):
            data.qpos[:], data.qvel[:], data.qacc[:] = x[b, :n], 0.0 if at_rest else x[b, n:], acc[b]
            mujoco.mj_inverse(model, data)
            force[b], free = self._actuation(model, data, constants)
            needed[b] = data.qfrc_inverse if free is None else data.qfrc_inverse - free
        return q.new_tensor(_controls(force, needed))


def _actuator_constants(mujoco, model) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """The actuators' gains ``(m,)``, bias parameters ``(m, 3)`` (None when no actuator has a bias),
    and ``Rᵀ diag(gain) (n, m)`` when every transmission is a joint or a fixed tendon (else None)."""
    gain = model.actuator_gainprm[:, 0].copy()
    biased = (model.actuator_biastype != int(mujoco.mjtBias.mjBIAS_NONE)).any()
    bias = model.actuator_biasprm[:, :3].copy() if biased else None
    joint, tendon = int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_TENDON)

    def fixed_tendon(t: int) -> bool:  # a tendon of joints only: its moment does not depend on the pose
        wraps = range(model.tendon_adr[t], model.tendon_adr[t] + model.tendon_num[t])
        return all(int(model.wrap_type[w]) == int(mujoco.mjtWrap.mjWRAP_JOINT) for w in wraps)

    kinds = [(int(model.actuator_trntype[a]), int(model.actuator_trnid[a, 0])) for a in range(model.nu)]
    fixed = all(kind == joint or (kind == tendon and fixed_tendon(target)) for kind, target in kinds)
    constant = None
    if fixed:
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        moment = np.zeros((model.nu, model.nv))
        mujoco.mju_sparse2dense(moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr,
                                data.moment_colind)  # fmt: skip
        constant = moment.T * gain
    return gain, bias, constant


def _controls(force: np.ndarray, needed: np.ndarray) -> np.ndarray:
    """``u (B, m)`` with ``force (B, n, m) @ u = needed (B, n)``: solved where square and regular, in
    the least-squares sense (pseudo-inverse) otherwise."""
    if force.shape[1] == force.shape[2]:
        try:
            return np.linalg.solve(force, needed[..., None])[..., 0]
        except np.linalg.LinAlgError:
            pass
    return (np.linalg.pinv(force) @ needed[..., None])[..., 0]


def mujoco_arm(params: ArmParams = NOMINAL, *, max_speed: float = 20.0) -> MujocoPlant:
    """The shipped MJCF arm (:data:`ARM_XML`) with the constants ``params`` of the Lagrangian
    :class:`~sensorimotor.plants.arm.Arm` (numbers, not per-plant tensors): base inertia, point
    masses, link lengths, friction, gravity. Its states are in relative joint angles
    (:func:`sensorimotor.plants.arm.relative`; :func:`in_chapter_angles` gives the chapter's), its
    torques the chapter's."""
    mujoco = _mujoco()
    if not isinstance(params, ArmParams) or any(isinstance(getattr(params, f.name), Tensor) for f in fields(params)):
        raise ValueError("mujoco_arm needs one ArmParams of numbers (one model per parameter set)")
    p = params
    spec = mujoco.MjSpec.from_file(str(ARM_XML))
    spec.option.gravity = [0.0, 0.0, -p.g]
    spec.body("base").inertia = [p.J / 2, p.J / 2, p.J]
    upper, forearm = spec.body("upper_arm"), spec.body("forearm")
    upper.mass, upper.ipos = p.M1, [p.L1, 0.0, 0.0]
    forearm.mass, forearm.ipos, forearm.pos = p.M2, [p.L2, 0.0, 0.0], [p.L1, 0.0, 0.0]
    spec.geom("upper_arm").fromto = [0.0, 0.0, 0.0, p.L1, 0.0, 0.0]
    spec.geom("forearm").fromto = [0.0, 0.0, 0.0, p.L2, 0.0, 0.0]
    spec.site("end").pos = [p.L2, 0.0, 0.0]
    for element in (spec.joint("base"), spec.joint("shoulder"), spec.tendon("forearm_elevation")):
        element.damping = [p.k, 0.0, 0.0]  # linear damping (MuJoCo's higher-order terms 0)
    return MujocoPlant(spec.compile(), max_speed=max_speed)


def in_chapter_angles(plant: MujocoPlant) -> LinearCoordinates:
    """The MJCF arm (:func:`mujoco_arm`) in the chapter's absolute elevations, ``θ = (φ₁, φ₂, φ₂ + φ₃)``,
    on the chapter's state space ``[−π, π]³ × [−max_speed, max_speed]³``: a drop-in for
    :class:`~sensorimotor.plants.arm.Arm` that MuJoCo steps."""
    if plant.joint_names != ("base", "shoulder", "elbow"):
        raise ValueError(f"in_chapter_angles takes the MJCF arm (joints base, shoulder, elbow), got {plant!r}")
    matrix = torch.tensor([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 1.0, 1.0]], dtype=torch.float64)
    high = torch.tensor([math.pi] * 3 + [plant.max_speed] * 3, dtype=torch.float64)
    return LinearCoordinates(plant, matrix, -high, high)


def _rows(name: str, x: Tensor, width: int) -> np.ndarray:
    """``x (B, width)`` checked (shape, finite) and as a float64 array: one conversion, then numpy."""
    checks.shaped(name, x, width)
    out = x.detach().to("cpu", torch.float64).numpy()
    finite = np.isfinite(out).all(axis=1)
    if not finite.all():
        row = int(np.flatnonzero(~finite)[0])
        raise ValueError(f"{name} contains NaN or infinite values (first in row {row}: {out[row].tolist()})")
    return out


def _check_model(mujoco, model) -> None:
    """Refuse what the plant cannot represent, naming the element and what is supported."""
    supported = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    for j in range(model.njnt):
        if int(model.jnt_type[j]) not in supported:
            kind = mujoco.mjtJoint(model.jnt_type[j]).name.removeprefix("mjJNT_").lower()
            raise ValueError(
                f"joint {model.joint(j).name or j!r} is a {kind} joint; MujocoPlant supports hinge and slide joints "
                "only (remove it, or keep the others with joints=[...])"
            )
    if model.nu == 0:
        raise ValueError("the model has no actuators: a plant needs at least one control (add <actuator> elements)")
    for a in range(model.nu):
        name = model.actuator(a).name or str(a)
        if int(model.actuator_dyntype[a]) != int(mujoco.mjtDyn.mjDYN_NONE):
            raise ValueError(f"actuator {name!r} has activation dynamics; MujocoPlant supports dyntype 'none' only")
        if int(model.actuator_gaintype[a]) != int(mujoco.mjtGain.mjGAIN_FIXED):
            raise ValueError(f"actuator {name!r} has a state-dependent gain; MujocoPlant supports gaintype 'fixed'")
        if int(model.actuator_biastype[a]) not in (int(mujoco.mjtBias.mjBIAS_NONE), int(mujoco.mjtBias.mjBIAS_AFFINE)):
            raise ValueError(f"actuator {name!r} has biastype {model.actuator_biastype[a]}; 'none' or 'affine' only")


def actuated_joints(plant: MujocoPlant) -> list[str]:
    """The names of ``plant``'s joints that some actuator moves (at the reference pose)."""
    return _actuated_joints(_mujoco(), plant.model)


def _actuated_joints(mujoco, model) -> list[str]:
    """The joints some actuator moves at the reference pose."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    moved = set()
    for a in range(model.nu):
        start = data.moment_rowadr[a]
        for k in range(data.moment_rownnz[a]):
            if data.actuator_moment[start + k] != 0:
                moved.add(int(model.dof_jntid[data.moment_colind[start + k]]))
    return [model.joint(j).name for j in sorted(moved)]


def _keep_joints(mujoco, spec, joints: Sequence[str]) -> None:
    """Remove every joint not in ``joints`` from ``spec`` (its body is welded at the reference pose),
    with the actuators that drive only removed joints; tendons and equality constraints over a
    removed joint are refused (they would change meaning)."""
    names = [j.name for j in spec.joints]
    if isinstance(joints, str) or not joints or any(j not in names for j in joints):
        raise ValueError(
            f"joints must be a list of some of the model's joints ({', '.join(names)}) or 'actuated'; got {joints!r}"
        )
    full = spec.copy().compile()
    removed = {full.joint(name).id: name for name in names if name not in joints}
    wrap_joint = int(mujoco.mjtWrap.mjWRAP_JOINT)
    for t in range(full.ntendon):
        for w in range(full.tendon_adr[t], full.tendon_adr[t] + full.tendon_num[t]):
            if int(full.wrap_type[w]) == wrap_joint and int(full.wrap_objid[w]) in removed:
                tendon, joint = full.tendon(t).name or t, removed[int(full.wrap_objid[w])]
                raise ValueError(f"tendon {tendon!r} runs over joint {joint!r}, which joints= removes; keep that joint")
    for e in range(full.neq):
        ends = {int(full.eq_obj1id[e]), int(full.eq_obj2id[e])}
        if int(full.eq_type[e]) == int(mujoco.mjtEq.mjEQ_JOINT) and ends & set(removed):
            raise ValueError(
                f"equality {full.equality(e).name or e!r} constrains a joint that joints= removes; keep it"
            )
    actuators = list(spec.actuators)
    joint_transmission = int(mujoco.mjtTrn.mjTRN_JOINT)
    for a in range(full.nu):
        if int(full.actuator_trntype[a]) == joint_transmission and int(full.actuator_trnid[a, 0]) in removed:
            spec.delete(actuators[a])
    for joint in list(spec.joints):
        if joint.name not in joints:
            spec.delete(joint)


def _real(x: Any) -> bool:
    """A real number (Python, numpy), not a bool."""
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def _payload(body: str, load: Any, centre: np.ndarray) -> tuple[float, np.ndarray]:
    """``(kg, point (3,))`` from a payload given as kg (at the body's centre of mass ``centre``) or
    as ``(kg, (x, y, z))``."""
    mass, point = math.nan, None
    if _real(load):
        mass, point = float(load), centre.copy()
    elif isinstance(load, tuple | list) and len(load) == 2 and _real(load[0]) and _point(load[1]):
        mass, point = float(load[0]), np.asarray(load[1], dtype=float)
    if not (0 <= mass < math.inf) or point is None or not np.isfinite(point).all():
        raise ValueError(
            f"the payload of {body!r} must be a finite mass >= 0 kg, or (kg, (x, y, z)) in m; got {load!r}"
        )
    return mass, point


def _point(x: Any) -> bool:
    return isinstance(x, tuple | list | np.ndarray) and len(x) == 3 and all(_real(v) for v in x)


def _add_point_mass(mujoco, model, body: int, mass: float, at: np.ndarray) -> None:
    """Add ``mass`` kg at the point ``at (3,)`` of ``body``'s frame: new centre of mass, inertia
    (parallel axes) and principal axes of the combined body, in place."""
    m0, c0 = float(model.body_mass[body]), model.body_ipos[body].copy()
    flat = np.empty(9)
    mujoco.mju_quat2Mat(flat, model.body_iquat[body])
    rotation = flat.reshape(3, 3)
    total = m0 + mass
    if total <= 0:
        return
    centre = (m0 * c0 + mass * at) / total

    def shifted(m, r):  # inertia of a point mass m at offset r about the new centre
        return m * (r @ r * np.eye(3) - np.outer(r, r))

    tensor = (
        rotation @ np.diag(model.body_inertia[body]) @ rotation.T
        + shifted(m0, c0 - centre)
        + shifted(mass, at - centre)
    )
    values, axes = np.linalg.eigh(tensor)
    if np.linalg.det(axes) < 0:
        axes[:, 0] = -axes[:, 0]
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, axes.reshape(-1))
    model.body_mass[body], model.body_ipos[body] = total, centre
    model.body_inertia[body], model.body_iquat[body] = np.maximum(values, 0.0), quat
