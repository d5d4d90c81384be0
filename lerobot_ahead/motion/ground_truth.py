"""The simulator's privileged per-patch flow, presented like an estimator's pooled output.

Not an image estimator: the MuJoCo scenes know every body's motion and the dataset stores the
resulting per-patch flow (DESIGN.md "Simulation rules": ground truth is for tests, experts and
oracles, never for evaluated policies). Datasets keep N-D features flat (lerobot issue #2445), so a
frame's entry is ``N * 2`` floats: patch-major in row-major grid order, ``(x, y)`` per patch, in
pixels of displacement per frame, the same units a pooled estimator flow has before ``x fps``.

Which pair of frames an entry describes is a convention the paper itself leaves open (Appendix A
uses ``F_{t-1:t}`` for ``V_t``; Eq. ``encoding`` in Phase 1 writes ``RAFT(o_i, o_{i+1})``), so
:class:`GroundTruthPatchFlow` takes it as a parameter:

- ``"backward"`` (default, this package's convention for ``V_t``): entry ``t`` is the flow from
  frame ``t-1`` to ``t``; entry 0 has no previous frame and is ignored;
- ``"forward"``: entry ``t`` is the flow from frame ``t`` to ``t+1``; the last entry is ignored.
"""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np

from lerobot_ahead.motion.errors import InvalidParameterError, PatchGridError

GroundTruthConvention = Literal["backward", "forward"]


class GroundTruthPatchFlow:
    """Per-patch ground-truth flow of one episode, as pair flows ``(T-1, N, 2)`` in pixels."""

    name: ClassVar[str] = "ground_truth"

    def __init__(
        self,
        patch_flows: np.ndarray,
        grid_shape: tuple[int, int] = (14, 14),
        convention: GroundTruthConvention = "backward",
    ) -> None:
        """``patch_flows``: ``(T, N*2)`` as stored, or ``(T, N, 2)`` / ``(T, rows, cols, 2)``."""
        if convention not in ("backward", "forward"):
            raise InvalidParameterError(f"convention must be 'backward' or 'forward', got {convention!r}")
        flows = np.asarray(patch_flows, dtype=np.float32)
        num_patches = grid_shape[0] * grid_shape[1]
        if flows.ndim < 2 or flows[0].size != num_patches * 2:
            raise PatchGridError(
                f"ground-truth flow of shape {flows.shape} does not hold {num_patches} patches x 2 per "
                f"frame for grid {grid_shape}; expected (T, {num_patches * 2}) or (T, {num_patches}, 2)"
            )
        self.grid_shape = grid_shape
        self.convention = convention
        self._flows = flows.reshape(len(flows), num_patches, 2)  # (T, N, 2)

    @property
    def num_frames(self) -> int:
        """Number of frames ``T`` of the episode."""
        return len(self._flows)

    def pair_patch_flows(self) -> np.ndarray:
        """``(T-1, N, 2)``: entry ``t-1`` is the flow from frame ``t-1`` to frame ``t``."""
        return self._flows[1:] if self.convention == "backward" else self._flows[:-1]

    def patch_flow_into(self, frame_index: int) -> np.ndarray | None:
        """``(N, 2)`` flow from frame ``frame_index - 1`` to ``frame_index``; None for frame 0."""
        if not 0 <= frame_index < self.num_frames:
            raise IndexError(f"frame_index {frame_index} outside episode of {self.num_frames} frames")
        return None if frame_index == 0 else self.pair_patch_flows()[frame_index - 1]

    def __repr__(self) -> str:
        return f"GroundTruthPatchFlow(frames={self.num_frames}, grid={self.grid_shape}, {self.convention})"
