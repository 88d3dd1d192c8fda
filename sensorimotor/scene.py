"""Obstacle scenes in the arm's workspace, and exact distances between the arm's links and them.

A scene holds obstacles in metres in the arm's base frame (the shoulder at the origin, z up). The
arm's two links are capsules: segments ``(B, L, 2, 3)`` (their axes, see :func:`arm_links`) with
the radius ``link_radius``. A scene file is JSON::

    {"name": "pole and shelf",
     "link_radius": 0.05,
     "obstacles": [{"type": "sphere", "centre": [x, y, z], "radius": r},
                   {"type": "box", "low": [x, y, z], "high": [x, y, z]},
                   {"type": "capsule", "a": [x, y, z], "b": [x, y, z], "radius": r}]}

``box`` is axis-aligned (``low < high`` on every axis); ``capsule`` is a segment ``a``–``b`` with a
radius (a pole, say). ``name`` is optional, and so is ``link_radius`` (0.05 m when absent).

:meth:`Scene.distances` is the exact distance from each link's axis to each obstacle's surface (0
when they touch or the axis enters it). The **clearance** of a configuration is the smallest of
these minus ``link_radius``: the gap between the link capsules' surfaces and the nearest obstacle,
in metres. It is negative when a link collides (at least ``−link_radius``: the depth of
penetration is not measured) and ``+inf`` in a scene without obstacles.

Example:
    >>> import torch
    >>> scene = Scene((Sphere((0.5, 0.3, 0.0), 0.1),), link_radius=0.05)
    >>> link = torch.tensor([[[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]]], dtype=torch.float64)  # (1, 1, 2, 3)
    >>> round(float(scene.distances(link)[0, 0, 0]), 12), round(float(scene.clearance(link)[0]), 12)
    (0.2, 0.15)
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import torch
from torch import Tensor

from sensorimotor.io import write_json

if TYPE_CHECKING:
    from sensorimotor.plants.arm import Arm

__all__ = [
    "DEFAULT_LINK_RADIUS",
    "OBSTACLE_TYPES",
    "Box",
    "Capsule",
    "Obstacle",
    "Scene",
    "Sphere",
    "arm_links",
    "random_obstacles",
]

DEFAULT_LINK_RADIUS = 0.05
"""The links' radius in metres when a scene file does not give one."""

Vec3 = tuple[float, float, float]


def _number(what: str, value) -> float:
    """``value`` as a finite float (booleans are not numbers)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{what} must be a finite number, got {value!r:.60}")
    try:
        x = float(value)
    except OverflowError:  # an integer beyond the float range
        x = math.inf
    if not math.isfinite(x):
        raise ValueError(f"{what} must be a finite number, got {value!r:.60}")
    return x


def _vec3(what: str, value) -> Vec3:
    """``value`` as 3 finite floats."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)) or len(value) != 3:
        raise ValueError(f"{what} must be a list of 3 finite numbers [x, y, z], got {value!r:.60}")
    x, y, z = value
    try:
        return _number(what, x), _number(what, y), _number(what, z)
    except ValueError:
        raise ValueError(f"{what} must be a list of 3 finite numbers [x, y, z], got {value!r:.60}") from None


def _radius(value) -> float:
    try:
        r = _number("radius", value)
    except ValueError:
        r = math.nan
    if not r > 0:
        raise ValueError(f"radius must be a finite number > 0, got {value!r:.60}")
    return r


@dataclass(frozen=True)
class Sphere:
    """A ball: ``centre`` (m) and ``radius`` (m, > 0)."""

    centre: Vec3
    radius: float

    def __post_init__(self):
        object.__setattr__(self, "centre", _vec3("centre", self.centre))
        object.__setattr__(self, "radius", _radius(self.radius))


@dataclass(frozen=True)
class Box:
    """An axis-aligned box from corner ``low`` to corner ``high`` (m, ``low < high`` on every axis)."""

    low: Vec3
    high: Vec3

    def __post_init__(self):
        low, high = _vec3("low", self.low), _vec3("high", self.high)
        if not all(lo < hi for lo, hi in zip(low, high)):
            raise ValueError(f"low must be below high on every axis, got low {list(low)} high {list(high)}")
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)


@dataclass(frozen=True)
class Capsule:
    """The points within ``radius`` (m, > 0) of the segment ``a``–``b`` (m; ``a == b`` is a ball)."""

    a: Vec3
    b: Vec3
    radius: float

    def __post_init__(self):
        object.__setattr__(self, "a", _vec3("a", self.a))
        object.__setattr__(self, "b", _vec3("b", self.b))
        object.__setattr__(self, "radius", _radius(self.radius))


Obstacle = Sphere | Box | Capsule

OBSTACLE_TYPES: dict[str, type] = {"sphere": Sphere, "box": Box, "capsule": Capsule}
"""The ``type`` names of a scene file and their classes."""

_FIELDS = {"sphere": ("centre", "radius"), "box": ("low", "high"), "capsule": ("a", "b", "radius")}
_TOP_KEYS = ("name", "link_radius", "obstacles")


def _type_name(obstacle: Obstacle) -> str:
    return next(name for name, cls in OBSTACLE_TYPES.items() if isinstance(obstacle, cls))


def _obstacle_from_dict(item, i: int, source: str) -> Obstacle:
    if not isinstance(item, dict):
        raise ValueError(f"{source}: obstacle {i} must be a JSON object with a 'type', got {item!r:.60}")
    kind = item.get("type")
    if not isinstance(kind, str) or kind not in OBSTACLE_TYPES:
        got = "no type" if "type" not in item else f"type {kind!r:.40}"
        raise ValueError(f"{source}: obstacle {i} has {got}; allowed types: {', '.join(OBSTACLE_TYPES)}")
    where = f"{source}: obstacle {i} ({kind})"
    need = _FIELDS[kind]
    missing = [k for k in need if k not in item]
    if missing:
        raise ValueError(f"{where}: missing key(s) {', '.join(missing)}; a {kind} has type, {', '.join(need)}")
    extra = [str(k) for k in item if k != "type" and k not in need]
    if extra:
        raise ValueError(f"{where}: unknown key(s) {', '.join(extra)}; a {kind} has type, {', '.join(need)}")
    try:
        return OBSTACLE_TYPES[kind](**{k: item[k] for k in need})
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None


@dataclass(frozen=True)
class Scene:
    """Obstacles around the arm and the radius of its links (both in metres, base frame).

    Attributes:
        obstacles: the obstacles, in file order (the last axis of :meth:`distances`).
        link_radius: the radius of the link capsules (>= 0).
        name: a label (may be empty).
    """

    obstacles: tuple[Obstacle, ...] = ()
    link_radius: float = DEFAULT_LINK_RADIUS
    name: str = ""
    _stacked: dict[tuple[torch.dtype, torch.device], _Stacked] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )  # filled by distances()

    def __post_init__(self):
        obstacles = tuple(self.obstacles)
        for i, o in enumerate(obstacles):
            if not isinstance(o, (Sphere, Box, Capsule)):
                raise TypeError(f"obstacle {i} must be a Sphere, Box or Capsule, got {type(o).__name__}")
        radius = self.link_radius
        if isinstance(radius, bool) or not isinstance(radius, (int, float)) or not 0 <= radius < math.inf:
            raise ValueError(f"link_radius must be a finite number >= 0, got {radius!r}")
        if not isinstance(self.name, str):
            raise ValueError(f"name must be a string, got {self.name!r}")
        object.__setattr__(self, "obstacles", obstacles)
        object.__setattr__(self, "link_radius", float(radius))

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_stacked": {}}  # pickles and copies remake the obstacle tensors when used

    # ------------------------------------------------------------------ files
    @classmethod
    def from_dict(cls, data: object, source: str = "scene") -> Scene:
        """The scene described by parsed JSON ``data`` (see the module docstring).

        Args:
            data: the parsed JSON.
            source: what to call the data in error messages (a file name, say).

        Raises:
            ValueError: one line naming ``source`` (and the obstacle's index and type) and what is allowed.
        """
        if not isinstance(data, dict):
            raise ValueError(f"{source}: a scene must be a JSON object {{'obstacles': [...], ...}}, got {data!r:.60}")
        extra = [str(k) for k in data if k not in _TOP_KEYS]
        if extra:
            raise ValueError(f"{source}: unknown key(s) {', '.join(extra)}; allowed: {', '.join(_TOP_KEYS)}")
        if "obstacles" not in data:
            raise ValueError(f"{source}: missing key obstacles (a list of obstacles, may be empty)")
        items = data["obstacles"]
        if not isinstance(items, list):
            raise ValueError(f"{source}: obstacles must be a list, got {items!r:.60}")
        name = data.get("name", "")
        if not isinstance(name, str):
            raise ValueError(f"{source}: name must be a string, got {name!r:.60}")
        radius = data.get("link_radius", DEFAULT_LINK_RADIUS)
        try:
            radius = _number("link_radius", radius)
        except ValueError:
            radius = -1.0
        if not radius >= 0:
            raise ValueError(f"{source}: link_radius must be a finite number >= 0, got {data.get('link_radius')!r:.60}")
        obstacles = tuple(_obstacle_from_dict(item, i, source) for i, item in enumerate(items))
        return cls(obstacles, radius, name)

    @classmethod
    def load(cls, path: str | Path) -> Scene:
        """Read a scene file (JSON, UTF-8).

        Raises:
            ValueError: malformed JSON (``"path:line: ..."``) or an invalid scene (see :meth:`from_dict`).
            FileNotFoundError: no such file.
        """
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"scene file {path} does not exist")
        if path.is_dir():
            raise IsADirectoryError(f"scene path {path} is a directory, not a file")
        try:
            text = path.read_bytes().decode("utf-8-sig")
        except UnicodeDecodeError as e:
            raise ValueError(f"{path}: not UTF-8 text (byte {e.start}): a scene file is JSON") from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"{path}:{e.lineno}: invalid JSON: {e.msg} (column {e.colno})") from None
        except RecursionError:
            raise ValueError(f"{path}: invalid scene: JSON nested too deeply") from None
        return cls.from_dict(data, str(path))

    def to_dict(self) -> dict:
        """The scene as JSON-ready data; ``Scene.from_dict(scene.to_dict()) == scene``."""
        items = []
        for o in self.obstacles:
            kind = _type_name(o)
            item: dict[str, object] = {"type": kind}
            for k in _FIELDS[kind]:
                v = getattr(o, k)
                item[k] = list(v) if isinstance(v, tuple) else v
            items.append(item)
        data: dict = {"name": self.name} if self.name else {}
        data.update(link_radius=self.link_radius, obstacles=items)
        return data

    def save(self, path: str | Path) -> Path:
        """Write the scene as JSON, atomically; returns the path written."""
        return write_json(path, self.to_dict())

    # -------------------------------------------------------------- distances
    def distances(self, segments: Tensor) -> Tensor:
        """Exact distances from segments (the links' axes) to the obstacles' surfaces.

        Args:
            segments: ``(B, L, 2, 3)``: ``L`` segments per row, each from ``[..., 0, :]`` to
                ``[..., 1, :]`` (equal ends are a point); any floating dtype, any device.

        Returns:
            ``(B, L, O)`` in the dtype and on the device of ``segments``: the distance from each segment
            to each of the ``O`` obstacles (0 where the segment touches or enters it).
        """
        if not isinstance(segments, Tensor):
            raise TypeError(f"segments must be a torch.Tensor, got {type(segments).__name__}")
        if segments.ndim != 4 or segments.shape[-2:] != (2, 3):
            raise ValueError(f"segments must have shape (B, L, 2, 3), got {tuple(segments.shape)}")
        if not segments.is_floating_point():
            raise TypeError(f"segments must be a floating-point tensor, got {segments.dtype}")
        dtype = torch.promote_types(segments.dtype, torch.float32)  # half precision works in float32
        batch, links = segments.shape[:2]
        if not self.obstacles:
            return segments.new_zeros(batch, links, 0)
        seg = segments if segments.dtype == dtype else segments.to(dtype)
        k = self._stacked.get((dtype, seg.device)) or self._stack(dtype, seg.device)
        a, b = seg.chunk(2, dim=2)  # (B, L, 1, 3)
        d = b - a
        dot = torch.linalg.vecdot if batch * links <= _FEW_LINKS else k.dot
        parts = []
        if k.rounds is not None:
            parts.append(_round_distances(a, d, k.rounds, k, dot))
        if k.boxes is not None:
            parts.append(_box_distances(a, d, k.boxes, k, dot))
        out = torch.cat(parts, dim=-1) if len(parts) > 1 else parts[0]
        if k.columns is not None:
            out = out.index_select(-1, k.columns)
        return out if out.dtype == segments.dtype else out.to(segments.dtype)

    def _stack(self, dtype: torch.dtype, device: torch.device) -> _Stacked:
        """The obstacles' parameters as tensors in ``dtype`` on ``device``, made once for each (:class:`_Stacked`)."""

        def tensor(values) -> Tensor:
            return torch.tensor(values, dtype=torch.float64).to(device, dtype)  # rounded once, from float64

        rounds = [o for o in self.obstacles if not isinstance(o, Box)]
        boxes = [o for o in self.obstacles if isinstance(o, Box)]
        order = sorted(range(len(self.obstacles)), key=lambda i: isinstance(self.obstacles[i], Box))
        stacked_rounds = stacked_boxes = None
        if rounds:
            c0 = tensor([o.centre if isinstance(o, Sphere) else o.a for o in rounds])
            d2 = (tensor([o.centre if isinstance(o, Sphere) else o.b for o in rounds]) - c0)[None, None]
            dd2 = torch.linalg.vecdot(d2, d2)
            neg_dd2 = -torch.where(dd2 > 0, dd2, 1.0)
            stacked_rounds = _Rounds(c0=c0, d2=d2, neg_dd2=neg_dd2, radius=tensor([o.radius for o in rounds]))
        if boxes:
            faces = tensor([(o.low, o.high) for o in boxes])
            stacked_boxes = _Boxes(faces=faces, low=faces[:, None, 0], high=faces[:, None, 1])
        stacked = _Stacked(
            rounds=stacked_rounds,
            boxes=stacked_boxes,
            columns=None if order == sorted(order) else torch.tensor(_argsort(order), device=device),
            knot_low=tensor([0.0] * 7 + [1.0]),
            knot_high=tensor([1.0] * 6 + [0.0, 1.0]),
            zero=tensor(0.0),
            half=tensor(0.5),
            minus_half=tensor(-0.5),
            one=tensor(1.0),
            inf=tensor(math.inf),
            tiny=tensor(torch.finfo(dtype).tiny),
            dot=functools.partial(_dot_many, ones=tensor([1.0, 1.0, 1.0])),
        )
        return self._stacked.setdefault((dtype, device), stacked)

    def clearance(self, segments: Tensor) -> Tensor:
        """The gap between the link capsules and the nearest obstacle, ``(B,)`` metres.

        Args:
            segments: the links' axes ``(B, L, 2, 3)`` (see :func:`arm_links`).

        Returns:
            ``min`` over links and obstacles of ``distances − link_radius`` (``< 0``: collision; ``+inf``
            without obstacles or links).
        """
        d = self.distances(segments)
        if d.shape[1] * d.shape[2] == 0:
            return torch.full(d.shape[:1], math.inf, dtype=d.dtype, device=d.device)
        return d.amin(dim=(1, 2)) - self.link_radius

    def collides(self, segments: Tensor, margin: float = 0.0) -> Tensor:
        """``(B,)`` bool: the links come closer than ``margin`` metres to an obstacle (``clearance < margin``)."""
        return self.clearance(segments) < margin

    def __repr__(self) -> str:
        counts = {k: sum(_type_name(o) == k for o in self.obstacles) for k in OBSTACLE_TYPES}
        shapes = ", ".join(f"{n} {k}{'s' if n != 1 else ''}" for k, n in counts.items() if n)
        return f"Scene({self.name!r}, {shapes or 'no obstacles'}, link_radius={self.link_radius:g})"


# ------------------------------------------------------------------ geometry
_Dot = Callable[[Tensor, Tensor], Tensor]  # u · v over the last axis (of length 3), broadcasting the others


@dataclass(frozen=True, eq=False)
class _Rounds:
    """The ``M`` spheres and capsules of a scene, stacked (a sphere is a capsule with ``a = b``)."""

    c0: Tensor  # (M, 3): the ends a of the axes of the M spheres and capsules
    d2: Tensor  # (1, 1, M, 3): their axes b − a
    neg_dd2: Tensor  # (1, 1, M): −|b − a|², −1 where 0
    radius: Tensor  # (M,)


@dataclass(frozen=True, eq=False)
class _Boxes:
    """The ``N`` boxes of a scene, stacked."""

    faces: Tensor  # (N, 2, 3): the boxes' corners low and high
    low: Tensor  # (N, 1, 3)
    high: Tensor  # (N, 1, 3)


@dataclass(frozen=True, eq=False)
class _Stacked:
    """A scene's obstacles stacked by type, in one dtype on one device (see :meth:`Scene._stack`).

    The distances are computed for the spheres and capsules (``rounds``, ``None`` when there are none),
    then for the ``boxes``, each in file order; ``columns`` (``None`` when that is the file order) puts
    them in the file order.
    """

    rounds: _Rounds | None
    boxes: _Boxes | None
    columns: Tensor | None  # (O,) long: the computed column of each obstacle, in file order
    knot_low: Tensor  # (8,): the bounds of the box knots (0 ≤ knot ≤ 1), of a 0 and of a 1
    knot_high: Tensor
    zero: Tensor  # 0-d constants: cheaper in torch ops than Python numbers
    half: Tensor
    minus_half: Tensor
    one: Tensor
    inf: Tensor
    tiny: Tensor  # the smallest normal number
    dot: _Dot  # :func:`_dot_many` with ones in this dtype on this device


_FEW_LINKS = 64
"""Up to this many links (``B L``) a dot product is one torch op (``torch.linalg.vecdot``), beyond it
:func:`_dot_many`."""


def _dot_many(u: Tensor, v: Tensor, ones: Tensor) -> Tensor:
    """``u · v`` over the last axis, broadcasting the others, as a product and a matrix–vector product.

    For large tensors this is several times faster than ``torch.linalg.vecdot``, whose reduction over an
    axis of length 3 is slow; both add ``u₀v₀ + u₁v₁ + u₂v₂`` from left to right (on CPU the results
    agree to the last bit).
    """
    return (u * v) @ ones


def _argsort(values: list) -> list[int]:
    """The indices that sort ``values`` (for a permutation: its inverse)."""
    return sorted(range(len(values)), key=values.__getitem__)


def _norm(v: Tensor) -> Tensor:
    """``|v|`` over the last axis (exactly 0 for ``v = 0``, with a zero gradient there)."""
    return torch.linalg.vector_norm(v, dim=-1)


def _round_distances(a: Tensor, d1: Tensor, m: _Rounds, k: _Stacked, dot: _Dot) -> Tensor:
    """Links ``P(s) = a + s d1`` (``a, d1 (B, L, 1, 3)``) to the spheres and capsules ``m`` -> ``(B, L, M)``.

    ``k`` gives the constants in the dtype and on the device of ``m``.

    The distance between the link and an axis ``Q(t) = c0 + t d2`` (``d2 = 0`` for a sphere) is the
    minimum of ``|P(s) − Q(t)|`` over ``s, t ∈ [0, 1]``, a convex problem. Let ``s₀`` be the minimiser
    for the infinite lines clamped to [0, 1] (by Lagrange's identity, without the cancellation of
    ``|d1|²|d2|² − (d1·d2)²``: ``s = n·(d2 × r) / |n|²``, ``n = d1 × d2``, ``r = a − c0``; 0 for
    parallel axes), ``t₁`` the parameter nearest ``P(s₀)`` and ``s₁`` the one nearest ``Q(t₁)`` (each
    clamped to [0, 1]; 0 on a point). Then ``(s₁, t₁)`` is a closest pair: when ``t₁`` needed no
    clamping, ``(s₀, t₁)`` already is one, and otherwise the minimum lies on the edge ``t = t₁``
    (Ericson, *Real-Time Collision Detection*, 5.1.9). Parallel and point segments need no special case.
    """
    zero, one, d2 = k.zero, k.one, m.d2
    dd1 = dot(d1, d1).clamp_min(k.tiny)  # (B, L, 1); where d1 = 0, the numerators below are 0 too
    w = m.c0 - a  # (B, L, M, 3): c0 − P(0) = −r
    n = torch.linalg.cross(d1, d2)
    nn = dot(n, n)
    s = dot(n, torch.linalg.cross(w, d2)) / torch.where(nn.ne(zero), nn, k.inf)  # parallel: 0, with no gradient
    u = torch.addcmul(w, s.clamp(zero, one).unsqueeze(-1), d1, value=-1)  # c0 − P(s₀)
    t = (dot(u, d2) / m.neg_dd2).clamp(zero, one)  # (P(s₀) − c0)·d2 / |d2|²
    v = torch.addcmul(w, t.unsqueeze(-1), d2)  # Q(t₁) − a
    s = (dot(v, d1) / dd1).clamp(zero, one)
    return (_norm(torch.addcmul(v, s.unsqueeze(-1), d1, value=-1)) - m.radius).clamp_min(zero)  # |Q(t₁) − P(s₁)|


def _box_distances(a: Tensor, d: Tensor, m: _Boxes, k: _Stacked, dot: _Dot) -> Tensor:
    """Links ``a + t d`` (``a, d (B, L, 1, 3)``) to the boxes ``m`` -> ``(B, L, N)`` (``k``: the constants).

    The excess ``e(t) = p(t) − clamp(p(t), low, high)`` of ``p(t) = a + t d`` over the box is affine
    between the knots where a coordinate crosses a face plane (and the ends ``t = 0, 1``), so on each
    of the 7 pieces ``|e|`` is least at ``e(mid) + τ (e(hi) − e(lo))`` with ``τ`` the stationary point
    clipped to [−1/2, 1/2] (0, the middle, on a piece where ``e`` is constant).
    """
    a, d = a.unsqueeze(2), d.unsqueeze(2)  # (B, L, 1, 1, 3)
    knots = (m.faces - a) / torch.where(d.ne(k.zero), d, k.inf)  # (B, L, N, 2, 3); 0 where d = 0
    knots = torch.nn.functional.pad(knots.flatten(-2), (0, 2)).clamp(k.knot_low, k.knot_high)  # and 0, 1
    knots = knots.sort(dim=-1).values  # (B, L, N, 8): 0, the knots in [0, 1], 1
    p = torch.addcmul(a, knots.unsqueeze(-1), d)  # (B, L, N, 8, 3)
    e = p - p.clamp(m.low, m.high)
    de = e.diff(dim=-2)  # (B, L, N, 7, 3): e(hi) − e(lo)
    e = torch.addcmul(e[..., :-1, :], de, k.half)  # e(mid)
    tau = (dot(e, de) / dot(de, de).clamp_min(k.tiny)).clamp(k.minus_half, k.half)  # −τ; 0 where de = 0
    return _norm(torch.addcmul(e, tau.unsqueeze(-1), de, value=-1)).amin(-1)


# ---------------------------------------------------------------------- arm
def arm_links(arm: Arm, theta: Tensor) -> Tensor:
    """The axes of the arm's two links from its forward kinematics.

    Args:
        arm: an :class:`~sensorimotor.plants.arm.Arm` (anything with ``forward_kinematics(theta) (B, 2, 3)``
            giving the elbow and the end).
        theta: joint angles ``(B, 3)``.

    Returns:
        ``(B, 2, 2, 3)``: link 0 from the shoulder (the origin) to the elbow, link 1 from the elbow to the end.
    """
    if not isinstance(theta, Tensor) or theta.ndim != 2 or theta.shape[1] != 3:
        shape = tuple(theta.shape) if isinstance(theta, Tensor) else type(theta).__name__
        raise ValueError(f"theta must be joint angles of shape (B, 3), got {shape}")
    joints = arm.forward_kinematics(theta)  # (B, 2, 3)
    joints = torch.cat([torch.zeros_like(joints[:, :1]), joints], dim=1)  # shoulder, elbow, end
    return torch.stack([joints[:, :-1], joints[:, 1:]], dim=2)


def random_obstacles(
    generator: torch.Generator,
    count: int,
    *,
    reach: float = 1.4,
    inner: float = 0.5,
    z_range: tuple[float, float] = (-0.6, 1.0),
    kinds: tuple[str, ...] = ("sphere", "box", "capsule"),
) -> tuple[Obstacle, ...]:
    """Random obstacles around the arm, drawn from ``generator`` only (same seed, same obstacles).

    Each obstacle's centre lies in the reachable shell ``inner <= |centre| <= reach`` with
    ``z_range[0] <= z <= z_range[1]``; its kind is drawn uniformly from ``kinds``. Spheres have radii
    0.08–0.2 m, boxes sides 0.1–0.35 m (each axis drawn apart), capsules are vertical poles of radius
    0.04–0.08 m and length 0.3–0.8 m centred on the centre. With the default sizes and ``inner`` no
    obstacle contains the shoulder.

    Args:
        generator: the only source of randomness (CPU or CUDA).
        count: how many obstacles (>= 0).
        reach: the shell's outer radius (the arm's reach, ``L₁ + L₂``).
        inner: the shell's inner radius, ``0 <= inner < reach``.
        z_range: the allowed heights of the centres, ``low < high``, meeting the shell.
        kinds: the obstacle types to draw from (names of :data:`OBSTACLE_TYPES`).

    Returns:
        ``count`` obstacles.
    """
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise ValueError(f"count must be an integer >= 0, got {count!r}")
    if not 0 <= inner < reach < math.inf:
        raise ValueError(f"need 0 <= inner < reach < inf, got inner {inner!r} reach {reach!r}")
    z0, z1 = (float(z) for z in z_range)
    if not (z0 < z1 and z0 <= reach and z1 >= -reach):
        raise ValueError(f"z_range must be (low, high) with low < high meeting the shell, got {z_range!r}")
    kinds = tuple(kinds)
    if not kinds or any(k not in OBSTACLE_TYPES for k in kinds):
        raise ValueError(f"kinds must name obstacle types among {', '.join(OBSTACLE_TYPES)}, got {kinds!r}")
    z0, z1 = max(z0, -reach), min(z1, reach)

    def uniform(n: int, low: float, high: float) -> Tensor:
        u = torch.rand(n, generator=generator, device=generator.device, dtype=torch.float64).cpu()
        return low + (high - low) * u

    centres: list[Vec3] = []
    while len(centres) < count:  # rejection sampling in the bounding box of the shell
        xyz = torch.stack([uniform(256, -reach, reach), uniform(256, -reach, reach), uniform(256, z0, z1)], dim=1)
        norm = xyz.norm(dim=1)
        centres += [tuple(c) for c in xyz[(norm >= inner) & (norm <= reach)].tolist()]
    obstacles: list[Obstacle] = []
    for c in centres[:count]:
        kind = kinds[int(torch.randint(len(kinds), (1,), generator=generator, device=generator.device))]
        if kind == "sphere":
            obstacles.append(Sphere(c, float(uniform(1, 0.08, 0.2))))
        elif kind == "box":
            halves = (uniform(3, 0.1, 0.35) / 2).tolist()
            obstacles.append(Box(tuple(x - h for x, h in zip(c, halves)), tuple(x + h for x, h in zip(c, halves))))
        else:
            radius, half = float(uniform(1, 0.04, 0.08)), float(uniform(1, 0.3, 0.8)) / 2
            obstacles.append(Capsule((c[0], c[1], c[2] - half), (c[0], c[1], c[2] + half), radius))
    return tuple(obstacles)
