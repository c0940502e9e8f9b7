"""The study's measuring helpers: timed variances and the equal-time (efficiency) ratio."""

def test_timed_variance_equals_the_untimed_one_and_measures_time(tmp_path):
    from torchrt.study.core import efficiency_ratio, reference, timed_variance_over_seeds, variance_over_seeds

    res = (12, 8)
    ref = reference("two_sphere_lights", res, 16, tmp_path, integrator="direct")
    untimed = variance_over_seeds("two_sphere_lights", res, 2, 2, ref, "direct", base_seed=3)
    var, seconds = timed_variance_over_seeds("two_sphere_lights", res, 2, 2, ref, "direct", base_seed=3)
    assert var == untimed  # the same images: a scene loaded once renders what a fresh load renders
    assert 0 < seconds < 1e-2  # per sample, not per render
    assert efficiency_ratio(2.0, 1.0, 1.0, 1.0) == 2.0 and efficiency_ratio(2.0, 1.0, 1.0, 4.0) == 0.5
