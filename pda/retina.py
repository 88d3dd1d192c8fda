"""The sensory layer: a coarse population code over a box ``[low, high]ⁿ`` (1997 paper §5.2).

The box is cut into ``Rⁿ`` cells ("pixels"); the 2-D case is the papers' artificial ``R × R``
retina. An object at position ``p`` excites the pixel nearest to ``p`` and its ``3ⁿ − 1``
neighbours (the 9-pixel code in 2-D; pixels off the box are dropped). Each excitation is
inversely proportional to the distance between the pixel centre and ``p``, limited to [0, 1]::

    x_k = min(1, ρ / ‖c_k − p‖),   ρ = radius · h,   h = (high − low) / R

so the nearest pixel responds most. Obstacles enter as occupancy images (1 occupied, 0 free) at
retina resolution or larger; larger images are area-averaged onto the retina.

Pixel order. In 2-D, pixel ``(row, col)`` has its centre at ``x = low + (col + ½)h``,
``y = high − (row + ½)h``: row 0 is the top of the picture, as in image files, and the flat index
is ``row · R + col``. In ``n ≠ 2`` dimensions pixel ``(i₀, …, iₙ₋₁)`` (flat index in C order) has
coordinate ``j`` at ``low + (i_j + ½)h``, the order of :meth:`pda.LateralGraph.lattice`, so pixel
``k`` and lattice node ``k`` are the same cell.
"""

from __future__ import annotations

import itertools
import numbers
import warnings

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from pda import checks
from pda.arrays import Array, cast, clamp, namespace


class Retina(nn.Module):
    """Coarse-coding retina over ``[low, high]ⁿ``.

    Args:
        size: pixels per side ``R``.
        low: lower bound of the state space ``[low, high]ⁿ`` the retina covers.
        high: upper bound of the state space.
        radius: ``ρ / h``, the distance (in pixel spacings) up to which a pixel responds fully.
            The default ½ keeps the nearest pixel in ``[1/√2, 1]``.
        dim: the dimension ``n`` of the state space (2: the papers' retina).
        dtype: of the pixel centres (default: torch's default dtype).

    Example:
        >>> pixels, values = Retina(10, dim=3).code(torch.tensor([[0.05, 0.05, 0.05]]))
        >>> pixels.shape, round(float(values.max()), 3)  # the 27-pixel code; the nearest pixel at full excitation
        (torch.Size([1, 27]), 1.0)
    """

    centres: Tensor
    size: int
    low: float
    high: float
    radius: float
    dim: int
    spacing: float
    _axes: tuple[int, ...]
    _flipped: tuple[bool, ...]
    _pixel_axes: Tensor
    _strides: Tensor

    def __init__(
        self,
        size: int = 20,
        low: float = -1.0,
        high: float = 1.0,
        radius: float = 0.5,
        dim: int = 2,
        dtype: torch.dtype | None = None,
    ):
        super().__init__()
        if isinstance(size, bool) or not isinstance(size, numbers.Integral) or size < 3:
            raise ValueError(
                f"retina size must be a whole number, at least 3 (the 3 × 3 code of a point), got {size!r}"
            )
        if not high > low:
            raise ValueError(f"the state space needs low < high, got [{low}, {high}]")
        if not radius > 0:
            raise ValueError(f"radius must be positive, got {radius}")
        if not (isinstance(dim, int) and dim >= 1):
            raise ValueError(f"dim must be a positive integer, got {dim}")
        self.size, self.low, self.high, self.radius = int(size), float(low), float(high), float(radius)
        self.dim = dim
        self.spacing = (self.high - self.low) / self.size
        # pixel axis j reads state coordinate axes[j], counted from `high` downwards where flipped
        self._axes = (1, 0) if dim == 2 else tuple(range(dim))
        self._flipped = (True, False) if dim == 2 else (False,) * dim
        k = torch.arange(self.size, dtype=dtype or torch.get_default_dtype())
        index = torch.meshgrid(*[k] * dim, indexing="ij")  # pixel multi-indices, C order
        coordinate = [None] * dim
        for j, (axis, flipped) in enumerate(zip(self._axes, self._flipped)):
            offset = (index[j] + 0.5) * self.spacing
            coordinate[axis] = self.high - offset if flipped else self.low + offset
        self.register_buffer("centres", torch.stack(coordinate, -1).reshape(-1, dim))
        # pixel axis j: index ⌊sign_j (x[axes_j] − origin_j) / h⌋ (derived, not saved)
        self.register_buffer("_pixel_axes", torch.tensor(self._axes), persistent=False)
        self.register_buffer("_strides", self.size ** torch.arange(dim - 1, -1, -1), persistent=False)
        self._frames: dict[tuple, tuple] = {}  # per library, dtype and device; made when first used

    @property
    def num_pixels(self) -> int:
        """``P = Rⁿ``."""
        return self.size**self.dim

    def _index(self, positions: Tensor) -> Tensor:
        """``(B, n)`` multi-index (pixel axes, C order) of the pixel nearest to each of ``positions (B, n)``."""
        return self._along_state_axes(positions)[:, self._pixel_axes]

    def _along_state_axes(self, positions: Array, frame: tuple[Array, Array, Array] | None = None) -> Array:
        """``(B, n)`` the nearest pixel's index along the pixel axis that reads each state coordinate
        of ``positions (B, n)`` (a tensor, or a numpy array; ``frame``: their :meth:`_frame`, if known)."""
        xp, (origin, sign, _) = namespace(positions), self._frame(positions) if frame is None else frame
        # (x − low) / h, or (high − x) / h = −(x − high) / h on a flipped axis: the same rounding either way
        x = (positions - origin) * sign
        return clamp(cast(xp.floor(x / self.spacing), xp.int64), 0, self.size - 1)

    def _frame(self, positions: Array) -> tuple[Array, Array, Array]:
        """For every state axis, the origin ``(n,)`` and sign ``(n,)`` of the pixel axis that reads it
        and that axis's stride ``(n,)``, in ``positions``' library, dtype and device."""
        device = positions.device if isinstance(positions, Tensor) else None
        key = (type(positions), positions.dtype, device)
        if key not in self._frames:
            by_state = torch.argsort(self._pixel_axes.cpu())  # state axis i is read by pixel axis by_state[i]
            origin = torch.tensor([self.high if f else self.low for f in self._flipped], dtype=torch.float64)
            sign = torch.tensor([-1.0 if f else 1.0 for f in self._flipped], dtype=torch.float64)
            origin, sign, strides = origin[by_state], sign[by_state], self._strides.cpu()[by_state]
            if device is None:
                dtype = positions.dtype
                self._frames[key] = (origin.numpy().astype(dtype), sign.numpy().astype(dtype), strides.numpy())
            else:
                origin, sign = origin.to(device, positions.dtype), sign.to(device, positions.dtype)
                self._frames[key] = (origin, sign, strides.to(device))
        return self._frames[key]

    def nearest(self, positions: Array) -> Array:
        """``(B,)`` flat index of the pixel nearest to each of ``positions (B, n)`` (a tensor, or a numpy array)."""
        frame = self._frame(positions)
        return (self._along_state_axes(positions, frame) * frame[2]).sum(-1)

    def _flat(self, index: Tensor) -> Tensor:
        return (index * self._strides).sum(-1)

    def code(self, positions: Tensor) -> tuple[Tensor, Tensor]:
        """The ``3ⁿ``-pixel code of point objects at ``positions (B, n)``.

        Returns:
            ``pixels (B, 3ⁿ)`` flat pixel indices, distinct and increasing in every row, and their
            ``values (B, 3ⁿ)``. At the border the ``3ⁿ`` block is shifted inwards and the pixels
            beyond the nearest pixel's neighbours get value 0, so every row stays ``3ⁿ`` distinct pixels.
        """
        checks.in_box("positions", positions, self.low, self.high, self.dim)
        positions = positions.to(self.centres.dtype)
        index = self._index(positions)  # (B, n)
        block = torch.tensor(list(itertools.product(range(3), repeat=self.dim)), device=positions.device)  # (3ⁿ, n)
        cells = (index - 1).clamp(0, self.size - 3)[:, None, :] + block  # (B, 3ⁿ, n), C order: increasing
        near = ((cells - index[:, None, :]).abs() <= 1).all(-1)
        flat = self._flat(cells)
        dist = (self.centres[flat] - positions[:, None, :]).norm(dim=-1)
        rho = self.radius * self.spacing
        # x_k = min(1, ρ / ‖c_k − p‖)   (1997 paper §5.2: inversely proportional to the distance, in [0, 1])
        return flat, (rho / dist.clamp_min(rho)) * near

    def forward(self, positions: Tensor) -> Tensor:
        """Retinal images of point objects.

        Args:
            positions: ``(B, n)`` object positions in ``[low, high]ⁿ``.

        Returns:
            ``(B, R, …, R)`` images (``n`` pixel axes); exactly the ``3ⁿ`` pixels around the nearest
            one are non-zero (fewer at the border).
        """
        flat, value = self.code(positions)
        out = value.new_zeros(value.shape[0], self.num_pixels).scatter_(1, flat, value)
        return out.reshape(-1, *[self.size] * self.dim)

    def sparse(self, positions: Tensor) -> Tensor:
        """The same images as :meth:`forward`, flattened ``(B, P)`` in sparse CSR layout (``3ⁿ`` per row)."""
        flat, value = self.code(positions)
        b, s = value.shape
        rows = torch.arange(0, s * b + 1, s, device=value.device)
        with warnings.catch_warnings():  # torch calls its sparse CSR support "beta"
            warnings.simplefilter("ignore", UserWarning)
            return torch.sparse_csr_tensor(rows, flat.reshape(-1), value.reshape(-1), (b, self.num_pixels))

    def resample(self, images: Tensor) -> Tensor:
        """Occupancy images ``(B, H, W)`` with ``H, W >= R`` → ``(B, R, R)`` by area averaging (2-D retinas)."""
        if self.dim != 2:
            raise ValueError(f"obstacle images are 2-D; this retina is {self.dim}-D: give blocked nodes instead")
        images = checks.images("obstacle image", images, self.size).to(self.centres.dtype)
        if images.shape[1:] == (self.size, self.size):
            return images
        return F.adaptive_avg_pool2d(images[:, None], self.size)[:, 0]

    def extra_repr(self) -> str:
        """The sizes shown in the module's ``repr``."""
        return f"size={self.size}, box=[{self.low:g}, {self.high:g}]^{self.dim}, radius={self.radius:g}"
