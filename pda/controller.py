"""The assembled PDA neurocontroller: retina → geometry layer → planner → interneurons → control.

The network offers the two uses of one inverse model that SDS needs (1997 paper §5, chapter §4):
``Φ(q, v)`` for the planned speed and ``Φ(q, q̇)`` for the experienced speed.

* :meth:`PDAController.direction_command` — ``Φ(q, v)`` with the planner off (the 1997 paper's Fig. 4a/b):
  interneurons preset from the direction ``v``; linear in ``v``.
* :meth:`PDAController.plan_command` — ``Φ(q, v)`` with the planner on: the plant's occupancy is
  the source, the goal's the sink, obstacles block nodes; the firing pattern is scaled so that
  its readout speed is the requested ``speed``.
* :meth:`PDAController.displacement_command` — ``Φ(q, q̇)``: the same planner pathway with
  "plant" at ``q`` and "goal" at ``q + q̇ Δt`` (the pathway Hebbian learning uses), scaled to
  the speed ``‖q̇‖``.
"""

from __future__ import annotations

import numbers

import torch
from torch import Tensor, nn

from pda import checks
from pda.control import ControlLayer
from pda.geometry import GeometryLayer
from pda.interneurons import Interneurons
from pda.local import LocalPathway, Prepared
from pda.planner import DiffusionPlanner, Plan
from pda.retina import Retina
from pda.solvers import DenseInverse
from pda.threads import threads_for


class PDAController(nn.Module):
    """The PDA network: position and direction to action.

    Args:
        retina: the sensory layer.
        geometry: the geometry-discretising layer; its graph is the lateral graph.
        planner: the diffusion planner on ``geometry.graph``.
        interneurons: the interneuron layer on ``geometry.graph``.
        control: the control layer, one command per interneuron.

    Example:
        The pre-wired network of the point plant ``q̇ = u`` maps a direction to a command equal to
        it in the interior, ``Φ(q, v) ≈ v``:

        >>> import torch
        >>> net = PDAController.prewired(10)
        >>> u = net.direction_command(torch.tensor([[0.1, -0.2]]), torch.tensor([[1.0, 0.0]]))
        >>> u.round(decimals=6) + 0.0  # float32: the zero is 0 to rounding
        tensor([[1., 0.]])
    """

    def __init__(
        self,
        retina: Retina,
        geometry: GeometryLayer,
        planner: DiffusionPlanner,
        interneurons: Interneurons,
        control: ControlLayer,
    ):
        super().__init__()
        if planner.graph is not geometry.graph or interneurons.graph is not geometry.graph:
            raise ValueError("planner and interneurons must be built on the geometry layer's graph")
        if geometry.filters.shape[1] != retina.num_pixels:
            raise ValueError(
                f"geometry filters read {geometry.filters.shape[1]} pixels, the retina has {retina.num_pixels}"
            )
        if geometry.graph.dim != retina.dim:
            raise ValueError(f"the lateral graph is {geometry.graph.dim}-D, the retina {retina.dim}-D")
        if control.commands.shape[0] != interneurons.num_interneurons:
            raise ValueError(
                f"control layer has {control.commands.shape[0]} commands for "
                f"{interneurons.num_interneurons} interneurons"
            )
        self.retina, self.geometry, self.planner = retina, geometry, planner
        self.interneurons, self.control = interneurons, control
        self._support_key: Tensor | None = None  # the geometry's readers table the support table was built from
        self.pathway = LocalPathway(self)
        self._open: Prepared | None = None  # prepare()'s, while the planner's factorisation stays

    @classmethod
    def prewired(
        cls,
        size: int = 20,
        *,
        method: str = "direct",
        width: float = 0.5,
        dim: int = 2,
        low: float = -1.0,
        high: float = 1.0,
        dtype: torch.dtype | None = None,
        **planner_options,
    ) -> PDAController:
        """The ideal pre-wired network of Fig. 4 (1997 paper §5.2) on a ``size × size`` retina over
        ``[low, high]²`` (``sizeⁿ`` over ``[low, high]ⁿ`` with ``dim = n``), in ``dtype``.

        Gaussian filters on the pixels, the lattice of all neighbours (the 8-neighbour grid in 2-D),
        and commands along each connection for the plant ``q̇ = u``, calibrated (least squares over
        interior positions and directions) so that ``Φ(q, v) ≈ v`` in the interior.
        """
        retina = Retina(size, low, high, dim=dim, dtype=dtype)
        geometry = GeometryLayer.prewired(retina, width)
        graph = geometry.graph
        net = cls(
            retina,
            geometry,
            DiffusionPlanner(graph, method, **planner_options),
            Interneurons(graph),
            ControlLayer.prewired(graph),
        )
        net.control.commands.mul_(net._interior_gain())
        return net

    @classmethod
    def from_geometry(
        cls, retina: Retina, geometry: GeometryLayer, controls: int = 2, method: str = "direct", **planner_options
    ) -> PDAController:
        """A network on a given (e.g. self-organised) geometry layer with every command zero, to be
        trained by Hebbian association (:meth:`learn`)."""
        graph = geometry.graph
        return cls(retina, geometry, DiffusionPlanner(graph, method, **planner_options), Interneurons(graph),
                   ControlLayer.blank(graph, controls))  # fmt: skip

    def _interior_gain(self) -> float:
        """Least-squares ``κ`` with ``κ · Φ(q, v) ≈ v`` over interior positions and unit directions."""
        r = self.retina
        margin = r.low + 3.5 * r.spacing, r.high - 3.5 * r.spacing
        t = torch.linspace(*margin, 7 if r.dim <= 2 else 3, dtype=r.centres.dtype)
        q = torch.cartesian_prod(*[t] * r.dim).reshape(-1, r.dim)
        if r.dim == 2:
            angles = torch.linspace(0, 2 * torch.pi, 17, dtype=q.dtype)[:-1]
            v = torch.stack([angles.cos(), angles.sin()], 1)
        else:  # the lattice directions
            v = self.geometry.graph.directions().unique(dim=0)
        q, v = q.repeat_interleave(len(v), 0), v.repeat(len(q), 1)
        u = self.direction_command(q, v)
        return float((u * v).sum() / (u * u).sum())

    # ----------------------------------------------------------------------- sensing
    def _positions(self, name: str, x: Tensor) -> Tensor:
        r = self.retina
        checks.in_box(name, x, r.low, r.high, r.dim)
        return x.to(r.centres.dtype)

    @property
    def dim(self) -> int:
        """The dimension ``n`` of the state space the network senses."""
        return self.retina.dim

    def occupancy(self, positions: Tensor) -> Tensor:
        """Occupancy ``(B, K)`` of the discretisation points by point objects at ``positions (B, n)``."""
        if self.geometry.filters.is_sparse:
            return self.geometry.code_occupancy(*self.retina.code(positions))
        # the sparse 9-pixel code pays off for large batches; a small one is faster dense
        images = self.retina.sparse(positions) if positions.shape[0] >= 256 else self.retina(positions)
        return self.geometry.occupancy(images)

    def gate(self, positions: Tensor) -> Tensor:
        """The plant's normalised occupancy ``(B, K)`` (sums to 1) that gates the interneurons."""
        return self._normalised(self.occupancy(positions))

    @staticmethod
    def _normalised(occupancy: Tensor) -> Tensor:
        return occupancy / occupancy.sum(1, keepdim=True)

    def local(self, positions: Tensor) -> Tensor:
        """``(B, S)`` the interneurons that can fire for plants at ``positions (B, n)``.

        Those leaving every node the plant's ``3ⁿ``-pixel code can occupy: a table per nearest pixel,
        built from the filters (and rebuilt when they change), so no search over the ``K`` nodes.
        """
        return self.interneurons.leaving(self.support_nodes(positions))

    def support_nodes(self, positions: Tensor) -> Tensor:
        """``(B, k)`` the nodes a plant at ``positions (B, n)`` can occupy, increasing (then others,
        whose occupancy is 0, to fill the row)."""
        return self._support().index_select(0, self.retina.nearest(positions))

    def _support(self) -> Tensor:
        """``(P, k)`` for each nearest pixel, the nodes its code can occupy, increasing (then others, gate 0)."""
        nodes, _ = self.geometry.readers()  # the same tensor while the filters stay the same
        if self._support_key is not nodes:
            k = self.geometry.num_nodes
            block, _ = self.retina.code(self.retina.centres)  # (P, 3ⁿ): the code of a plant on each pixel
            reach = nodes[block].flatten(1).sort(1).values  # (P, 3ⁿ D): nodes reading those pixels, K pads
            repeat = torch.cat([torch.zeros_like(reach[:, :1], dtype=torch.bool), reach[:, 1:] == reach[:, :-1]], 1)
            reach = torch.where(repeat, k, reach).sort(1).values  # distinct nodes first, then K
            width = int((reach < k).sum(1).max())
            reach = reach[:, :width]
            # rows with fewer nodes are filled with the smallest nodes they do not hold: they stay silent
            candidates = torch.arange(2 * width, device=reach.device).expand(len(reach), -1)
            at = torch.searchsorted(reach.contiguous(), candidates.contiguous()).clamp_max(width - 1)
            spare = torch.argsort((reach.gather(1, at) == candidates).to(torch.int8), dim=1, stable=True)
            pad = reach == k
            fill = candidates.gather(1, spare).gather(1, (torch.cumsum(pad.long(), 1) - 1).clamp_min(0))
            self._support_table = torch.where(pad, fill, reach).contiguous()
            self._support_key = nodes
        return self._support_table

    def blocked(self, obstacles: Tensor, clearance: int = 0, threshold: float = 0.5) -> Tensor:
        """Blocked nodes ``(B, K)`` from obstacle occupancy images ``(B, H, W)`` (``H, W >= R``).

        Args:
            obstacles: ``(B, H, W)`` occupancy images (1 = obstacle), resampled to the retina.
            clearance: grow the obstacles by this many retina pixels first (a safety margin that
                keeps planned paths away from walls and corners).
            threshold: a node is blocked when obstacles cover at least this share of its receptive
                field, in ``(0, 1]``.
        """
        if isinstance(clearance, bool) or not isinstance(clearance, numbers.Integral) or clearance < 0:
            raise ValueError(f"clearance must be a whole number of pixels >= 0, got {clearance!r}")
        image = self.retina.resample(obstacles)
        if clearance:
            image = torch.nn.functional.max_pool2d(image[:, None], 2 * clearance + 1, 1, clearance)[:, 0]
        return self.geometry.blocked(image, threshold)

    # ------------------------------------------------------------------------ planning
    def plan(
        self,
        plant: Tensor,
        goal: Tensor,
        obstacles: Tensor | None = None,
        initial: Tensor | None = None,
        clearance: int = 0,
        planner: DiffusionPlanner | None = None,
        blocked: Tensor | None = None,
    ) -> Plan:
        """Plan from plant positions ``(B, n)`` to goal positions ``(B, n)`` around obstacles.

        Args:
            plant: ``(B, n)`` the plant positions.
            goal: ``(B, n)`` the goal positions.
            obstacles: ``(B, H, W)`` or ``(1, H, W)`` occupancy images (1 = obstacle).
            blocked: ``(B, K)`` or ``(K,)`` bool blocked nodes instead of images (e.g. the nodes of a
                configuration space where a robot collides).
            initial: ``(B, K)`` previous activity map, to warm-start ``"spreading"``.
            clearance: safety margin in pixels around obstacles (see :meth:`blocked`); plant and
                goal are checked against the obstacles themselves.
            planner: another planner on the same graph (e.g. a leaky one) instead of the network's.

        Raises:
            ValueError: positions outside the state space or inside an obstacle, bad shapes.
        """
        plant = self._positions("plant position", plant)
        with threads_for(len(plant)):
            return self._plan(plant, self.occupancy(plant), goal, obstacles, initial, clearance, planner, blocked)

    def _plan(self, plant, occupancy, goal, obstacles, initial, clearance, planner=None, blocked=None) -> Plan:
        """:meth:`plan` with the plant's occupancy ``(B, K)`` already sensed."""
        goal = self._positions("goal position", goal)
        if goal.shape[0] != plant.shape[0]:
            raise ValueError(f"plant and goal batch sizes differ ({plant.shape[0]} and {goal.shape[0]})")
        if blocked is not None and obstacles is not None:
            raise ValueError("give obstacle images or blocked nodes, not both")
        if blocked is not None:
            k = self.geometry.num_nodes
            if blocked.dtype != torch.bool or blocked.shape not in ((k,), (plant.shape[0], k)):
                raise ValueError(
                    f"blocked must be a bool tensor of shape ({k},) or (B, {k}), got {tuple(blocked.shape)}"
                )
            self._refuse_inside(blocked, plant=plant, goal=goal)
        if obstacles is not None:
            if isinstance(obstacles, Tensor) and obstacles.ndim == 3 and obstacles.shape[0] not in (1, plant.shape[0]):
                raise ValueError(
                    f"obstacles hold {obstacles.shape[0]} images for {plant.shape[0]} plans; give 1 or one per plan"
                )
            solid = self.blocked(obstacles).expand(plant.shape[0], -1)
            blocked = self.blocked(obstacles, clearance).expand(plant.shape[0], -1) if clearance else solid
            self._refuse_inside(solid, plant=plant, goal=goal)
        return (planner or self.planner)(occupancy, self.occupancy(goal), blocked, initial)

    def _refuse_inside(self, solid: Tensor, **positions: Tensor) -> None:
        """Raise if the node nearest to a plant or a goal (``positions`` by name, ``(B, n)``) is
        blocked in ``solid`` (``(B, K)`` or ``(1, K)``)."""
        graph = self.geometry.graph
        for name, where in positions.items():
            inside = solid.expand(len(where), -1).gather(1, graph.nearest_node(where)[:, None])[:, 0]
            if bool(inside.any()):
                row = int(inside.nonzero()[0])
                raise ValueError(f"{name} position {where[row].tolist()} (plan {row}) lies inside an obstacle")

    def command_from_plan(
        self, plan: Plan, gate: Tensor, speed: Tensor | float = 1.0, edges: Tensor | None = None
    ) -> Tensor:
        """Control ``(B, m)`` that follows a plan's descent at ``speed`` (scalar or ``(B,)``).

        The firing pattern is scaled so that its readout speed equals ``speed``; a plan with no
        flow at the plant (unreachable, or plant on the goal) gives ``u = 0``. ``edges (B, S)``
        are the interneurons that can fire (default: those of the nodes where ``gate > 0``).
        """
        edges = self.interneurons.local(gate) if edges is None else edges
        firing = self.interneurons.from_potential(plan.potential, gate, edges)
        encoded = self.interneurons.readout(firing, edges).norm(dim=1, keepdim=True)
        speed = torch.as_tensor(speed, dtype=firing.dtype, device=firing.device)
        if speed.numel() not in (1, len(firing)) or speed.ndim > 2:
            raise ValueError(
                f"speed must be a number or a (B,) = ({len(firing)},) tensor, got shape {tuple(speed.shape)}"
            )
        speed = speed.reshape(-1, 1)
        if not bool(torch.isfinite(speed).all()) or bool((speed < 0).any()):
            raise ValueError(f"speed must be finite and non-negative, got {speed.flatten().tolist()[:4]}")
        scale = torch.where(encoded > 0, speed / encoded.clamp_min(torch.finfo(firing.dtype).tiny), 0.0)
        return self.control(firing * scale, edges)

    def plan_command(
        self,
        plant: Tensor,
        goal: Tensor,
        speed: Tensor | float = 1.0,
        obstacles: Tensor | None = None,
        initial: Tensor | None = None,
        clearance: int = 0,
    ) -> tuple[Tensor, Plan]:
        """``Φ(q, v)`` with the planner on: control ``(B, m)`` towards ``goal (B, n)``, and the plan."""
        plant = self._positions("plant position", plant)
        with threads_for(len(plant)):
            occupancy = self.occupancy(plant)
            plan = self._plan(plant, occupancy, goal, obstacles, initial, clearance)
            return self.command_from_plan(plan, self._normalised(occupancy), speed, self.local(plant)), plan

    def prepare(
        self, goal: Tensor | None = None, obstacles: Tensor | None = None, clearance: int = 0
    ) -> Prepared | None:
        """A goal ``(n,)`` and obstacle images ``(1, H, W)`` (each optional) prepared once for
        :meth:`steer`; None where the local pathway does not apply (an iterative or sparse planner:
        use :meth:`plan_command`). The factorisation comes from the planner's cache.

        Raises:
            ValueError: a goal outside the state space or inside an obstacle, a bad image.
        """
        if self.planner.method != "direct" or not self.planner.dense:
            return None
        if goal is None and obstacles is None and self._open is not None and self._open.clearance == clearance:
            if self.planner.factor(self._open.solid) is self._open.factorisation:  # the experienced use's, every step
                return self._open
        k, device = self.geometry.num_nodes, self.geometry.graph.positions.device
        if obstacles is None:
            solid = blocked = torch.zeros(k, dtype=torch.bool, device=device)
        else:
            if not (isinstance(obstacles, Tensor) and obstacles.ndim == 3 and obstacles.shape[0] == 1):
                shape = tuple(obstacles.shape) if isinstance(obstacles, Tensor) else type(obstacles).__name__
                raise ValueError(f"prepare takes one obstacle image (1, H, W), got {shape}")
            solid = self.blocked(obstacles)[0]
            blocked = self.blocked(obstacles, clearance)[0] if clearance else solid
        code = None
        if goal is not None:
            goal = self._positions("goal position", checks.as_batch("goal", goal.reshape(1, -1), self.dim))
            self._refuse_inside(solid[None], goal=goal)
            code = self.pathway.code(goal)
        factorisation = self.planner.factor(blocked)
        assert isinstance(factorisation.solver, DenseInverse)  # a direct, dense planner
        if goal is None and obstacles is None:
            self._open = Prepared(None, clearance, solid, factorisation, unblocked=True)
            return self._open
        unblocked = obstacles is None or not bool(blocked.any())
        return Prepared(obstacles, clearance, solid, factorisation, unblocked=unblocked, goal=code)

    def steer(self, plant: Tensor, speed: Tensor, prepared: Prepared) -> tuple[Tensor, Tensor]:
        """:meth:`plan_command` for a control loop: the same control ``(B, m)`` and status ``(B,)``
        (:attr:`pda.Status.code`) towards the prepared goal, worked out on the local nodes
        (:mod:`pda.local`) with the goal and obstacles prepared once.

        Args:
            plant: ``(B, n)`` the plant positions.
            speed: ``(B, 1)`` the speeds the commands encode.
            prepared: from :meth:`prepare`, with a goal.

        Raises:
            ValueError: positions outside the state space or inside an obstacle, bad shapes, no goal.
        """
        if prepared.goal is None:
            raise ValueError("steer needs a goal: prepare(goal, ...)")
        plant = self._positions("plant position", plant)
        if not prepared.unblocked:
            self._refuse_inside(prepared.solid[None], plant=plant)
        with threads_for(len(plant)):
            return self.pathway.steer(plant, speed, prepared)

    def control_step(
        self, plant: Tensor, speed: Tensor, prepared: Prepared, before: Tensor, dt: float
    ) -> tuple[Tensor, Tensor, Tensor]:
        """SDS's two uses of ``Φ`` in one control step (chapter §2): :meth:`steer` at ``plant`` and the
        experienced ``Φ(q⁻, q̇)`` of the movement from ``q⁻ = before`` to ``plant`` seen over ``dt``,
        ``q̇ = (plant − before) / dt`` (:meth:`displacement_command`, its goal the sensed ``plant``).

        The two are worked out as one batch on the local nodes (:meth:`pda.local.LocalPathway.control_step`),
        the plant's code serving both, the experienced use in the open space: on 2 cores about half the
        time of the two calls for one plant, the same to rounding. They are the two calls where the
        planner is no longer direct and dense, and where obstacles are prepared on a graph whose open
        space falls into pieces.

        Args:
            plant: ``(B, n)`` the plant positions now.
            speed: ``(B, 1)`` the speeds the steering commands encode (or ``(1, 1)``, one for all).
            prepared: from :meth:`prepare`, with a goal.
            before: ``(B, n)`` the positions one control period earlier.
            dt: the control period ``Δt``.

        Returns:
            The steering controls ``(B, m)``, their status ``(B,)`` (:attr:`pda.Status.code`) and the
            experienced controls ``(B, m)``.

        Raises:
            ValueError: positions outside the state space or inside an obstacle, bad shapes, no goal,
                ``dt <= 0``.
        """
        if prepared.goal is None:
            raise ValueError("control_step needs a goal: prepare(goal, ...)")
        plant = self._positions("plant position", plant)
        before = self._positions("previous plant position", before)
        if before.shape != plant.shape:
            raise ValueError(f"plant {tuple(plant.shape)} and previous positions {tuple(before.shape)} differ in shape")
        if speed.shape != (len(plant), 1):
            if speed.shape != (1, 1):
                raise ValueError(f"speed must be ({len(plant)}, 1) or (1, 1), got {tuple(speed.shape)}")
            speed = speed.expand(len(plant), 1)
        if not dt > 0:
            raise ValueError(f"dt must be positive, got {dt}")
        open_space = prepared if prepared.unblocked else self.prepare()  # where the experienced use plans
        if open_space is None or (open_space is not prepared and not open_space.factorisation.connected):
            # a planner no longer direct and dense, or an open space in pieces (a learnt graph): the two calls
            u, status = self.steer(plant, speed, prepared)
            return u, status, self.displacement_command(before, (plant - before) / dt, dt)
        if not prepared.unblocked:
            self._refuse_inside(prepared.solid[None], plant=plant)
        with threads_for(2 * len(plant)):
            return self.pathway.control_step(plant, speed, prepared, before, dt, open_space)

    # ----------------------------------------------------------------- the two uses of Φ
    def direction_command(self, plant: Tensor, velocity: Tensor) -> Tensor:
        """``Φ(q, v)`` with the planner off: control ``(B, m)`` for desired velocities ``(B, n)``."""
        plant = self._positions("plant position", plant)
        velocity = checks.as_batch("velocity", velocity, self.dim)
        if velocity.shape[0] != plant.shape[0]:
            raise ValueError(f"plant and velocity batch sizes differ ({plant.shape[0]} and {velocity.shape[0]})")
        with threads_for(len(plant)):
            return self.pathway.direction_command(plant, velocity)

    def displacement_command(self, plant: Tensor, velocity: Tensor, dt: float) -> Tensor:
        """``Φ(q, q̇)`` from an experienced displacement: "goal" at ``q + q̇ Δt`` (clipped to the box).

        Args:
            plant: ``(B, n)`` positions ``q``.
            velocity: ``(B, n)`` experienced velocities ``q̇``.
            dt: the time ``Δt`` over which the displacement was seen.
        """
        plant = self._positions("plant position", plant)
        velocity = checks.as_batch("velocity", velocity, self.dim)
        if not dt > 0:
            raise ValueError(f"dt must be positive, got {dt}")
        prepared = self.prepare()
        if prepared is None:
            velocity = velocity.to(plant.dtype)
            goal = (plant + velocity * dt).clamp(self.retina.low, self.retina.high)
            u, _ = self.plan_command(plant, goal, velocity.norm(dim=1))
            return u
        with threads_for(len(plant)):
            return self.pathway.displacement_command(plant, velocity, dt, prepared)

    # -------------------------------------------------------------------------- learning
    def experience(self, plant: Tensor, moved: Tensor) -> tuple[Tensor, Tensor]:
        """The firing of a movement from ``plant`` to ``moved`` (``(B, n)`` positions).

        The planning problem with "plant" at ``q`` and "goal" at ``q′``, through retina and
        geometry layer (1997 paper §5.1); only the interneurons of gated nodes can fire. With a
        direct, dense planner it is worked out on the local nodes (:meth:`pda.local.LocalPathway.firing`),
        otherwise by the full planner: the same firing to rounding.

        Returns:
            ``edges (B, S)`` local interneuron indices (``E`` pads) and their ``firing (B, S)``.
        """
        plant, moved = self._positions("position q", plant), self._positions("next position q′", moved)
        if plant.shape != moved.shape:
            raise ValueError(f"q and q′ batch sizes differ ({plant.shape[0]} and {moved.shape[0]})")
        with threads_for(len(plant)):
            prepared = self.prepare()
            if prepared is not None:
                return self.pathway.firing(plant, moved, prepared)
            plan = self.planner(self.occupancy(plant), self.occupancy(moved))
            gate, edges = plan.source, self.local(plant)  # source: the normalised occupancy (nothing blocked)
            return edges, self.interneurons.from_potential(plan.potential, gate, edges)

    @torch.no_grad()
    def learn(self, plant: Tensor, command: Tensor, moved: Tensor, rate: float | None = None) -> None:
        """Hebbian association of executed ``command (B, m)`` with the movement ``plant → moved (B, n)``.

        See :meth:`pda.control.ControlLayer.learn` for the rule; ``rate=None`` is the running
        x-weighted mean (training), a number the constant-rate rule (learning while controlling).
        """
        with threads_for(len(plant)):
            edges, firing = self.experience(plant, moved)
            self.control.learn(firing, command, edges, rate)

    def forward(self, plant: Tensor, velocity: Tensor) -> Tensor:
        """Same as :meth:`direction_command`."""
        return self.direction_command(plant, velocity)
