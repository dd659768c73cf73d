"""Does the model explain the marks? Noise level, correlation and structure of the residuals.

After a fit, the readings' residuals (in the units of the noise model: unit variance when
the noise model holds) are tested three ways (docs/model.md §8.14):

* level: with a ``sigma`` column, Σe² against χ² with m − p degrees of freedom (upper
  tail below 0.1%, Wilson–Hilferty); without one, the residual variance s² against the
  noise model's expectation 1: s² above :data:`S2_LIMIT` means the readings scatter more
  than twice the assumed noise;
* correlation: the lag-one correlation ρ of neighbouring readings along each mark
  (AR(1)); errors of measured intensity usually are correlated, and the fit then
  whitens the residuals so that ρ does not shrink the interval (it says so);
* structure: a Wald–Wolfowitz runs test on the signs of the whitened residuals inside
  the marks: far fewer sign changes than chance (z < −:data:`RUNS_Z`) means a systematic
  misfit that the AR(1) model does not absorb.

Where the misfit has a likely cause, the warning names it: a mark that stops at the
last reading still dark (no reading past its end, a fitted stop beyond it) is how a mark
ending at an impact looks when fitted as a stop.

Plain NumPy on concrete numbers.
"""

from __future__ import annotations

import math

import numpy as np

import twqd_jax as tj

S2_LIMIT = 4.0  # residual variance over the noise model's expectation that warns
CHI2_Z = 3.09  # one-sided normal quantile of the χ² test (p = 0.001)
RUNS_Z = 3.0  # runs-test z below −this warns
RHO_MAX = 0.98  # the AR(1) correlation used is capped here


def ar1_estimate(r, prev, has_prev) -> float:
    """Lag-one correlation of the residuals of neighbouring readings (0 if there are
    none): Σ r_i r_{i−1} / Σ r_i² over the pairs within a wheel (``prev``, ``has_prev`` as
    in :func:`inverse._loss.whiten`)."""
    r = np.asarray(r, float)
    sel = np.asarray(has_prev, float) > 0
    num = float(np.sum(r[sel] * r[np.asarray(prev)[sel]]))
    den = float(np.sum(r[sel] ** 2))
    return num / den if den > 0 else 0.0


def significant_rho(rho_hat: float, n_pairs: int) -> float:
    """The AR(1) correlation to use: ρ̂ if it exceeds two standard errors of a zero
    correlation (2/√n), capped at :data:`RHO_MAX`; else 0."""
    if n_pairs < 4 or not math.isfinite(rho_hat) or rho_hat <= 2.0 / math.sqrt(n_pairs):
        return 0.0
    return float(min(rho_hat, RHO_MAX))


def chi2_upper_z(chi2: float, dof: int) -> float:
    """Wilson–Hilferty normal score of χ² with ``dof`` degrees of freedom (large: too big)."""
    k = max(int(dof), 1)
    return ((chi2 / k) ** (1.0 / 3.0) - (1.0 - 2.0 / (9.0 * k))) / math.sqrt(2.0 / (9.0 * k))


def runs_z(e, inside, wheel) -> float:
    """Wald–Wolfowitz runs-test z of the signs of ``e`` where ``inside``, run by wheel
    (negative: fewer sign changes than chance, i.e. structured residuals)."""
    runs, n_pos, n_neg = 0, 0, 0
    for w in np.unique(wheel):
        sel = (wheel == w) & inside
        s = np.sign(e[sel])
        s = s[s != 0]
        if s.size == 0:
            continue
        runs += 1 + int(np.sum(s[1:] != s[:-1]))
        n_pos += int(np.sum(s > 0))
        n_neg += int(np.sum(s < 0))
    n = n_pos + n_neg
    if n_pos == 0 or n_neg == 0 or n < 10:
        return 0.0
    mean = 2.0 * n_pos * n_neg / n + 1.0
    var = 2.0 * n_pos * n_neg * (2.0 * n_pos * n_neg - n) / (n * n * (n - 1.0))
    return (runs - mean) / math.sqrt(max(var, 1e-12))


def mark_end_open(obs) -> tuple[bool, float]:
    """Whether the longest mark is still visible at the last reading of its wheel (by the
    engine's rule, :func:`twqd_jax.mark_visible`: no reading past its visible end), and
    that reading's share of the file's peak."""
    lengths = obs.mark_lengths()
    name = max(lengths, key=lengths.get)
    s, d, _ = obs.for_wheel(name)
    peak = float(np.max(obs.deposit))
    share = float(d[-1] / peak) if peak > 0 else 0.0
    return bool(tj.mark_visible(d[-1:], peak)[0]), share


def misfit(prob, e, f, path_end, *, s2, rho, use_sigma, dof) -> dict:
    """The misfit verdict of one fit (module docstring).

    Args:
        prob: the :class:`~inverse.Problem`.  e: (m,) whitened residuals (unit variance
            if the noise model holds).
        f: (m,) fitted cell means [kg/m].  path_end: (4,) fitted path at the end [m].
        s2: residual variance of ``e`` (1 with a sigma column).  rho: AR(1) correlation
            used.  use_sigma: the file gave sigmas.  dof: degrees of freedom.

    Returns:
        dict with ``warnings`` (list of str), ``notes`` (list of str), ``explained``
        (bool), ``chi2`` / ``chi2_z`` (with sigmas), ``runs_z``, ``s2``, ``rho``.
    """
    obs = prob.obs
    warnings, notes = [], []
    bad = []
    out = dict(s2=float(s2), rho=float(rho))
    if use_sigma:
        chi2 = float(np.sum(e**2))
        z = chi2_upper_z(chi2, dof)
        out.update(chi2=chi2, chi2_z=z)
        if z > CHI2_Z:
            bad.append(f"the residuals are too large for the given sigmas (chi-square "
                       f"{chi2:.1f} on {dof} degrees of freedom, p < 0.001)")  # fmt: skip
    elif s2 > S2_LIMIT:
        bad.append(f"the residual variance is {s2:.1f} times the noise model's "
                   f"({prob.data['rel']:.0%} relative scatter expected)")  # fmt: skip
    inside = (obs.deposit > 0) | (np.asarray(f) > 0)
    z_runs = runs_z(np.asarray(e), inside, obs.wheel)
    out["runs_z"] = float(z_runs)
    if z_runs < -RUNS_Z:
        bad.append(f"the residuals are structured along the marks (runs test z = {z_runs:.1f})")
    if rho > 0:
        notes.append(f"residuals correlated along the marks (AR(1) rho = {rho:.2f} between "
                     f"neighbouring readings): whitened, so the intervals account for it")  # fmt: skip
    if rho >= RHO_MAX:
        bad.append("the residuals are almost perfectly correlated along the marks: a "
                   "systematic misfit rather than noise")  # fmt: skip
    reason = None
    if prob.end == "rest":
        open_end, share = mark_end_open(obs)
        seen = np.unique(obs.wheel)
        beyond = float(np.max(np.asarray(path_end)[seen]) - np.max(obs.cell_edges()[1]))
        if open_end or beyond > 0:
            reason = ("the marks end before the fitted stop" if beyond > 0 else
                      f"the marks stop at their last reading at {share:.0%} of the peak "
                      f"deposit, with no reading past their end")  # fmt: skip
            reason += ": an impact? try end='impact'"
            if bad or open_end:
                bad.append(reason)
    out["explained"] = not bad
    if bad:
        warnings.append("the model does not explain these marks: " + "; ".join(bad))
    out.update(warnings=warnings, notes=notes, reason=reason)
    return out


__all__ = ["misfit"]
