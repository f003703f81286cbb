"""A statistical rule for comparing two Monte Carlo renders.

Each side is rendered ``runs`` times with independent seeds. For the whole image and for every
block of ``block`` x ``block`` pixels, the two sides' run means are compared with Welch's t
statistic, the spread of each side estimated from its own runs (so the rule needs no model of
the estimator's variance). Equal within Monte Carlo error means every |t| is below ``t_max``.

With 8 runs a side (about 14 degrees of freedom), P(|t| > 6) is about 3e-5 per block under the
null hypothesis, so 64 blocks plus the mean fail by chance about once in 500 comparisons;
``tests/test_montecarlo_rule.py`` runs the rule on two renders of the same integrator with other
seeds to show that it passes, and on a 5% brightness change to show that it can fail.
"""

import mitsuba as mi
import numpy as np

T_MAX = 6.0


def renders(scene, spp, runs, seed0=0, integrator=None):
    """``runs`` independent renders, stacked as (runs, H, W, C) float64."""
    out = []
    for i in range(runs):
        img = mi.render(scene, spp=spp, seed=seed0 + 1000 * i, integrator=integrator)
        out.append(np.array(img, dtype=np.float64)[..., :3])
    return np.stack(out)


def block_means(stack, block):
    r, h, w, c = stack.shape
    hb, wb = h // block, w // block
    s = stack[:, :hb * block, :wb * block].reshape(r, hb, block, wb, block, c)
    return s.mean(axis=(2, 4, 5)).reshape(r, -1)


def welch_t(a, b):
    """Welch's t of the means of a and b, along axis 0; 0 where both are exactly equal."""
    ma, mb = a.mean(0), b.mean(0)
    var = a.var(0, ddof=1) / len(a) + b.var(0, ddof=1) / len(b)
    diff = ma - mb
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(var > 0, diff / np.sqrt(var), np.where(diff == 0, 0.0, np.inf))
    return t


def compare(a, b, block=8):
    """(|t| of the whole-image mean, largest |t| over blocks, ratio of the means)."""
    whole = abs(float(welch_t(a.mean(axis=(1, 2, 3))[:, None], b.mean(axis=(1, 2, 3))[:, None])[0]))
    blocks = float(np.max(np.abs(welch_t(block_means(a, block), block_means(b, block)))))
    return whole, blocks, float(a.mean() / b.mean())


def assert_equal_within_noise(a, b, block=8, t_max=T_MAX):
    whole, blocks, ratio = compare(a, b, block)
    assert whole < t_max and blocks < t_max, (
        f"renders differ beyond Monte Carlo error: |t| mean {whole:.2f}, worst block "
        f"{blocks:.2f} (limit {t_max}); mean ratio {ratio:.4f}")
