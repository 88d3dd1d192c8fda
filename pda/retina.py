"""The sensory layer: an artificial R×R retina covering the state space (SPEC §4; 000 §5.2).

An object at position ``p`` excites the pixel nearest to ``p`` and its 8 neighbours (pixels off
the retina are dropped). Each excitation is inversely proportional to the distance between the
pixel centre and ``p``, limited to [0, 1]::

    x_k = min(1, ρ / ‖c_k − p‖),   ρ = radius · h,   h = (high − low) / R

so the nearest pixel responds most. Obstacles enter as occupancy images (1 occupied, 0 free) at
retina resolution or larger; larger images are area-averaged onto the retina.

Pixel ``(row, col)`` has its centre at ``x = low + (col + ½)h``, ``y = high − (row + ½)h``: row 0
is the top of the picture, as in image files. Flattened pixel index: ``row · R + col``.
"""

from __future__ import annotations

import warnings

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from pda import _checks


class Retina(nn.Module):
    """Coarse-coding retina.

    Args:
        size: pixels per side ``R``.
        low: lower bound of the state space ``[low, high]²`` the retina covers.
        high: upper bound of the state space.
        radius: ``ρ / h``, the distance (in pixel spacings) up to which a pixel responds fully.
            The default ½ keeps the nearest pixel in ``[1/√2, 1]``.
    """

    centres: Tensor

    def __init__(self, size: int = 20, low: float = -1.0, high: float = 1.0, radius: float = 0.5):
        super().__init__()
        if size < 3:
            raise ValueError(f"retina size must be at least 3 (the 3 × 3 code of a point), got {size}")
        if not high > low:
            raise ValueError(f"the state space needs low < high, got [{low}, {high}]")
        if not radius > 0:
            raise ValueError(f"radius must be positive, got {radius}")
        self.size, self.low, self.high, self.radius = int(size), float(low), float(high), float(radius)
        self.spacing = (self.high - self.low) / self.size
        k = torch.arange(self.size, dtype=torch.get_default_dtype())
        rows, cols = torch.meshgrid(k, k, indexing="ij")
        centres = torch.stack([self.low + (cols + 0.5) * self.spacing, self.high - (rows + 0.5) * self.spacing], -1)
        self.register_buffer("centres", centres.reshape(-1, 2))

    def pixel(self, positions: Tensor) -> tuple[Tensor, Tensor]:
        """Row and column ``(B,)`` of the pixel nearest to each of ``positions (B, 2)``."""
        col = ((positions[:, 0] - self.low) / self.spacing).floor().long().clamp(0, self.size - 1)
        row = ((self.high - positions[:, 1]) / self.spacing).floor().long().clamp(0, self.size - 1)
        return row, col

    def code(self, positions: Tensor) -> tuple[Tensor, Tensor]:
        """The 9-pixel code of point objects at ``positions (B, 2)``.

        Returns:
            ``pixels (B, 9)`` flat pixel indices, distinct and increasing in every row, and their
            ``values (B, 9)``. At the border the 3 × 3 block is shifted inwards and the pixels
            beyond the nearest pixel's neighbours get value 0, so every row stays 9 distinct pixels.
        """
        _checks.in_box("positions", positions, self.low, self.high, 2)
        positions = positions.to(self.centres.dtype)
        row, col = self.pixel(positions)
        d = torch.arange(3, device=positions.device)
        rows = ((row - 1).clamp(0, self.size - 3)[:, None, None] + d[None, :, None]).expand(-1, 3, 3).reshape(-1, 9)
        cols = ((col - 1).clamp(0, self.size - 3)[:, None, None] + d[None, None, :]).expand(-1, 3, 3).reshape(-1, 9)
        near = ((rows - row[:, None]).abs() <= 1) & ((cols - col[:, None]).abs() <= 1)
        flat = rows * self.size + cols
        dist = (self.centres[flat] - positions[:, None, :]).norm(dim=-1)
        rho = self.radius * self.spacing
        # x_k = min(1, ρ / ‖c_k − p‖)   (000 §5.2: inversely proportional to the distance, in [0, 1])
        return flat, (rho / dist.clamp_min(rho)) * near

    def forward(self, positions: Tensor) -> Tensor:
        """Retinal images of point objects.

        Args:
            positions: ``(B, 2)`` object positions in ``[low, high]²``.

        Returns:
            ``(B, R, R)`` images; exactly the 9 pixels around the nearest one are non-zero
            (fewer at the border).
        """
        flat, value = self.code(positions)
        out = value.new_zeros(value.shape[0], self.size * self.size).scatter_(1, flat, value)
        return out.reshape(-1, self.size, self.size)

    def sparse(self, positions: Tensor) -> Tensor:
        """The same images as :meth:`forward`, flattened ``(B, P)`` in sparse CSR layout (9 per row)."""
        flat, value = self.code(positions)
        b = value.shape[0]
        rows = torch.arange(0, 9 * b + 1, 9, device=value.device)
        with warnings.catch_warnings():  # torch calls its sparse CSR support "beta"
            warnings.simplefilter("ignore", UserWarning)
            return torch.sparse_csr_tensor(rows, flat.reshape(-1), value.reshape(-1), (b, self.size**2))

    def resample(self, images: Tensor) -> Tensor:
        """Occupancy images ``(B, H, W)`` with ``H, W >= R`` → ``(B, R, R)`` by area averaging."""
        images = _checks.images("obstacle image", images, self.size).to(self.centres.dtype)
        if images.shape[1:] == (self.size, self.size):
            return images
        return F.adaptive_avg_pool2d(images[:, None], self.size)[:, 0]

    def extra_repr(self) -> str:
        return f"size={self.size}, box=[{self.low:g}, {self.high:g}]², radius={self.radius:g}"
