"""Clopper-Pearson intervals against known values, and tube coverage counting."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.sim.statistics import clopper_pearson, tube_coverage


def test_clopper_pearson_known_values():
    # zero failures in N: the one-sided 95% bound 0.05^(1/N) is the two-sided 90% bound
    low, high = clopper_pearson(1000, 1000, level=0.90)
    assert low == pytest.approx(0.05 ** (1 / 1000), rel=1e-12) and high == 1.0
    assert clopper_pearson(1000, 1000, level=0.90)[0] == pytest.approx(0.9970, abs=1e-4)
    # textbook value: 5 of 10 gives [0.1871, 0.8129] at 95%
    low, high = clopper_pearson(5, 10)
    assert low == pytest.approx(0.187086, abs=1e-6) and high == pytest.approx(0.812914, abs=1e-6)
    assert clopper_pearson(0, 20) == (0.0, pytest.approx(0.168433, abs=1e-6))


def test_clopper_pearson_rejects_bad_counts():
    for args in ((3, 2), (-1, 5), (0, 0)):
        with pytest.raises(ValueError):
            clopper_pearson(*args)


def test_tube_coverage_counts():
    norms = np.array([[0, 0.5, 0.9], [0, 1.5, 0.1], [0, 0.2, 2.0]])
    inside_all, per_t = tube_coverage(norms, np.array([0.0, 1.0, 1.0]))
    assert inside_all == 1
    np.testing.assert_array_equal(per_t, [3, 2, 2])


def test_clopper_pearson_is_scipys_exact_interval_and_the_beta_quantiles():
    from scipy.stats import beta, binomtest

    for trials in (1, 2, 7, 40, 1000):
        for successes in sorted({0, 1, trials // 2, trials - 1, trials}):
            low, high = clopper_pearson(successes, trials)
            exact = binomtest(successes, trials).proportion_ci(method="exact")
            assert (low, high) == (exact.low, exact.high)
            # the textbook definition by beta quantiles (our earlier implementation)
            by_beta = (0.0 if successes == 0 else beta.ppf(0.025, successes,
                                                           trials - successes + 1),
                       1.0 if successes == trials else beta.ppf(0.975, successes + 1,
                                                                trials - successes))
            np.testing.assert_allclose((low, high), by_beta, rtol=0, atol=1e-9)
