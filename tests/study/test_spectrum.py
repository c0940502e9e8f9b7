"""The error spectra that notebook 02 draws for lesson L8 (torchrt.study.power_spectrum, radial_power_spectrum)."""

import pytest
import torch

from torchrt.sampling.samplers import Sampler
from torchrt.study import high_frequency_fraction, power_spectrum, radial_power_spectrum


def _pixel_values(name: str, seed: int, size: int = 64) -> torch.Tensor:
    """The first sample value of every pixel of a size x size image at 1 spp."""
    s = Sampler(name, spp=1, seed=seed, width=size, height=size)
    return s.get_1d(torch.arange(size * size), 0, 0).reshape(size, size)


def test_power_spectrum_keeps_the_energy():
    # Parseval: the periodogram's sum is the image's energy about its mean; the centre (DC) is 0.
    g = torch.Generator().manual_seed(0)
    e = torch.randn(12, 20, generator=g) + 3.0
    s = power_spectrum(e)
    assert s.shape == (12, 20) and s.dtype == torch.float64
    assert float(s.sum()) == pytest.approx(float(((e.double() - e.double().mean()) ** 2).sum()), rel=1e-10)
    assert float(s[6, 10]) == pytest.approx(0.0, abs=1e-20)


def test_white_noise_is_flat_and_uniform_values_have_power_one_twelfth():
    f, p = radial_power_spectrum([_pixel_values("independent", s) for s in range(4)], bins=8)
    assert f.tolist() == pytest.approx([(i + 0.5) / 16 for i in range(8)])
    assert torch.allclose(p, torch.full_like(p, 1 / 12), rtol=0.2)


def test_zsobol_values_are_blue_noise_and_sobol_values_are_not():
    _, blue = radial_power_spectrum([_pixel_values("zsobol", s) for s in range(4)], bins=8)
    _, white = radial_power_spectrum([_pixel_values("sobol", s) for s in range(4)], bins=8)
    assert float(blue[0]) < 0.1 * float(white[0])  # almost nothing at low frequencies
    assert float(blue[-1]) > float(blue[0]) * 10  # power rises with frequency
    assert float(white[-1]) == pytest.approx(float(white[0]), rel=0.3)  # per-pixel scrambling: flat


def test_smooth_error_sits_in_the_low_rings():
    ramp = torch.linspace(0, 1, 32)[None, :].expand(32, 32)
    _, p = radial_power_spectrum(ramp, bins=4)
    assert float(p[0]) > 100 * float(p[-1])
    assert high_frequency_fraction(ramp) < 0.1  # the same verdict as L8's measure


def test_bad_input():
    with pytest.raises(ValueError, match="H, W"):
        power_spectrum(torch.zeros(1, 4, 4))
    with pytest.raises(ValueError, match="at least one"):
        radial_power_spectrum([])
    with pytest.raises(ValueError, match="bins"):
        radial_power_spectrum(torch.zeros(4, 4), bins=0)
