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


@slow
@pytest.mark.parametrize("case", ["rear_hook_height", "cg_offset"])
def test_intervals_cover_the_attributions_fit_over_noise_seeds(tmp_path, case):
    """The attribution's joint refit of the right effect (its own frame, _settle) and its reported 95 % interval,
    on the generator's 20 s runs with coloured sensor noise, seeds 1-20: covered in >= 90 % of runs."""
    from conex_jsb.effects import library
    from conex_jsb.effects.base import Applied
    from conex_jsb.validation.attribution import Problem, _settle, uncertainty
    from conex_jsb.validation.measured import prepare
    from conex_jsb.validation.synthetic import make_run

    truth_cfg, truth = {"rear_hook_height": ({"rig.rear_hook_raise_in": 26.0 + 0.8 * 12}, 0.8),
                        "cg_offset": ({"load.cg_below_centre_ft": 0.7}, 0.7)}[case]
    rows = []
    for seed in range(1, 21):
        run = prepare(make_run(tmp_path / f"{seed}.csv", truth=truth_cfg, duration_s=20.0, seed=seed))
        problem = Problem(run.t_s, run.channels, run.cfg)
        effect = next(e for e in library(run.cfg, problem.measured) if e.name == case)
        applied, frame = _settle(problem, [Applied(effect, (truth,))], 1)
        (u,) = uncertainty(problem, frame, applied)
        rows.append((u["value"], u["ci95"][0] <= truth <= u["ci95"][1], 1.96 * u["hac_std"]))
        print(f"{case} seed {seed}: {u['value']:.5f} +- {u['std']:.2g} (hac {u['hac_std']:.2g}), "
              f"covered {rows[-1][1]}, hac-only covered {abs(u['value'] - truth) <= rows[-1][2]}")
    covered = np.mean([r[1] for r in rows])
    assert covered >= 0.90, f"{case}: the 95 % interval covers the truth {truth} in {100 * covered:.0f} % of 20 runs"
