"""The study's measuring helpers: timed variances and the equal-time (efficiency) ratio."""

import types


def test_timed_variance_equals_the_untimed_one_and_measures_time(tmp_path, monkeypatch):
    import torchrt.study.core as core
    from torchrt.study.core import efficiency_ratio, reference, timed_variance_over_seeds, variance_over_seeds

    res, spp = (12, 8), 2
    ref = reference("two_sphere_lights", res, 16, tmp_path, integrator="direct")
    untimed = variance_over_seeds("two_sphere_lights", res, spp, 3, ref, "direct", base_seed=3)
    # A clock whose three timed renders take 0.3, 0.1 and 0.2 s: the median over spp x pixels is known exactly.
    ticks = iter([0.0, 0.3, 1.0, 1.1, 2.0, 2.2])
    monkeypatch.setattr(core, "time", types.SimpleNamespace(perf_counter=lambda: next(ticks)))
    var, seconds = timed_variance_over_seeds("two_sphere_lights", res, spp, 3, ref, "direct", base_seed=3)
    assert next(ticks, None) is None  # every render was timed, nothing else
    assert var == untimed  # the same images: a scene loaded once renders what a fresh load renders
    assert abs(seconds - 0.2 / (spp * res[0] * res[1])) < 1e-15  # per sample, the median render
    assert efficiency_ratio(2.0, 1.0, 1.0, 1.0) == 2.0 and efficiency_ratio(2.0, 1.0, 1.0, 4.0) == 0.5
