"""Per-pixel sample statistics: running mean and variance, mergeable passes, even/odd half buffers.

A :class:`Film` holds, per pixel and channel, the sample count, the mean and the sum of squared
deviations ``M2`` in float64, updated a whole pass of samples at a time with the parallel form
of Welford's algorithm (Chan, Golub and LeVeque 1979): merging a pass of ``n_b`` samples with
mean ``m_b`` and ``M2_b`` into ``(n_a, m_a, M2_a)`` gives::

    n = n_a + n_b,  delta = m_b - m_a,  m = m_a + delta n_b / n,
    M2 = M2_a + M2_b + delta^2 n_a n_b / n

which does not cancel the way ``sum x^2 - n mean^2`` does on bright, nearly constant pixels.
Two half films collect the even and the odd sample indices, so that the squared difference of
their means estimates the error of the full mean without a reference (lesson L9). Merging is
exact and associative up to rounding, and the merge order is fixed by the caller, so the same
passes give the same film bit for bit.

References:
    T. F. Chan, G. H. Golub, R. J. LeVeque, "Updating formulae and a pairwise algorithm for
    computing sample variances", 1979; B. P. Welford, Technometrics 4(3), 1962.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from torchrt.checks import check_samples

__all__ = ["Film", "PixelStats", "each_pixel_once"]


def each_pixel_once(pixel: torch.Tensor, pixels: int) -> bool:
    """Whether ``pixel`` is ``0, 1, ..., pixels - 1`` (a uniform pass's rank): sums need no scatter.

    Pixel indices are in range (checked by the callers), so strictly increasing and ``pixels``
    long means exactly that. One host synchronisation.
    """
    return pixel.numel() == pixels and pixels > 1 and bool((pixel[1:] > pixel[:-1]).all() & (pixel[0] == 0))


@dataclass
class PixelStats:
    """Count, mean and ``M2`` per pixel: (P,) float64 count, (P,C) float64 mean and M2."""

    count: torch.Tensor
    mean: torch.Tensor
    m2: torch.Tensor

    @staticmethod
    def empty(pixels: int, channels: int, device: torch.device | str = "cpu") -> PixelStats:
        """Statistics of no samples."""
        z = torch.zeros(pixels, channels, dtype=torch.float64, device=device)
        return PixelStats(torch.zeros(pixels, dtype=torch.float64, device=device), z, z.clone())

    @staticmethod
    def of_samples(pixel: torch.Tensor, values: torch.Tensor, pixels: int) -> PixelStats:
        """Statistics of a batch of samples: ``values`` (N,C) belonging to ``pixel`` (N,) indices.

        Two passes over the batch (mean, then squared deviations), in float64.
        """
        v = values.double()
        if each_pixel_once(pixel, pixels):
            # One sample per pixel, in pixel order (a uniform pass's rank): no scatter needed.
            return PixelStats(torch.ones(pixels, dtype=torch.float64, device=v.device), v, torch.zeros_like(v))
        count = torch.zeros(pixels, dtype=torch.float64, device=v.device).index_add_(
            0, pixel, torch.ones_like(v[:, 0])
        )
        total = torch.zeros(pixels, v.shape[1], dtype=torch.float64, device=v.device).index_add_(0, pixel, v)
        mean = total / count.clamp(min=1)[:, None]
        dev = v - mean[pixel]
        m2 = torch.zeros_like(total).index_add_(0, pixel, dev * dev)
        return PixelStats(count, mean, m2)

    def merge(self, other: PixelStats) -> PixelStats:
        """The statistics of both sample sets (Chan et al.'s parallel update)."""
        n = self.count + other.count
        safe = n.clamp(min=1)[:, None]
        delta = other.mean - self.mean
        mean = self.mean + delta * (other.count[:, None] / safe)
        m2 = self.m2 + other.m2 + delta * delta * (self.count * other.count)[:, None] / safe
        return PixelStats(n, torch.where(n[:, None] > 0, mean, 0.0), m2)

    def variance(self) -> torch.Tensor:
        """(P,C) unbiased sample variance ``M2 / (n - 1)`` (0 where n < 2)."""
        return torch.where(self.count[:, None] > 1, self.m2 / (self.count - 1).clamp(min=1)[:, None], 0.0)

    def variance_of_mean(self) -> torch.Tensor:
        """(P,C) estimated variance of the pixel mean: sample variance / n."""
        return self.variance() / self.count.clamp(min=1)[:, None]


class Film:
    """Accumulates samples into full, even-index and odd-index statistics.

    Args:
        height: image height.
        width: image width.
        channels: values per sample (3 for colour).
        device: where the buffers live.

    Example:
        >>> film = Film(1, 2, channels=1)
        >>> film.add(torch.tensor([0, 0, 1]), torch.tensor([0, 1, 0]), torch.tensor([[1.0], [3.0], [5.0]]))
        >>> film.mean()[:, 0].tolist(), film.stats.count.tolist()
        ([2.0, 5.0], [2.0, 1.0])
    """

    def __init__(self, height: int, width: int, channels: int = 3, device: torch.device | str = "cpu") -> None:
        if width < 1 or height < 1 or channels < 1:
            raise ValueError(f"a film needs positive height, width and channels, got {height}x{width}x{channels}")
        self.width, self.height, self.channels = width, height, channels
        p = width * height
        self.stats = PixelStats.empty(p, channels, device)
        self.even = PixelStats.empty(p, channels, device)
        self.odd = PixelStats.empty(p, channels, device)

    @property
    def num_pixels(self) -> int:
        """Pixels in the film."""
        return self.width * self.height

    def add(self, pixel: torch.Tensor, index: torch.Tensor, values: torch.Tensor) -> None:
        """Merge a pass of samples: (N,) pixel indices, (N,) sample indices, (N,C) values.

        Raises:
            ValueError: mismatched shapes, pixels out of range, or non-finite values (nothing is
                merged then, so the film is never poisoned by a NaN).
        """
        check_samples(pixel, values, self.channels, self.num_pixels, index)
        p = self.num_pixels
        batch = PixelStats.of_samples(pixel, values, p)
        self.stats = self.stats.merge(batch)
        even = (index % 2) == 0
        num_even = int(even.sum())
        if num_even == even.numel():  # a batch of one parity (a uniform pass's rank): its statistics as they are
            self.even = self.even.merge(batch)
        elif num_even == 0:
            self.odd = self.odd.merge(batch)
        else:
            self.even = self.even.merge(PixelStats.of_samples(pixel[even], values[even], p))
            self.odd = self.odd.merge(PixelStats.of_samples(pixel[~even], values[~even], p))

    def merge(self, other: Film) -> Film:
        """A film holding the samples of both (same size); ``self`` and ``other`` are unchanged."""
        if (other.width, other.height, other.channels) != (self.width, self.height, self.channels):
            raise ValueError("films of different size or channel count cannot be merged")
        out = Film(self.height, self.width, self.channels, self.stats.mean.device)
        out.stats = self.stats.merge(other.stats)
        out.even, out.odd = self.even.merge(other.even), self.odd.merge(other.odd)
        return out

    def mean(self) -> torch.Tensor:
        """(P,C) float64 pixel means."""
        return self.stats.mean

    def variance_of_mean(self) -> torch.Tensor:
        """(P,C) float64 estimated variance of each pixel mean."""
        return self.stats.variance_of_mean()

    def relative_variance(self, eps: float = 1e-2) -> torch.Tensor:
        """(P,C) variance of the mean over ``mean^2 + eps`` (the relMSE the pixel is expected to have)."""
        return self.variance_of_mean() / (self.mean() ** 2 + eps)

    def half_buffer_error(self) -> torch.Tensor:
        """(P,C) reference-free estimate of the full mean's squared error: ``(mean_even - mean_odd)^2 / 4``.

        With equal halves the difference of two independent means has variance
        ``2 sigma^2 / (n/2) = 4 sigma^2 / n``, four times the variance of the full mean.
        """
        return (self.even.mean - self.odd.mean) ** 2 / 4.0
