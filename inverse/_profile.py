"""The profile likelihood of v0: an interval that holds where the misfit is not quadratic.

With the nuisances free (priors on friction, mass, wear law, CG, slip stiffness, pedal
ramp), the misfit along the mark-length valley (v0 up, the braking deceleration up so
that the vehicle still stops at the end of the marks) is nearly flat over several per
cent of v0, with small bumps: the wiggles that noise correlated along the marks puts
into the intensity profile are fitted by slightly different combinations of the
nuisances. Levenberg–Marquardt stops in one bump, and the Gauss–Newton (Laplace)
curvature there is that of the bump, not of the valley: measured on validation cases the
misfit 4% away in v0 was no higher than at the reported minimum (ΔL = −0.08) while the
Laplace interval was ±1.8% (docs/model.md §8.16).

The profile likelihood does not rely on the local curvature. At each v0 on a grid
stepping out from the best fit, every other unknown is fitted again with v0 held
(:func:`profile_v0`):

    L_p(v0) = min over the other unknowns of ½Σr²,      ΔL = L_p − L_min,

and the 95% interval is {v0 : 2ΔL ≤ χ²₁(0.95) = 3.84} (Wilks; Venzon & Moolgavkar 1988),
found by interpolating the signed root √(2ΔL), which is linear in v0 where the misfit is
quadratic. The point estimate is the median of the profile posterior exp(−ΔL)
(:func:`profile_median`), with every other unknown fitted there: in a flat valley the
lowest point is wherever the noise put a bump.

Each grid point is fitted from the previous one, moved along the valley's tangent at the
best fit (:func:`valley_direction`: the change of every other unknown that keeps the
linearised misfit minimal as v0 changes, the predictor of a continuation method; the
mark-length constraint is so stiff that a start off the valley does not reach it in a
few iterations), and from a second start moved along the sliding valley (both torques
and the friction scale by the square of the v0 ratio: the same mark length where the
wheels slide and friction limits the deceleration), which reaches minima beyond a
barrier of the first (validation case 6: reported at −7.0% with the tangent start alone,
at 0.0% with both). Steps grow while the profile is flat, and a side ends at the first point
above ΔL = :data:`DELTA_STOP` over the best fit, unless that point's refit did not
converge: a refit stopped short over-states the profile, so the step is halved and the
point refitted (at most :data:`HALVINGS` times per side; validation case 4's side ended
on such a refit 8.5% below the truth). A point below the best fit needs no refit, since
the interval is taken about the grid's lowest point.
"""

from __future__ import annotations

import math

import numpy as np

from ._problem import FRICTION_SCALE, NOISE, Problem, theta_from_z, z_from_theta
from ._solver import solve

CHI2_95 = 3.841458820694124  # χ²₁ quantile of the 95% interval: 2ΔL below it
DELTA_STOP = 2.5  # a side of the profile ends at the first point with ΔL above this
STEP_MIN = 0.01  # first step of the grid: this fraction of v0 at least
STEP_MAX = 0.04  # steps grow to at most this fraction of v0
MAX_POINTS = 10  # grid points per side at most
PROFILE_ITER = 30  # LM iterations per grid point
HALVINGS = 2  # a side's step is halved at most this often after a refit that failed high


def along_valley(theta, names, f, *, sliding=False) -> np.ndarray:
    """``theta`` (SI, in the order of ``names``) with v0 scaled by ``f`` and both torques
    by f² (the same mark length at a brake-limited deceleration,
    :func:`twqd_jax.brake_torque_for`); ``sliding``: the friction scale by f² too (the
    same mark length where the wheels slide and friction limits the deceleration). The
    starts of stage B and of the profile's grid points (docs/model.md §8.12, §8.16)."""
    out = np.array(theta, float)
    scaled = ("brake_torque_front", "brake_torque_rear") + ((FRICTION_SCALE,) if sliding else ())
    for j, n in enumerate(names):
        if n == "v0":
            out[j] *= f
        elif n in scaled:
            out[j] *= f * f
    return out


def _pinned_setup(setup, v0):
    """Problem arguments with v0 known at ``v0`` and the caller's other unknowns free."""
    unknowns = tuple(n for n in setup["unknowns"] if n != "v0")
    bounds = {k: b for k, b in (setup.get("bounds") or {}).items() if k != "v0"}
    known = dict(setup.get("known") or {}, v0=float(v0))
    return dict(setup, unknowns=unknowns, known=known, bounds=bounds or None)


def _loss_parts(prob, out, w_noise):
    """½Σr² per start with the readings' rows reweighted by ``w_noise`` (the noise level
    of the final estimate against the one the fit was weighted with)."""
    r = np.asarray(out["r"])
    total = np.zeros(r.shape[0])
    for g, sl in prob.row_groups().items():
        rg = r[:, sl] * (w_noise if g == NOISE else 1.0)
        total += 0.5 * np.sum(rg * rg, axis=1)
    return total


def valley_direction(J) -> np.ndarray:
    """The tangent of the valley at a fit, in solver coordinates: the change of every
    unknown per unit change of unknown 0 that keeps the linearised misfit minimal,
    d = (1, −H_oo⁻¹ H_o0) with H = JᵀJ (the conditional mean of a Gaussian; the
    predictor of a continuation method). Where H_oo is singular, its pseudo-inverse."""
    H = np.asarray(J).T @ np.asarray(J)
    d = np.zeros(H.shape[0])
    d[0] = 1.0
    d[1:] = -np.linalg.pinv(H[1:, 1:]) @ H[1:, 0]
    return d


def profile_v0(obs, params, setup, prob, theta, *, sd, data_args, w_noise, J=None, say=None):
    """Profile the misfit in v0 about the fit ``theta`` of ``prob``.

    Args:
        obs, params, setup: as given to :class:`Problem` for the full fit (``setup`` the
            keyword arguments, ``unknowns`` the caller's, v0 among them).
        prob: the full :class:`Problem`.  theta: (p,) its best fit [SI].
        sd: the Laplace std of v0 [m/s] (sets the first step).
        data_args: (s2, rho) the readings were weighted with in the fit.
        w_noise: √(s2_fit / s2_final): the reweighting of the readings' rows, so that ΔL
            is in the units of the final noise estimate.
        J: (rows, p) the misfit's Jacobian at ``theta`` in solver coordinates (sets the
            direction each grid point starts from, :func:`valley_direction`); None: the
            torques scaled by the square of the v0 ratio.
        say: progress callable.

    Returns:
        dict: ``v0`` (K,) grid [m/s], ``loss`` (K,) profile misfit ½Σr² (best fit
        included), ``theta`` (K, p) the fitted unknowns at each point in the full
        problem's order, ``converged`` (K,), ``speed_end`` (K,) [m/s] (the speed at the
        end of the loop: at an impact, the impact speed), ``map_index`` the best fit's
        place in the grid, ``median`` a dict ``v0`` (:func:`profile_median`), ``theta``
        (p,) the other unknowns fitted at it, ``loss``, ``converged``.
    """
    names = prob.names
    j_v0 = names.index("v0")
    lo_v, hi_v = prob.bounds[j_v0]
    v_map = float(theta[j_v0])
    pts = {"v0": [v_map], "theta": [np.array(theta, float)], "converged": [True],
           "loss": [None], "speed_end": [np.nan]}  # fmt: skip
    sub = None

    lo_f, hi_f = prob.bounds[:, 0], prob.bounds[:, 1]
    order = [j_v0] + [j for j in range(len(names)) if j != j_v0]
    tangent = None
    if J is not None:
        d = valley_direction(np.asarray(J)[:, order])
        tangent = np.empty(len(names))
        tangent[order] = d

    def moved(th, v):
        """``th`` moved to v0 = ``v`` along the valley."""
        if tangent is None or not np.all(np.isfinite(tangent)):
            return slid(th, v, sliding=False)
        z = z_from_theta(np.array(th, float), lo_f, hi_f)
        dz = z_from_theta(np.array([v]), lo_f[j_v0:j_v0 + 1], hi_f[j_v0:j_v0 + 1])[0] - z[j_v0]
        return theta_from_z(z + dz * tangent, lo_f, hi_f)

    def slid(th, v, sliding=True):
        """``th`` moved to v0 = ``v`` along the sliding valley (:func:`along_valley`:
        torques and friction scale by the square of the v0 ratio; ``sliding=False``:
        the torques only). ``fit_at`` clips the starts into the bounds."""
        out = along_valley(th, names, v / th[j_v0], sliding=sliding)
        out[j_v0] = v
        return out

    def fit_at(v, starts_full):
        nonlocal sub
        prob_p = Problem(obs, params, duration=prob.duration, **_pinned_setup(setup, v))
        if sub is None:
            sub = [names.index(n) for n in prob_p.names]
        lo, hi = prob_p.bounds[:, 0], prob_p.bounds[:, 1]
        pad = 1e-3 * (hi - lo)
        th0 = np.clip(np.stack([s[sub] for s in starts_full]), lo + pad, hi - pad)
        out = solve(prob_p, th0, max_iter=PROFILE_ITER, guide_iter=0,
                    data=prob_p.with_noise(*data_args))  # fmt: skip
        loss = _loss_parts(prob_p, out, w_noise)
        k = int(np.nanargmin(np.where(np.isfinite(loss), loss, np.inf)))
        full = np.array(theta, float)
        full[j_v0] = v
        full[sub] = out["theta"][k]
        return float(loss[k]), full, bool(out["converged"][k]), float(out["aux"]["speed_end"][k])

    h0 = max(float(sd), STEP_MIN * v_map)
    l_map = None
    for side in (-1.0, 1.0):
        prev_v, prev_th, h = v_map, np.array(theta, float), h0
        halvings, points = 0, 0
        while points < MAX_POINTS:
            v = prev_v + side * h
            if not (lo_v < v < hi_v):
                break
            loss, full, conv, v_end = fit_at(v, [moved(prev_th, v), slid(prev_th, v)])
            if l_map is None:
                # the best fit's misfit on the same footing (one more pinned fit at v_map)
                # (two lanes like every refit of the profile: one compiled program)
                l_map = fit_at(v_map, [np.array(theta, float)] * 2)[0]
                pts["loss"][0] = l_map
            d = loss - l_map
            if d > DELTA_STOP and not conv and halvings < HALVINGS:
                # a refit that stopped short would end the side on an over-stated misfit:
                # the step was too long for its starts to reach the valley; halve it
                halvings += 1
                h *= 0.5
                if say:
                    say(f"  profile v0 = {v:.3f} m/s: dL = {d:+.3f} (not converged): "
                        f"retrying half as far")  # fmt: skip
                continue
            points += 1
            for key, val in zip(("v0", "theta", "converged", "loss", "speed_end"),
                                (v, full, conv, loss, v_end)):  # fmt: skip
                pts[key].append(val)
            if say:
                say(f"  profile v0 = {v:.3f} m/s: dL = {d:+.3f}{'' if conv else ' (not converged)'}")
            if d > DELTA_STOP:
                break
            if d < 0.5 * CHI2_95 / 4.0:
                h = min(1.6 * h, STEP_MAX * v_map)
            prev_v, prev_th = v, full
    order = np.argsort(pts["v0"], kind="stable")
    res = {k: np.asarray(v)[order] if k != "theta" else np.stack(v)[order]
           for k, v in pts.items()}  # fmt: skip
    res["map_index"] = int(np.nonzero(order == 0)[0][0])
    # the estimate: the median of the profile posterior, the others fitted there
    v_med = profile_median(res["v0"], res["loss"])
    k = int(np.argmin(np.abs(res["v0"] - v_med)))
    loss, full, conv, v_end = fit_at(v_med, [moved(res["theta"][k], v_med),
                                             slid(res["theta"][k], v_med)])
    if say:
        say(f"  median of the profile: v0 = {v_med:.3f} m/s (dL = {loss - l_map:+.3f})")
    res["median"] = dict(v0=v_med, theta=full, loss=loss, converged=conv)
    return res


def profile_median(v, loss) -> float:
    """Median of the profile posterior exp(−ΔL) over the grid ``v`` (sorted) [m/s]:
    ΔL interpolated linearly between grid points, integrated on a fine grid.

    In a flat valley the lowest point is where noise happened to put a bump; the median
    of the profile posterior (an approximation of v0's marginal posterior with the other
    unknowns at their conditional optimum) does not jump from bump to bump, and is the
    point estimate reported (docs/model.md §8.16)."""
    v = np.asarray(v, float)
    dl = np.asarray(loss, float) - float(np.nanmin(loss))
    fine = np.linspace(v[0], v[-1], 4001)
    dens = np.exp(-np.interp(fine, v, np.where(np.isfinite(dl), dl, 50.0)))
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (dens[1:] + dens[:-1]) * np.diff(fine))])
    return float(np.interp(0.5 * cdf[-1], cdf, fine))


def _sides(v, loss):
    """Per side of the profile's minimum (lower, upper): the crossing of 2ΔL = χ²₁(0.95)
    (the signed root √(2ΔL) interpolated linearly), whether the side crossed within the
    grid, and the grid indices from the minimum out to the first point beyond the crossing
    (to the last point when the side did not cross): the points the end rests on."""
    v = np.asarray(v, float)
    dl = np.asarray(loss, float) - float(np.nanmin(loss))
    i0 = int(np.nanargmin(loss))
    root = np.sqrt(2.0 * np.maximum(dl, 0.0))
    c = math.sqrt(CHI2_95)

    def side(idx):
        inside = idx[0]
        for a in idx[1:]:
            if not np.isfinite(root[a]):
                continue
            if root[a] < c:
                inside = a
        # first point beyond the outermost inside point
        nxt = [a for a in idx if (a > inside if idx[-1] > idx[0] else a < inside)]
        nxt = [a for a in nxt if np.isfinite(root[a]) and root[a] >= c]
        if not nxt:
            return v[inside], False, idx[: idx.index(inside) + 1]
        b = nxt[0]
        t = (c - root[inside]) / max(root[b] - root[inside], 1e-300)
        return v[inside] + t * (v[b] - v[inside]), True, idx[: idx.index(b) + 1]

    return side(list(range(i0, -1, -1))), side(list(range(i0, len(v))))


def profile_interval(v, loss, lo_bound, hi_bound):
    """95% profile-likelihood interval of v0 from grid points ``v`` (sorted) and their
    misfit ``loss``: the outermost crossings of 2ΔL = χ²₁(0.95) on each side of the
    minimum, the signed root √(2ΔL) interpolated linearly between grid points.

    Returns:
        (lo, hi, closed_lo, closed_hi): the interval [m/s] and whether each side crossed
        within the grid (if not, that end is the last grid point, or the bound).
    """
    v = np.asarray(v, float)
    (lo, closed_lo, _), (hi, closed_hi, _) = _sides(v, loss)
    if not closed_lo and v[0] <= lo_bound * (1 + 1e-9):
        lo = lo_bound
    if not closed_hi and v[-1] >= hi_bound * (1 - 1e-9):
        hi = hi_bound
    return float(lo), float(hi), closed_lo, closed_hi


def unconverged_ends(v, loss, converged) -> dict:
    """The ends of :func:`profile_interval` that rest on a refit which did not converge.

    A refit stopped short of its optimum over-states the profile there (the profile is
    the minimum over the other unknowns), so an end whose points — the grid's minimum,
    the points out to the crossing and the first point beyond it — include such a refit
    may lie too close to the estimate, and the minimum itself may not be the profile's.

    Returns:
        dict ``"lower"``/``"upper"`` → the v0 [m/s] of the first such refit from the
        minimum outwards, for each end that rests on one.
    """
    v = np.asarray(v, float)
    conv = np.asarray(converged, bool)
    out = {}
    for name, (_, _, idx) in zip(("lower", "upper"), _sides(v, loss)):
        bad = [a for a in idx if not conv[a]]
        if bad:
            out[name] = float(v[bad[0]])
    return out


__all__ = ["CHI2_95", "along_valley", "profile_interval", "profile_median", "profile_v0",
           "unconverged_ends"]
