"""Intervals of fitted parameters (library effects and proposed terms): one implementation. Pure.

A fit minimises ``|r|^2`` over parameters with the weighted, projected output sensitivities ``J`` (N x C x m:
samples, channels, parameters) and residual ``r`` (N x C) at the fit. Linearised, the estimate's error is
``G^-1 sum_t s_t`` with ``G = J^T J`` and the scores ``s_t = sum_c J_tc r_tc``; its covariance is the
sandwich ``G^-1 Omega G^-1`` with ``Omega = Var(sum_t s_t)``. Two estimates of ``Omega``:

* **HAC** (``hac``): ``N`` times the scores' long-run covariance (Geyer's initial positive sequence per
  direction, :func:`long_run_covariance`). Right for stationary coloured noise; it misses what the model
  lacks, because a deterministic model error does not look like a stationary score series (its score
  autocovariance has a long oscillating tail that the initial positive sequence truncates).
* **Time blocks** (``block``): the record cut into ``K`` contiguous blocks, ``Omega = K/(K-1) sum_b S_b S_b^T``
  with ``S_b`` the block's score sum (cluster-robust sandwich, time blocks as clusters). Any dependence inside
  a block is counted whatever its form, and a model error that pulls the parameter differently in different
  parts of the run (a sweep excites a different frequency in each block) shows as spread between the blocks.
  With ``K`` fixed the studentised estimate is ``t(K-1)`` (Bester, Conley & Hansen 2011, J. Econometrics 165,
  "Inference with dependent data using cluster covariance estimators"), so the 95 % interval uses that
  quantile, not 1.96.

The interval reported is the wider of the two (the block estimate with ``K - 1`` degrees of freedom is itself
uncertain; on stationary noise alone the HAC is the tighter, better-determined one and is kept as the floor).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from .residuals import long_run_variance

# number of contiguous time blocks of the block (cluster) sandwich. Few long blocks are what the fixed-K theory
# asks for (each block long against the residual's correlation, which for a misfit model follows the load's
# 1-4 s periods, not the 0.15 s sensor colour), paid for by the t(K-1) quantile (t(3) = 3.18). Measured on the
# synthetic generator's 20 s runs (hidden c.g. offset, coloured noise): 8 blocks covered the truth in 18 of 20
# seeds, 4 blocks in 19 of 20 (docs/validation.md, "Intervals: coverage over noise seeds"). choice
BLOCKS_COUNT = 4


def long_run_covariance(scores: np.ndarray) -> np.ndarray:
    """m x m long-run covariance (per sample) of an N x m score series: Geyer's sum per direction, the
    cross terms by polarisation of the normalised series, clipped to positive semi-definite."""
    m = scores.shape[1]
    sd = np.maximum(scores.std(axis=0), 1e-300)
    z = scores / sd
    om = np.empty((m, m))
    for i in range(m):
        om[i, i] = long_run_variance(z[:, i])
        for j in range(i):
            om[i, j] = om[j, i] = 0.25 * (long_run_variance(z[:, i] + z[:, j]) - long_run_variance(z[:, i] - z[:, j]))
    lam, vec = np.linalg.eigh(om)
    om = (vec * np.clip(lam, 0.0, None)) @ vec.T
    return om * np.outer(sd, sd)


def block_covariance(scores: np.ndarray, blocks: int = BLOCKS_COUNT) -> np.ndarray:
    """``K/(K-1) sum_b S_b S_b^T`` over ``K`` contiguous blocks of an N x m score series (total, not per sample)."""
    parts = np.array_split(scores, blocks, axis=0)
    s = np.array([p.sum(axis=0) for p in parts])
    s = s - s.mean(axis=0)          # the normal equations make the total ~0; centring removes what is left
    return blocks / (blocks - 1) * (s.T @ s)


@dataclass
class Intervals:
    """Covariance of the fitted parameters and the 95 % half-widths (same units as the parameters)."""

    cov: np.ndarray              # the reported covariance: the wider of hac and block, per direction
    hac: np.ndarray              # HAC sandwich (coloured stationary residual)
    block: np.ndarray            # time-block sandwich (colour of any form + model error varying in time)
    white: np.ndarray            # white, channel-independent noise (the naive least-squares covariance)
    half_width_95: np.ndarray    # per parameter
    blocks: int


def sandwich(jac: np.ndarray, r: np.ndarray, extra_omega: np.ndarray | None = None,
             blocks: int = BLOCKS_COUNT) -> Intervals:
    """Intervals of a fit from its sensitivities ``jac`` (N x C x m) and residual ``r`` (N x C) at the fit.
    ``extra_omega`` (m x m) adds a known score covariance (an uncertain input's level: errors in variables)."""
    n, nc, m = jac.shape
    a = jac.reshape(n * nc, m)
    g = a.T @ a
    scores = np.einsum("ncm,nc->nm", jac, r)
    om_hac = n * long_run_covariance(scores)
    om_blk = block_covariance(scores, blocks)
    if extra_omega is not None:
        om_hac, om_blk = om_hac + extra_omega, om_blk + extra_omega
    inf = np.full((m, m), np.inf)
    try:
        gi = np.linalg.inv(g)
    except np.linalg.LinAlgError:
        return Intervals(inf, inf, inf, inf, np.full(m, np.inf), blocks)
    hac, blk = gi @ om_hac @ gi, gi @ om_blk @ gi
    white = gi * float(np.sum(r * r)) / (n * nc)
    t_blk = float(stats.t.ppf(0.975, blocks - 1))
    z = float(stats.norm.ppf(0.975))
    # per parameter: the wider interval of the two (each with its own quantile); the covariance reported is
    # the one that gives it, scaled to the normal quantile so that std * 1.96 is the half-width
    hw = np.maximum(z * np.sqrt(np.clip(np.diag(hac), 0, None)), t_blk * np.sqrt(np.clip(np.diag(blk), 0, None)))
    d_hac = np.sqrt(np.clip(np.diag(hac), 1e-300, None))
    scale = (hw / z) / d_hac
    cov = hac * np.outer(scale, scale)
    return Intervals(cov, hac, blk, white, hw, blocks)
