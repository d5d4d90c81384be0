"""Gaussians of pooled VLA features and the Fréchet distance between them.

Paper: Appendix A, "Training Protocol", Phase 2 (Stage 3): a sequence's feature-distance factor
comes from the Fréchet distance between its VLA features and the deployment distributions. Both
sides are Gaussians ``N(mu, Sigma)`` over per-frame features (here: a frame's patch tokens averaged
over the patches, ``d``-dimensional); between two Gaussians the Fréchet (2-Wasserstein) distance is::

    d^2 = |mu_1 - mu_2|^2 + tr(S_1) + tr(S_2) - 2 tr((S_2^{1/2} S_1 S_2^{1/2})^{1/2})

(the quantity FID reports is this ``d^2``; :func:`frechet_distance` returns ``d``).

Numerics. ``scipy.linalg.sqrtm`` of a product of covariances is neither symmetric nor, for
rank-deficient covariances, well defined (it returns complex round-off). Everything here goes
through symmetric eigendecompositions instead: ``S_2^{1/2}`` from ``eigh`` with negative round-off
eigenvalues clipped to 0, then the eigenvalues of the symmetric PSD ``S_2^{1/2} S_1 S_2^{1/2}``
(``eigvalsh``, clipped likewise), whose square roots sum to the trace term. Rank-deficient
covariances need no special case: nothing is inverted. They are the rule, not the exception: an
episode of ``L`` frames has a covariance of rank at most ``L - 1``, usually far below ``d``.
:func:`frechet_distance_to` uses that rank: with ``S_1 = X^T X`` (``X`` the centered frames over
``sqrt(L - 1)``), ``S_2^{1/2} S_1 S_2^{1/2} = Y^T Y`` for ``Y = X S_2^{1/2}`` shares its non-zero
eigenvalues with the ``L x L`` matrix ``Y Y^T``: ``O(L d^2)`` per episode instead of ``O(d^3)``.
"""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Gaussian:
    """Mean ``(d,)`` and covariance ``(d, d)`` (unbiased, ``ddof=1``; zero for a single frame) of ``count`` frames."""

    mean: np.ndarray
    covariance: np.ndarray
    count: int


def psd_sqrt(matrix: np.ndarray) -> np.ndarray:
    """Symmetric square root of a symmetric PSD matrix (negative round-off eigenvalues clipped to 0)."""
    values, vectors = np.linalg.eigh((matrix + matrix.T) / 2)
    return (vectors * np.sqrt(values.clip(min=0.0))) @ vectors.T


class GaussianAccumulator:
    """Mean and covariance of frames given in batches, in float64 (Chan et al.'s pairwise update).

    Each batch is centered on its own mean before its scatter matrix is added, so a large common
    offset of the features costs no precision (a plain running sum of outer products would).
    """

    def __init__(self, dim: int) -> None:
        self.count = 0
        self.mean = np.zeros(dim)
        self.scatter = np.zeros((dim, dim))  # sum of (x - mean)(x - mean)^T

    def update(self, frames: np.ndarray) -> None:
        """Add ``frames (n, d)``."""
        frames = np.asarray(frames, dtype=np.float64)
        n = len(frames)
        if n == 0:
            return
        batch_mean = frames.mean(0)
        centered = frames - batch_mean
        delta = batch_mean - self.mean
        total = self.count + n
        self.scatter += centered.T @ centered + np.outer(delta, delta) * (self.count * n / total)
        self.mean = self.mean + delta * (n / total)
        self.count = total

    def gaussian(self) -> Gaussian:
        if self.count == 0:
            raise ValueError("no frames were added: a Gaussian needs at least one")
        covariance = self.scatter / (self.count - 1) if self.count > 1 else np.zeros_like(self.scatter)
        return Gaussian(self.mean.copy(), covariance, self.count)


def fit_gaussian(frames: np.ndarray) -> Gaussian:
    """The Gaussian of ``frames (n, d)`` (what :class:`GaussianAccumulator` gives in one batch)."""
    accumulator = GaussianAccumulator(np.asarray(frames).shape[1])
    accumulator.update(frames)
    return accumulator.gaussian()


def _distance(mean_term: float, trace_1: float, trace_2: float, eigenvalues: np.ndarray) -> float:
    squared = mean_term + trace_1 + trace_2 - 2.0 * float(np.sqrt(eigenvalues.clip(min=0.0)).sum())
    return float(np.sqrt(max(squared, 0.0)))  # round-off can make an exact 0 slightly negative


def frechet_distance(a: Gaussian, b: Gaussian) -> float:
    """Fréchet distance ``d`` (not ``d^2``) between two Gaussians, any ranks (module docstring)."""
    root_b = psd_sqrt(b.covariance)
    product = root_b @ a.covariance @ root_b
    eigenvalues = np.linalg.eigvalsh((product + product.T) / 2)
    mean_term = float(np.sum((a.mean - b.mean) ** 2))
    return _distance(mean_term, float(np.trace(a.covariance)), float(np.trace(b.covariance)), eigenvalues)


@dataclass(frozen=True)
class Reference:
    """A deployment distribution prepared for many :func:`frechet_distance_to` calls."""

    gaussian: Gaussian
    root: np.ndarray  # S^{1/2}, (d, d)
    trace: float

    @classmethod
    def of(cls, gaussian: Gaussian) -> "Reference":
        return cls(gaussian, psd_sqrt(gaussian.covariance), float(np.trace(gaussian.covariance)))


def frechet_distance_to(frames: np.ndarray, reference: Reference) -> float:
    """Fréchet distance between the Gaussian of ``frames (L, d)`` and ``reference``, in ``O(L d^2)``.

    Equal to ``frechet_distance(fit_gaussian(frames), reference.gaussian)`` (module docstring).
    """
    frames = np.asarray(frames, dtype=np.float64)
    length, dim = frames.shape
    mean = frames.mean(0)
    scaled = (frames - mean) / np.sqrt(max(length - 1, 1))  # X with S_1 = X^T X (zero for one frame)
    y = scaled @ reference.root  # (L, d)
    gram = y @ y.T if length <= dim else y.T @ y  # same non-zero eigenvalues; the smaller one
    eigenvalues = np.linalg.eigvalsh(gram)
    mean_term = float(np.sum((mean - reference.gaussian.mean) ** 2))
    return _distance(mean_term, float(np.sum(scaled**2)), reference.trace, eigenvalues)


def rank_percentile_factors(distances: np.ndarray, low: float = 1.0, high: float = 5.0) -> np.ndarray:
    """Feature factor per sequence from its distance: ``high`` for the closest, ``low`` for the farthest,
    linear in the rank in between (ties share their average rank; a single sequence gets ``high``).

    ``factor = high - (high - low) * (rank - 1) / (n - 1)`` with rank 1 the closest. Why ranks: the
    paper fixes only the range (1 to 5 times); the scale of the distances depends on the backbone, the
    token width and the episode length (a short episode's covariance is low-rank, which alone adds
    ``tr(S_deployment)``-sized terms), and a few outlying sequences would compress a linear map of raw
    distances. Ranks are invariant to all of that; the price is that the factors are relative to the
    corpus (the closest sequence gets ``high`` even if nothing is close).
    """
    distances = np.asarray(distances, dtype=np.float64)
    n = len(distances)
    if n == 0:
        return np.zeros(0)
    if not np.isfinite(distances).all():
        raise ValueError("distances must be finite")
    if n == 1:
        return np.full(1, float(high))
    order = np.argsort(distances, kind="stable")
    ranks = np.empty(n)
    ranks[order] = np.arange(n, dtype=np.float64)
    _, inverse = np.unique(distances, return_inverse=True)
    ranks = (np.bincount(inverse, ranks) / np.bincount(inverse))[inverse]  # ties: average rank
    return high - (high - low) * ranks / (n - 1)
