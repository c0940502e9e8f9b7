from __future__ import annotations

import math

import pytest
import torch
from scipy import stats

from torchrt.lights.light_bvh import BVHLightSampler, LightBounds, LightBVH, point_contributions, selection_variance
from torchrt.lights.selection import LIGHT_SAMPLERS, make_light_sampler
from torchrt.sampling.hashing import hash_uniform
from torchrt.scene.builtin import many_lights

F64 = torch.float64


@pytest.fixture(autouse=True)
def _one_thread():
    """Tree levels are many small ops: on a shared machine a thread pool only adds latency (10x here)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _u(n: int, seed: int, dim: int = 0) -> torch.Tensor:
    """48-bit hashed uniforms in [0, 1) (two 24-bit hashes), never the global RNG."""
    idx = torch.arange(n)
    hi, lo = hash_uniform(idx, 0, 2 * dim, seed).double(), hash_uniform(idx, 0, 2 * dim + 1, seed).double()
    return hi + lo * 2.0**-24


def _rand(shape: tuple[int, ...], seed: int) -> torch.Tensor:
    n = math.prod(shape)
    return _u(n, seed).reshape(shape)


def _mixed_lights(k: int, seed: int, zero_power: int = 0, one_sided: bool = True) -> LightBounds:
    """Spheres, points and triangles (half of them one-sided unless ``one_sided`` is False) in a 10^3 box."""
    ks, kp, kt = k // 3, k // 4, k - k // 3 - k // 4
    pos = _rand((k, 3), seed) * 10
    power = 0.1 + 5 * _rand((k,), seed + 1)
    power[:zero_power] = 0
    sph = LightBounds.spheres(pos[:ks], 0.05 + 0.2 * _rand((ks,), seed + 2), power[:ks])
    pts = LightBounds.points(pos[ks : ks + kp], power[ks : ks + kp])
    off = (_rand((kt, 2, 3), seed + 3) - 0.5) * 0.6
    v0 = pos[ks + kp :]
    two = (torch.arange(kt) % 2 == 0) | (not one_sided)
    tri = LightBounds.triangles(v0, v0 + off[:, 0], v0 + off[:, 1], power[ks + kp :], two_sided=two)
    return LightBounds.cat(sph, pts, tri)


def _shading_points(n: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    p = _rand((n, 3), seed) * 12 - 1
    normal = torch.nn.functional.normalize(_rand((n, 3), seed + 1) - 0.5, dim=1)
    normal[: n // 4] = 0  # no normal (a point in a medium)
    return p, normal


@pytest.mark.parametrize("n_inf", [0, 1, 3])
def test_sample_pmf_equals_pmf_and_all_pmfs_sum_to_one(n_inf):
    # Without one-sided emitters no descent can reach a node whose children both have zero importance.
    lights = _mixed_lights(120, seed=1, zero_power=5, one_sided=False)
    if n_inf:
        env_power = [1.0] if n_inf == 1 else [2.0, 0.0, 1.0, 3.0]  # three with power, one without
        env = LightBounds.infinite_lights(torch.tensor(env_power, dtype=F64))
        lights = LightBounds.cat(lights, env)
    bvh = LightBVH.build(lights)
    p, n = _shading_points(64, seed=2)
    light, pmf = bvh.sample(p, n, _u(64, 3))
    ok = light >= 0
    assert bool(ok.all())
    torch.testing.assert_close(bvh.pmf(p, n, light), pmf, rtol=1e-12, atol=0)
    all_pmf = bvh.pmf_all(p, n)
    torch.testing.assert_close(all_pmf.sum(1), torch.ones(64, dtype=F64), rtol=1e-12, atol=0)
    # pmf() light by light agrees with the top-down table.
    k = lights.count
    per = bvh.pmf(p.repeat_interleave(k, 0), n.repeat_interleave(k, 0), torch.arange(k).repeat(64)).view(64, k)
    torch.testing.assert_close(per, all_pmf, rtol=1e-12, atol=1e-300)
    zero = lights.power == 0
    assert float(all_pmf[:, zero].abs().max()) == 0.0
    assert not bool(zero[light].any())


def test_dead_ends_of_one_sided_emitters_are_the_missing_probability():
    # Two one-sided triangles facing away from p under one node: the node's wider cone gives it
    # importance, its children have none, and the descent stops with no light (as in pbrt-v4).
    lights = _mixed_lights(120, seed=1, zero_power=5)
    bvh = LightBVH.build(lights)
    p, n = _shading_points(64, seed=2)
    total = bvh.pmf_all(p, n).sum(1)
    assert bool((total <= 1 + 1e-12).all())
    lane = int(total.argmin())
    assert float(total[lane]) < 0.95
    num = 40_000
    pl, nl = p[lane : lane + 1].expand(num, 3), n[lane : lane + 1].expand(num, 3)
    light, pmf = bvh.sample(pl, nl, _u(num, 3))
    miss = 1 - float(total[lane])
    assert float((light < 0).double().mean()) == pytest.approx(miss, abs=5 * math.sqrt(miss * (1 - miss) / num))
    assert bool((pmf[light < 0] == 0).all())
    ok = light >= 0
    torch.testing.assert_close(bvh.pmf(pl[ok], nl[ok], light[ok]), pmf[ok], rtol=1e-12, atol=0)


def test_chi2_of_chosen_lights_at_a_fixed_shading_point():
    lights = _mixed_lights(48, seed=4, zero_power=3)
    lights = LightBounds.cat(lights, LightBounds.infinite_lights(torch.ones(2, dtype=F64)))
    bvh = LightBVH.build(lights)
    num = 200_000
    p = torch.tensor([[4.0, 5.0, 3.0]], dtype=F64).expand(num, 3)
    n = torch.nn.functional.normalize(torch.tensor([[0.3, 1.0, -0.2]], dtype=F64), dim=1).expand(num, 3)
    light, pmf = bvh.sample(p, n, _u(num, 5))
    expected = bvh.pmf_all(p[:1], n[:1])[0]
    counts = torch.bincount(light.clamp(min=0), minlength=lights.count).double()
    assert int((light < 0).sum()) == 0
    assert float(counts[expected == 0].sum()) == 0  # zero-probability lights are never drawn
    exp = expected * num
    big, small = exp >= 5, (exp > 0) & (exp < 5)  # pool the rare lights into one cell
    obs = torch.cat([counts[big], counts[small].sum()[None]])
    ex = torch.cat([exp[big], exp[small].sum()[None]])
    obs, ex = obs[ex > 0], ex[ex > 0]
    assert stats.chisquare(obs.numpy(), ex.numpy()).pvalue > 0.01
    torch.testing.assert_close(pmf, expected[light], rtol=1e-12, atol=0)


def test_infinite_lights_get_their_probability():
    # pbrt-v4 rescales u by u * p_inf: with several infinite lights only the first would be drawn.
    finite = LightBounds.points(torch.tensor([[0.0, 1.0, 0.0], [2.0, 1.0, 0.0]], dtype=F64), torch.ones(2, dtype=F64))
    env = LightBounds.infinite_lights(torch.tensor([1.0, 5.0, 0.0, 2.0], dtype=F64))  # one has no power
    bvh = LightBVH.build(LightBounds.cat(env, finite))
    assert bvh.p_infinite == pytest.approx(3 / 4)
    num = 40_000
    p, n = torch.zeros(num, 3, dtype=F64), torch.tensor([[0.0, 1.0, 0.0]], dtype=F64).expand(num, 3)
    light, pmf = bvh.sample(p, n, _u(num, 6))
    counts = torch.bincount(light, minlength=6).double() / num
    torch.testing.assert_close(counts[[0, 1, 3]], torch.full((3,), 0.25, dtype=F64), atol=0.01, rtol=0)
    assert counts[2] == 0 and float(counts[4:].sum()) == pytest.approx(0.25, abs=0.01)
    all_pmf = bvh.pmf_all(p[:1], n[:1])[0]
    torch.testing.assert_close(all_pmf[[0, 1, 3]], torch.full((3,), 0.25, dtype=F64))
    assert float(all_pmf[2]) == 0 and float(all_pmf[4:].sum()) == pytest.approx(0.25)  # finite part: 1 - p_inf
    torch.testing.assert_close(bvh.pmf(p, n, light), pmf, rtol=1e-12, atol=0)
    # Only infinite lights: the tree is empty and p_inf = 1.
    only = LightBVH.build(env)
    assert only.num_nodes == 0 and only.p_infinite == 1.0
    light, pmf = only.sample(p[:8], n[:8], _u(8, 7))
    assert set(light.tolist()) <= {0, 1, 3} and torch.allclose(pmf, torch.full((8,), 1 / 3, dtype=F64))


@pytest.mark.parametrize("two_sided", [False, True])
def test_lights_behind_a_one_sided_emitter_get_no_probability(two_sided):
    # A triangle facing +z at z = 0 and a point light; the shading point is below the triangle.
    v0 = torch.tensor([[-1.0, -1.0, 0.0]], dtype=F64)
    tri = LightBounds.triangles(v0, v0 + torch.tensor([[2.0, 0, 0]], dtype=F64), v0 + torch.tensor([[0.0, 2, 0]]),
                                torch.tensor([10.0], dtype=F64), two_sided=two_sided)  # fmt: skip
    pt = LightBounds.points(torch.tensor([[5.0, 0.0, -3.0]], dtype=F64), torch.tensor([1.0], dtype=F64))
    bvh = LightBVH.build(LightBounds.cat(tri, pt))
    p = torch.tensor([[0.0, 0.0, -2.0], [0.0, 0.0, 2.0]], dtype=F64)
    n = torch.zeros(2, 3, dtype=F64)
    pmf = bvh.pmf_all(p, n)
    assert float(pmf[1, 0]) > 0.5  # in front: the bright triangle dominates
    if two_sided:
        assert float(pmf[0, 0]) > 0.5
    else:
        assert float(pmf[0, 0]) == 0.0 and float(pmf[0, 1]) == 1.0
        light, _ = bvh.sample(p[:1].expand(1000, 3), n[:1].expand(1000, 3), _u(1000, 8))
        assert bool((light == 1).all())


def test_single_light_and_unreachable_point():
    tri = LightBounds.triangles(
        torch.zeros(1, 3, dtype=F64), torch.tensor([[1.0, 0, 0]], dtype=F64), torch.tensor([[0.0, 1, 0]], dtype=F64),
        torch.ones(1, dtype=F64),
    )  # fmt: skip
    bvh = LightBVH.build(tri)
    assert bvh.num_nodes == 1 and bvh.depth == 1
    p = torch.tensor([[0.2, 0.2, 1.0], [0.2, 0.2, -1.0]], dtype=F64)
    n = torch.tensor([[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]], dtype=F64)
    light, pmf = bvh.sample(p, n, torch.tensor([0.3, 0.3]))
    assert light.tolist() == [0, -1] and pmf.tolist() == [1.0, 0.0]  # behind it: no light, pmf 0
    assert bvh.pmf(p, n, torch.tensor([0, 0])).tolist() == [1.0, 0.0]
    # No light with power at all: every lane gets -1.
    none = LightBVH.build(LightBounds.points(torch.zeros(3, 3, dtype=F64), torch.zeros(3, dtype=F64)))
    light, pmf = none.sample(p, n, torch.tensor([0.3, 0.9]))
    assert none.num_nodes == 0 and light.tolist() == [-1, -1] and pmf.tolist() == [0.0, 0.0]


def test_identical_positions_choose_by_power():
    power = torch.arange(1, 51, dtype=F64)
    bvh = LightBVH.build(LightBounds.points(torch.full((50, 3), 2.0, dtype=F64), power))
    assert bvh.depth <= 7
    p = torch.tensor([[0.0, 0.0, 0.0], [2.0, 2.0, 2.0]], dtype=F64)  # the second is at the lights
    pmf = bvh.pmf_all(p, torch.zeros(2, 3, dtype=F64))
    torch.testing.assert_close(pmf, (power / power.sum()).expand(2, 50), rtol=1e-12, atol=0)


def test_pmfs_do_not_depend_on_the_scene_scale():
    # The distance clamp is a fraction of each node's radius (pbrt-v4's d^2 >= |diagonal|/2 is not scale-free).
    lights = _mixed_lights(90, seed=16)
    p, n = _shading_points(16, seed=17)
    ref = LightBVH.build(lights).pmf_all(p, n)
    for s in (1e-3, 1e3):
        scaled = LightBounds(lights.lo * s, lights.hi * s, lights.axis, lights.cos_theta_o, lights.cos_theta_e,
                             lights.power, lights.two_sided, lights.infinite)  # fmt: skip
        torch.testing.assert_close(LightBVH.build(scaled).pmf_all(p * s, n), ref, rtol=1e-9, atol=1e-15)


def test_degenerate_layouts_stay_within_max_depth():
    # Positions 2^-i along x: the SAOH would peel one light off per level.
    x = 2.0 ** -torch.arange(300, dtype=F64)
    pos = torch.stack([x, torch.zeros_like(x), torch.zeros_like(x)], 1)
    bvh = LightBVH.build(LightBounds.points(pos, torch.ones(300, dtype=F64)), max_depth=12)
    assert bvh.depth <= 12
    p, n = _shading_points(8, seed=9)
    torch.testing.assert_close(bvh.pmf_all(p, n).sum(1), torch.ones(8, dtype=F64), rtol=1e-12, atol=0)


def _many_lights_bounds(count: int) -> LightBounds:
    spheres = [s for s in many_lights(count)["shapes"] if "emitter" in s]
    c = torch.tensor([s["center"] for s in spheres], dtype=F64)
    r = torch.tensor([s["radius"] for s in spheres], dtype=F64)
    radiance = torch.tensor([s["emitter"]["radiance"] for s in spheres], dtype=F64).mean(1)
    return LightBounds.spheres(c, r, 4 * math.pi**2 * r**2 * radiance)


def _floor_points(n: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    xz = _rand((n, 2), seed) * 7 - 3.5
    p = torch.stack([xz[:, 0], torch.zeros(n, dtype=F64), xz[:, 1]], 1)
    return p, torch.tensor([[0.0, 1.0, 0.0]], dtype=F64).expand(n, 3)


@pytest.mark.parametrize("count", [100, 900])
def test_bvh_selection_variance_beats_uniform_and_power(count):
    lights = _many_lights_bounds(count)
    p, n = _floor_points(48, seed=10)
    c = point_contributions(lights, p, n)
    bvh = LightBVH.build(lights)
    var_bvh = selection_variance(c, bvh.pmf_all(p, n))
    var_uni = selection_variance(c, torch.full_like(c, 1 / count))
    var_pow = selection_variance(c, (lights.power / lights.power.sum()).expand_as(c))
    assert bool(torch.isfinite(var_bvh).all())
    assert float(var_uni.mean()) > 5 * float(var_bvh.mean())
    assert float(var_pow.mean()) > 5 * float(var_bvh.mean())
    assert float((var_bvh < var_pow).double().mean()) > 0.9


@pytest.mark.parametrize("n_inf", [0, 2])
def test_splitting_is_unbiased_and_its_exact_variance_is_right(n_inf):
    lights = _mixed_lights(60, seed=11, zero_power=2)
    if n_inf:
        lights = LightBounds.cat(lights, LightBounds.infinite_lights(torch.ones(n_inf, dtype=F64)))
    bvh = LightBVH.build(lights)
    p = torch.tensor([[5.0, 5.0, 5.0], [1.0, 9.0, 2.0]], dtype=F64)
    n = torch.tensor([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0]], dtype=F64)
    contrib = point_contributions(lights, p, n)
    if n_inf:
        contrib[:, -n_inf:] = torch.tensor([0.5, 2.0], dtype=F64)
    num, m = 20_000, 6
    for lane in range(2):
        pl, nl = p[lane : lane + 1].expand(num, 3), n[lane : lane + 1].expand(num, 3)
        u = torch.stack([_u(num, 20 + lane, d) for d in range(m)], 1)
        light, pmf, mask = bvh.sample_split(pl, nl, u, threshold=0.2, max_lights=m)
        assert bool(mask.any(1).all()) and int(mask.sum(1).max()) <= m
        f = torch.where(mask, contrib[lane][light.clamp(min=0)], 0.0)
        est = torch.where(mask, f / pmf.clamp(min=1e-300), 0.0).sum(1)
        truth = float(contrib[lane].sum())
        var, used = bvh.split_variance(p[lane : lane + 1], n[lane : lane + 1], contrib[lane : lane + 1], 0.2, m)
        assert float(used[0]) > 1  # it did split
        assert float(est.mean()) == pytest.approx(truth, abs=5 * math.sqrt(float(var[0]) / num) + 1e-12 * truth)
        assert float(est.var()) == pytest.approx(float(var[0]), rel=0.1)
    # Threshold 1 never splits: one light per lane, as sample() would draw it.
    light, pmf, mask = bvh.sample_split(p, n, _u(2, 30), threshold=1.0, max_lights=4)
    assert mask.sum(1).tolist() == ([2, 2] if n_inf else [1, 1])
    one, pone = bvh.sample(p, n, _u(2, 30))
    if not n_inf:
        assert light[:, 0].tolist() == one.tolist() and torch.allclose(pmf[:, 0], pone)


@pytest.mark.parametrize("n_inf", [0, 2])
def test_split_pmf_is_the_pmf_that_sample_split_draws_with(n_inf):
    lights = _mixed_lights(60, seed=16, zero_power=2)
    if n_inf:
        lights = LightBounds.cat(lights, LightBounds.infinite_lights(torch.ones(n_inf, dtype=F64)))
    bvh = LightBVH.build(lights)
    p, n = _shading_points(64, seed=17)
    n[::3] = 0.0  # some points without a normal
    light, pmf, mask = bvh.sample_split(p, n, _u(64, 18), threshold=0.3, max_lights=5)
    assert int(mask.sum(1).max()) > 2  # it did split
    lane, col = mask.nonzero(as_tuple=True)
    again = bvh.split_pmf(p[lane], n[lane], light[lane, col], threshold=0.3, max_lights=5)
    torch.testing.assert_close(again, pmf[lane, col], rtol=1e-12, atol=0.0)
    # Over every light, the pmfs sum to the number of occupied slots (each slot's pmf sums to 1).
    k = bvh.num_lights
    every = bvh.split_pmf(p.repeat_interleave(k, 0), n.repeat_interleave(k, 0), torch.arange(k).repeat(64), 0.3, 5)
    cut = bvh.split_cut(p, n, 0.3, 5 - (1 if n_inf else 0))
    torch.testing.assert_close(every.reshape(64, k).sum(1), (cut >= 0).sum(1).to(F64) + (1 if n_inf else 0))
    # Zero-power lights and -1 have pmf 0; one slot is LightBVH.pmf.
    none = bvh.split_pmf(p[:2], n[:2], torch.tensor([-1, 0]), 0.3, 5)
    assert none.tolist() == [0.0, 0.0]
    torch.testing.assert_close(bvh.split_pmf(p, n, light[:, 0], 0.3, 1), bvh.pmf(p, n, light[:, 0]))


def test_splitting_lowers_the_variance_on_many_lights():
    lights = _many_lights_bounds(400)
    p, n = _floor_points(32, seed=12)
    c = point_contributions(lights, p, n)
    bvh = LightBVH.build(lights)
    single = selection_variance(c, bvh.pmf_all(p, n))
    split, used = bvh.split_variance(p, n, c)  # defaults: threshold 0.9, up to 8 lights
    assert bool((split <= single * (1 + 1e-9)).all())
    # Better than averaging as many independent single-light samples.
    assert float(split.mean()) * float(used.mean()) < 0.75 * float(single.mean())


def test_make_light_sampler_and_the_shared_call_shape():
    lights = _mixed_lights(30, seed=13)
    assert LIGHT_SAMPLERS == ("uniform", "power", "bvh")
    p, n = _shading_points(16, seed=14)
    u = _u(16, 15)
    for name in LIGHT_SAMPLERS:
        ls = make_light_sampler(name, lights.power, bounds=lights)
        light, pmf = ls.sample(u, p, n)
        torch.testing.assert_close(ls.pmf(light, p, n), pmf)
    bvh = make_light_sampler("bvh", bounds=lights)
    assert isinstance(bvh, BVHLightSampler) and bvh.count == 30
    l1, p1 = bvh.sample(u, p, n)
    l2, p2 = bvh.bvh.sample(p, n, u)  # the adapter is the tree with the interface's argument order
    assert l1.tolist() == l2.tolist() and torch.equal(p1, p2) and torch.equal(bvh.bvh.pmf(p, n, l1), bvh.pmf(l1, p, n))
    assert make_light_sampler("power", bounds=lights).pmf(torch.tensor([0])).item() > 0
    with pytest.raises(ValueError, match="needs the lights' bounds"):
        make_light_sampler("bvh", lights.power)
    with pytest.raises(ValueError, match="powers for"):
        make_light_sampler("bvh", lights.power[:3], bounds=lights)
    with pytest.raises(ValueError, match="shading points"):
        bvh.sample(u)
    # float32 inputs and hashed float32 uniforms work and give float64 pmfs.
    light, pmf = bvh.sample(hash_uniform(torch.arange(16), 0, 0), p.float(), n.float())
    assert pmf.dtype == F64 and bool((light >= 0).all())
