"""Training targets of `minivla`'s supervised keypoints: where a world point lands on the patch grid.

Paper: Section 3 (the frozen VLA's action decoder must read where the object is from the patch
tokens). Regressing the object's world position through the spatial-softmax keypoints taught the
encoder too little in an hour of CPU training (docs/minivla.md); a per-patch target (which token holds
the cup, which the hand) is the dense signal a detection head gets. The target comes from the
recorded privileged object position (and the TCP from ``observation.state``) projected through the
benchmark cell's camera, a MuJoCo look-at ``fovy`` camera (``lerobot_ahead.sim.scene_builder.CameraPose``:
square pixels, ``f = H / (2 tan(fovy / 2))``). The projection trains the keypoints and votes; the voting
head's camera readout (``vote_readout="camera"``) also back-projects its voted points at inference.
"""

import math

import torch
from torch import Tensor, nn


class PinholeGrid(nn.Module):
    """World points -> (row, col) on the patch grid, in patches, for a look-at camera (as the sim's ``CameraPose``).

    Image row 0 is the top (as rendered), pixel centres at half-integers; patch ``(r, c)`` covers pixel rows
    ``16 r .. 16 r + 15``, so a point's patch coordinate is ``pixel / patch_size - 0.5`` (patch centres integral).
    """

    def __init__(self, position: list[float], target: list[float], fovy_deg: float, image_size: int, patch: int):
        super().__init__()
        eye, look = torch.tensor(position, dtype=torch.float64), torch.tensor(target, dtype=torch.float64)
        forward = (look - eye) / (look - eye).norm()
        right = torch.linalg.cross(forward, torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64))
        right = right / right.norm()
        up = torch.linalg.cross(right, forward)
        self.register_buffer("eye", eye.float(), persistent=False)
        self.register_buffer("axes", torch.stack([right, up, forward]).float(), persistent=False)  # (3, 3) rows
        self.focal_px = image_size / (2.0 * math.tan(math.radians(fovy_deg) / 2.0))
        self.image_size, self.patch = image_size, patch

    def forward(self, points: Tensor) -> Tensor:
        camera = (points - self.eye) @ self.axes.T  # (B, 3): right, up, depth
        depth = camera[:, 2].clamp(min=1e-3)
        col_px = self.image_size / 2 + self.focal_px * camera[:, 0] / depth
        row_px = self.image_size / 2 - self.focal_px * camera[:, 1] / depth
        return torch.stack([row_px, col_px], dim=-1) / self.patch - 0.5

    def back_project(self, grid_points: Tensor, height: Tensor) -> Tensor:
        """(B, 2) (row, col) in patches and (B,) world heights -> (B, 3) world points: where each pixel's ray
        meets the horizontal plane at that height (the inverse of :meth:`forward` for points at that height).
        The camera looks down: a ray at or above the horizon is clamped to a far point, not a division by 0."""
        pixels = (grid_points + 0.5) * self.patch
        right = (pixels[:, 1] - self.image_size / 2) / self.focal_px
        up = (self.image_size / 2 - pixels[:, 0]) / self.focal_px
        rays = torch.stack([right, up, torch.ones_like(right)], dim=-1) @ self.axes  # (B, 3) world directions
        reach = (height - self.eye[2]) / rays[:, 2].clamp(max=-1e-3)  # rays at or above the horizon: far away
        return self.eye + reach[:, None] * rays


def soft_patch_targets(centres: Tensor, side: int, sigma: float) -> Tensor:
    """(B, 2) (row, col) in patches -> (B, N) Gaussian distribution over the row-major grid's patch centres."""
    rows, cols = torch.meshgrid(torch.arange(side), torch.arange(side), indexing="ij")
    grid = torch.stack([rows, cols], dim=-1).flatten(0, 1).to(centres)  # (N, 2)
    log_weight = -((grid[None] - centres[:, None]) ** 2).sum(-1) / (2.0 * sigma**2)
    return log_weight.softmax(dim=-1)
