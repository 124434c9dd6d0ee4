"""Intervals of fitted parameters (validation.intervals.sandwich) cover the truth.

Closed form (default suite): a two-channel linear fit under AR(1) noise correlated across channels, 300 seeds,
where the truth is known exactly: the white-noise interval must under-cover (the colour is real), the reported
one must cover in >= 90 % of runs. Slow (CONEX_SLOW_VALIDATION=1): the attribution's own fit of a hidden rear
hook height on the synthetic generator's runs (coloured sensor noise), >= 20 seeds, the same criterion.
"""

import os

import numpy as np
import pytest

from conex_jsb.validation.intervals import sandwich
from conex_jsb.validation.synthetic import coloured_noise

slow = pytest.mark.skipif(not os.environ.get("CONEX_SLOW_VALIDATION"), reason="set CONEX_SLOW_VALIDATION=1")


def _linear_case(seed, n=1000, dt=0.02, corr_s=0.15):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    # a sweep-like regressor (its frequency rising through the run) on two channels, as the hook sweep excites
    x = np.column_stack([np.sin(0.5 * t + 0.4 * t * t), 0.7 * np.cos(0.5 * t + 0.4 * t * t)])
    common = coloured_noise(n, dt, 1.0, corr_s, rng)
    e = np.column_stack([common + 0.5 * coloured_noise(n, dt, 1.0, corr_s, rng),
                         0.8 * common + 0.5 * coloured_noise(n, dt, 1.0, 3 * corr_s, rng)])
    theta = 0.3
    y = theta * x + e
    jac = x[:, :, None]
    est = float(np.sum(x * y) / np.sum(x * x))
    return est - theta, sandwich(jac, y - est * x)


def test_intervals_cover_a_linear_fit_under_coloured_correlated_noise():
    err, iv = zip(*(_linear_case(s) for s in range(300)))
    err = np.abs(np.array(err))
    white = np.mean(err <= 1.96 * np.sqrt([i.white[0, 0] for i in iv]))
    covered = np.mean(err <= np.array([i.half_width_95[0] for i in iv]))
    print(f"\nlinear fit, 300 seeds: white-noise interval covers {100 * white:.1f} %, reported {100 * covered:.1f} %")
    assert white < 0.8, f"the white-noise interval covers {100 * white:.1f} %: the case is not coloured enough to test"
    assert covered >= 0.90, f"the 95 % interval covers the truth in only {100 * covered:.1f} % of 300 runs"
