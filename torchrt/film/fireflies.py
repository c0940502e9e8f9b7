"""Firefly handling: per-sample clamping and the cascaded re-weighting of Zirr, Hanika and Dachsbacher (2018).

Fireflies are rare samples of very high contribution (a caustic path found by a diffuse bounce,
a glossy reflection of a small light). They are part of an unbiased estimate, but at a few
samples per pixel one of them dominates its pixel for thousands of samples to come.

:func:`clamp_samples` is the blunt remedy every production renderer offers: each sample's value
is cut to a maximum (Pharr's "c = min(c, 3)"; lesson L14). It is biased at every sample count,
and the energy it removes never comes back.

:class:`CascadedFilm` is the consistent remedy of Zirr, Hanika and Dachsbacher 2018. Each
sample is split, by its luminance ``L``, between two of ``count`` framebuffers ("cascades")
whose scales grow geometrically, ``tau_i = min_value * base^i``. For ``tau_j <= L < tau_(j+1)``
the lower cascade receives the fraction::

    w_j = (tau_j / L - 1 / base) / (1 - 1 / base),     w_(j+1) = 1 - w_j

of the sample (all of it below ``tau_0``), so the cascades add up to the plain sum exactly and a
sample never contributes more than ``tau_i`` of luminance to cascade ``i``: ``lum(S_i) / tau_i``
is a lower bound on how many samples of cascade ``i``'s brightness the pixel has seen. At the end
(:meth:`CascadedFilm.estimate`) each cascade is weighted by a reliability ``r_i`` in ``[0, 1]``
and the estimate is ``sum_i r_i S_i / N``. The reliability averages two indicators:

* count-based: ``c_i = (lum(S_(i-1)) / tau_(i-1) + lum(S_i) / tau_i + lum(S_(i+1)) / tau_(i+1)) / kappa``,
  the number of samples at and around this energy level, in units of ``kappa``; from it the
  3x3 box mean ``c_i^box`` decides: ``c_i^box - 1/kappa`` if that is negative (the whole
  neighbourhood has not sampled this level: an isolated firefly), else the pixel's own
  ``c_i - 1/kappa`` (one sample alone is never enough);
* colour-based: ``N lum(E_(<i)) / (kappa tau_i)``, how many samples of this level the image
  composed from the lower cascades could absorb (bright pixels tolerate bright samples),
  floored at a minimum image brightness ``min_luminance`` and, for ``kappa > 1``, relaxed by up
  to ``1 + 0.6 (base - 1)`` (the authors' allowance for "optimising for error" instead of the
  expectation).

``r_i = clamp((count + colour) / 2, 0, 1)``, composed from the lowest cascade up, so that the
colour indicator of cascade ``i`` sees the result of cascades ``0..i-1``. The lowest cascade is
always trusted, ``r_0 = 1``: no sample gives it more than ``tau_0`` of luminance (what a caller declares
harmless by choosing ``min_value``), and a sample dimmer than ``tau_0`` counts only ``L / tau_0``,
so the count test would otherwise reject dark pixels at low sample counts. As ``N`` grows both
indicators grow linearly in ``N`` for any energy level the pixel's integrand really has, every
``r_i`` reaches 1 and the estimate becomes the plain mean: the bias vanishes (consistency), while
at low ``N`` isolated bright samples are down-weighted instead of dominating. ``kappa`` trades
bias for variance (larger: more samples required before a level is trusted). The plain mean is
always recoverable (:meth:`CascadedFilm.plain_mean`): the method is non-destructive.

Implemented after the paper's practical algorithm (framebuffer cascades, the splatting weights,
the count- and colour-based reliability estimates) as the authors' public re-weighting tool
(``cg.ivd.kit.edu/rwmc.php``, splatting and GLSL re-weighting) realises it, whose constants (the
0.05 brightness floor, the 0.6 relaxation) are kept; equation numbers are not cited because only
the abstract and that tool were at hand. Two deliberate differences: ``r_0 = 1`` (above), and a
sample brighter than the top cascade goes wholly into the top cascade (the tool scales it down
to ``tau_top``), so that the cascades always sum to the plain sum exactly and nothing is lost
before the re-weighting decides.

The optional :func:`reject_outliers` is a simplified form of the density-based rejection of
DeCoro, Weyrich and Rusinkiewicz 2010: a sample whose neighbourhood in joint image and colour
space (here: nearby pixels times a band of log-luminance) holds too few other samples is an
outlier and is dropped. It needs the individual samples and, unlike re-weighting, it is biased
at every sample count: the rejected energy never returns.

References:
    C. DeCoro, T. Weyrich, S. Rusinkiewicz, "Density-based outlier rejection in Monte Carlo
    rendering", Computer Graphics Forum 29(7) (Pacific Graphics), 2010.
    T. Zirr, J. Hanika, C. Dachsbacher, "Re-weighting firefly samples for improved finite-sample
    Monte Carlo estimates", Computer Graphics Forum 37(6), 2018.
    M. Pharr, talk on practical path tracing, the clamping slide (lesson L14: ``c = min(c, 3)``).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from torchrt.channels import luminance
from torchrt.checks import check_samples

__all__ = ["CLAMP_MODES", "CascadedFilm", "DensityFilm", "cascade_split", "clamp_samples", "reject_outliers"]

CLAMP_MODES = ("luminance", "channel")

def clamp_samples(values: torch.Tensor, max_value: float, mode: str = "luminance") -> tuple[torch.Tensor, torch.Tensor]:
    """Clamp each sample's contribution (Pharr: ``c = min(c, max_value)``; lesson L14).

    Args:
        values: (..., 3) sample values (usually (N,3)).
        max_value: the largest value a sample may keep (> 0).
        mode: ``"luminance"`` scales the whole RGB so that its luminance is at most ``max_value``
            (the colour is kept); ``"channel"`` clamps each channel to ``max_value`` (a saturated
            firefly turns whiter).

    Returns:
        ``(clamped, energy_removed)``, both shaped like ``values``, ``clamped + energy_removed == values``.

    Example:
        >>> c, removed = clamp_samples(torch.tensor([[10.0, 10.0, 10.0], [0.5, 0.5, 0.5]]), 2.0)
        >>> c[:, 0].tolist(), removed[:, 0].tolist()
        ([2.0, 0.5], [8.0, 0.0])
    """
    if mode not in CLAMP_MODES:
        raise ValueError(f"unknown clamp mode {mode!r}; available: {', '.join(CLAMP_MODES)}")
    if not max_value > 0:
        raise ValueError(f"max_value must be > 0, got {max_value}")
    if values.ndim < 1 or values.shape[-1] != 3:
        raise ValueError(f"values must be (..., 3) RGB, got {list(values.shape)}")
    if mode == "channel":
        clamped = values.clamp(max=max_value)
    else:
        lum = luminance(values)
        scale = torch.where(lum > max_value, max_value / lum.clamp(min=max_value), torch.ones_like(lum))
        clamped = values * scale[..., None]
    return clamped, values - clamped


def cascade_split(lum: torch.Tensor, base: float, count: int, min_value: float) -> tuple[torch.Tensor, torch.Tensor]:
    """The lower cascade index ``j`` (N,) and its weight ``w_j`` (N,) for samples of luminance ``lum``.

    With ``tau_i = min_value base^i``: ``w_j = (tau_j / L - 1/base) / (1 - 1/base)`` for
    ``tau_j <= L < tau_(j+1)`` (Zirr et al. 2018, cascaded splatting), 1 below ``tau_0`` and 0 at or above the
    top scale; cascade ``j + 1`` receives ``1 - w_j``. ``j`` lies in ``[0, count - 2]``.

    Example:
        >>> j, w = cascade_split(torch.tensor([0.5, 1.0, 8.0, 4.0, 1e9]), 8.0, 4, 1.0)
        >>> j.tolist(), [round(x, 4) for x in w.tolist()]
        ([0, 0, 1, 0, 2], [1.0, 1.0, 1.0, 0.1429, 0.0])
    """
    lum = lum.double()
    ratio = (lum / min_value).clamp(min=1.0)
    j = torch.floor(torch.log(ratio) / math.log(base) + 1e-12).clamp(0, count - 2).long()
    tau_j = min_value * torch.pow(torch.tensor(base, dtype=torch.float64, device=lum.device), j.double())
    inv_b = 1.0 / base
    w = (tau_j / lum.clamp(min=tau_j) - inv_b) / (1.0 - inv_b)
    w = torch.where(lum <= tau_j, torch.ones_like(w), w.clamp(0.0, 1.0))
    return j, w


def _check_size(height: int, width: int) -> None:
    if width < 1 or height < 1:
        raise ValueError(f"a film needs positive height and width, got {height}x{width} (HxW)")


def _box3(x: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Mean over each pixel's 3x3 neighbourhood (inside the image only) of (K, P) per-pixel values."""
    img = x.reshape(x.shape[0], 1, height, width)
    return F.avg_pool2d(img, 3, stride=1, padding=1, count_include_pad=False).reshape(x.shape)


class CascadedFilm:
    """Framebuffer cascades for firefly re-weighting (Zirr, Hanika and Dachsbacher 2018).

    Args:
        height: image height.
        width: image width.
        base: ratio between consecutive cascade scales (the paper's default 8).
        count: number of cascades (the paper's default 6; at least 2).
        min_value: scale of the lowest cascade, ``tau_0`` (the paper's default 1); samples up to it
            are never down-weighted by the count test.
        device: where the buffers live.

    Attributes:
        sums: (count, P, 3) float64 per-cascade sums of the splatted sample values.
        samples: (P,) float64 samples added per pixel.
        scales: (count,) float64 cascade scales ``tau_i``.

    Example:
        >>> film = CascadedFilm(1, 1, count=3)
        >>> film.add(torch.zeros(2, dtype=torch.long), torch.tensor([[0.5, 0.5, 0.5], [4.0, 4.0, 4.0]]))
        >>> [round(v, 4) for v in film.sums[:, 0, 0].tolist()], round(film.plain_mean()[0, 0].item(), 12)
        ([1.0714, 3.4286, 0.0], 2.25)
    """

    def __init__(
        self,
        height: int,
        width: int,
        base: float = 8.0,
        count: int = 6,
        min_value: float = 1.0,
        device: torch.device | str = "cpu",
    ) -> None:
        _check_size(height, width)
        if not base > 1:
            raise ValueError(f"base must be > 1, got {base}")
        if count < 2:
            raise ValueError(f"count must be >= 2 cascades, got {count}")
        if not min_value > 0:
            raise ValueError(f"min_value must be > 0, got {min_value}")
        self.width, self.height = width, height
        self.base, self.count, self.min_value = float(base), int(count), float(min_value)
        p = width * height
        self.sums = torch.zeros(count, p, 3, dtype=torch.float64, device=device)
        self.samples = torch.zeros(p, dtype=torch.float64, device=device)
        self.scales = min_value * base ** torch.arange(count, dtype=torch.float64, device=device)

    @property
    def num_pixels(self) -> int:
        """Pixels in the film."""
        return self.width * self.height

    def add(self, pixel: torch.Tensor, values: torch.Tensor) -> None:
        """Splat samples ``values`` (N,3) into pixels ``pixel`` (N,), each into its two adjacent cascades.

        Raises:
            ValueError: mismatched shapes, pixels out of range or non-finite values (nothing is added then).
        """
        check_samples(pixel, values, 3, self.num_pixels)
        v = values.to(device=self.sums.device, dtype=torch.float64)
        pixel = pixel.to(self.sums.device).long()
        j, w = cascade_split(luminance(v), self.base, self.count, self.min_value)
        p = self.num_pixels
        flat = self.sums.view(self.count * p, 3)
        flat.index_add_(0, j * p + pixel, w[:, None] * v)
        flat.index_add_(0, (j + 1) * p + pixel, (1.0 - w)[:, None] * v)
        self.samples.index_add_(0, pixel, torch.ones_like(v[:, 0]))

    def cascade_means(self) -> torch.Tensor:
        """(count, P, 3) per-cascade sums divided by each pixel's sample count (0 where no samples)."""
        return self.sums / self.samples.clamp(min=1)[None, :, None]

    def plain_mean(self) -> torch.Tensor:
        """(P,3) the ordinary (unbiased) pixel mean: all cascades with weight 1."""
        return self.cascade_means().sum(0)

    def reliability(self, kappa: float = 1.0, min_luminance: float = 0.05) -> torch.Tensor:
        """(count, P) the weight ``r_i`` of every cascade in every pixel (see the module docstring).

        Args:
            kappa: samples (in units of one sample per energy level) needed to trust a level; > 0.
            min_luminance: image luminance that is always considered reliable (the colour floor).
        """
        if not kappa > 0:
            raise ValueError(f"kappa must be > 0, got {kappa}")
        n = self.samples
        tau = self.scales[:, None]
        counts = luminance(self.sums) / tau  # (count, P): lower bound on samples per level
        padded = F.pad(counts, (0, 0, 1, 1))
        local = (padded[:-2] + padded[1:-1] + padded[2:]) / kappa
        box = _box3(local, self.height, self.width) - 1.0 / kappa
        by_count = torch.where(box >= 0, local - 1.0 / kappa, box)
        relax_max = 1.0 + 0.6 * (self.base - 1.0)
        relax = relax_max + (1.0 - relax_max) * min(1.0, 1.0 / kappa)
        means = self.cascade_means()
        composed = torch.zeros_like(means[0])
        out = torch.empty_like(counts)
        for i in range(self.count):
            scale = n / (kappa * self.scales[i])
            by_colour = luminance(composed).clamp(min=min_luminance) * scale * relax
            out[i] = ((by_count[i] + by_colour) * 0.5).clamp(0.0, 1.0) if i else torch.ones_like(n)
            composed = composed + out[i][:, None] * means[i]
        return out

    def estimate(self, kappa: float = 1.0, min_luminance: float = 0.05) -> torch.Tensor:
        """(P,3) float64 re-weighted pixel estimate ``sum_i r_i S_i / N`` (Zirr et al. 2018).

        Args:
            kappa: bias/variance trade-off (> 0); larger trusts bright levels later.
            min_luminance: image luminance that is always considered reliable.
        """
        r = self.reliability(kappa, min_luminance)
        return (r[:, :, None] * self.cascade_means()).sum(0)


def reject_outliers(
    pixel: torch.Tensor,
    values: torch.Tensor,
    height: int,
    width: int,
    radius: int = 1,
    bin_width: float = 0.5,
    min_neighbours: int = 2,
    min_value: float = 1.0,
) -> torch.Tensor:
    """(N,) bool: which samples to keep after density-based outlier rejection (DeCoro et al. 2010, simplified).

    A sample's density is the number of *other* samples whose pixel lies within ``radius`` (a
    ``(2 radius + 1)^2`` box) and whose ``log2(1 + luminance)`` falls in the same or an adjacent bin
    of width ``bin_width``. Samples with fewer than ``min_neighbours`` such neighbours are
    rejected, unless their luminance is at most ``min_value`` (dim samples are never fireflies).
    Counting by histogram costs O(N + P bins), not O(N^2). The caller averages the kept samples
    over all N (a rejected sample contributes zero), which is what darkens the image.

    Args:
        pixel: (N,) pixel index of each sample.
        values: (N,3) sample values.
        height: image height.
        width: image width.
        radius: spatial neighbourhood radius in pixels.
        bin_width: colour-space neighbourhood in ``log2(1 + luminance)`` units.
        min_neighbours: neighbours a sample needs to be kept.
        min_value: luminance at or below which a sample is always kept.

    Example:
        >>> pix = torch.zeros(5, dtype=torch.long)
        >>> v = torch.tensor([1.0, 1.1, 0.9, 1.05, 500.0])[:, None].expand(5, 3)
        >>> reject_outliers(pix, v, 1, 1).tolist()
        [True, True, True, True, False]
    """
    p = width * height
    check_samples(pixel, values, 3, p)
    if radius < 0 or not bin_width > 0:
        raise ValueError(f"radius must be >= 0 and bin_width > 0, got {radius} and {bin_width}")
    if pixel.numel() == 0:
        return torch.ones(0, dtype=torch.bool, device=values.device)
    lum = luminance(values.double()).clamp(min=0.0)
    b = torch.floor(torch.log2(1.0 + lum) / bin_width).long()
    bins = int(b.max()) + 1
    hist = torch.zeros(p * bins, dtype=torch.float64, device=values.device)
    hist.index_add_(0, pixel.long() * bins + b, torch.ones_like(lum))
    img = hist.view(height, width, bins).permute(2, 0, 1)[:, None]  # (bins, 1, H, W)
    k = 2 * radius + 1
    spatial = F.avg_pool2d(img, k, stride=1, padding=radius, count_include_pad=True) * (k * k)
    spatial = spatial[:, 0].permute(1, 2, 0).reshape(p, bins)
    padded = F.pad(spatial, (1, 1))
    near = padded[:, :-2] + padded[:, 1:-1] + padded[:, 2:]
    density = near[pixel.long(), b] - 1.0  # the sample itself is not its own neighbour
    return (density >= min_neighbours - 0.5) | (lum <= min_value)


class DensityFilm:
    """Streaming density-based outlier rejection (DeCoro et al. 2010, as :func:`reject_outliers`).

    A sample's density depends only on its pixel and its ``log2(1 + luminance)`` bin, so the
    film keeps, per pixel and bin, the sample count and the sum of the bright samples (those above
    ``min_value``, the only ones that can be rejected); samples at or below ``min_value`` go to one
    sum that is always kept. :meth:`estimate` then equals averaging the samples that
    :func:`reject_outliers` keeps over all samples, without storing any sample. Memory is
    ``P x bins x 4`` float64 values (``bins`` = ``max_bins``; the top bin takes everything brighter).

    Args:
        height: image height.
        width: image width.
        radius: spatial neighbourhood radius in pixels.
        bin_width: colour-space neighbourhood in ``log2(1 + luminance)`` units.
        min_neighbours: neighbours a sample needs to be kept.
        min_value: luminance at or below which a sample is always kept.
        max_bins: luminance bins (values beyond ``2^(max_bins bin_width)`` share the last).
        device: where the buffers live.

    Example:
        >>> film = DensityFilm(1, 1)
        >>> film.add(torch.zeros(5, dtype=torch.long), torch.tensor([1.0, 1.1, 0.9, 1.05, 500.0])[:, None].expand(5, 3))
        >>> round(float(film.estimate()[0, 0]), 4)  # the 500 is rejected: (1 + 1.1 + 0.9 + 1.05) / 5
        0.81
    """

    def __init__(
        self,
        height: int,
        width: int,
        radius: int = 1,
        bin_width: float = 0.5,
        min_neighbours: int = 2,
        min_value: float = 1.0,
        max_bins: int = 48,
        device: torch.device | str = "cpu",
    ) -> None:
        _check_size(height, width)
        if radius < 0 or not bin_width > 0 or max_bins < 2:
            raise ValueError(f"need radius >= 0, bin_width > 0, max_bins >= 2; got {radius}, {bin_width}, {max_bins}")
        self.width, self.height = width, height
        self.radius, self.bin_width, self.min_neighbours = int(radius), float(bin_width), int(min_neighbours)
        self.min_value, self.bins = float(min_value), int(max_bins)
        p = width * height
        self.counts = torch.zeros(p, self.bins, dtype=torch.float64, device=device)
        self.bright = torch.zeros(p, self.bins, 3, dtype=torch.float64, device=device)
        self.dim = torch.zeros(p, 3, dtype=torch.float64, device=device)
        self.samples = torch.zeros(p, dtype=torch.float64, device=device)

    def add(self, pixel: torch.Tensor, values: torch.Tensor) -> None:
        """Add samples ``values`` (N,3) of pixels ``pixel`` (N,).

        Raises:
            ValueError: mismatched shapes, pixels out of range or non-finite values (nothing is added then).
        """
        check_samples(pixel, values, 3, self.width * self.height)
        v = values.to(device=self.counts.device, dtype=torch.float64)
        pixel = pixel.to(self.counts.device).long()
        lum = luminance(v).clamp(min=0.0)
        b = torch.floor(torch.log2(1.0 + lum) / self.bin_width).long().clamp(max=self.bins - 1)
        cell = pixel * self.bins + b
        self.counts.view(-1).index_add_(0, cell, torch.ones_like(lum))
        hi = lum > self.min_value
        self.bright.view(-1, 3).index_add_(0, cell[hi], v[hi])
        self.dim.index_add_(0, pixel[~hi], v[~hi])
        self.samples.index_add_(0, pixel, torch.ones_like(lum))

    def kept(self) -> torch.Tensor:
        """(P, bins) bool: the (pixel, bin) cells whose bright samples are kept."""
        img = self.counts.T.reshape(self.bins, 1, self.height, self.width)
        k = 2 * self.radius + 1
        spatial = F.avg_pool2d(img, k, stride=1, padding=self.radius, count_include_pad=True) * (k * k)
        near = F.pad(spatial.reshape(self.bins, -1).T, (1, 1))
        density = near[:, :-2] + near[:, 1:-1] + near[:, 2:] - 1.0
        return density >= self.min_neighbours - 0.5

    def estimate(self) -> torch.Tensor:
        """(P,3) float64: the sum of the kept samples over each pixel's sample count (rejected ones count as 0)."""
        kept = (self.bright * self.kept()[:, :, None]).sum(1)
        return (self.dim + kept) / self.samples.clamp(min=1)[:, None]
