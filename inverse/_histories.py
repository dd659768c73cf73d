"""Input histories from the marks: brake and steering profiles on knots (docs/model.md §8).

:func:`fit_histories` starts from the constant-input fit of :func:`inverse.reconstruct`
and replaces each named input by a :class:`twqd_jax.Profile` on ``k`` knots over the
fitted braking time (from the onset to the stop, or to the impact; evenly spaced, or
two around a pedal release the start found and the rest even on each side). The
unknowns are v0, the knot values and the other unknowns of the constant fit (nuisances
included), in the bounded reparametrisation of :mod:`inverse._problem`; the objective is

    L(x) = ½‖r(x)‖² + ½ λ Σ_inputs ‖D₂ v / s‖²,

r the weighted residual rows of the constant fit (the readings, whitened with an AR(1)
correlation and weighted by a noise level that are re-estimated from this fit's own
residuals, the prior rows, the impact-speed row), D₂ the second differences of an
input's knot values v, s the width of that input's bounds (so λ is dimensionless).

Optimiser. Many unknowns and one scalar loss: optax's L-BFGS with its zoom line search
on reverse-mode gradients through the engine's checkpointed time loop
(:func:`twqd_jax.run_steps` with ``reverse=True``), a Python loop around one jitted
update (the update compiles once and every warm call reuses it). Levenberg–Marquardt on
the forward-mode Jacobian of the same rows was tried and measured worse: on the pedal
cases it stopped at 60 iterations with a loss 2–38× L-BFGS's (the wheels' lock and unlock
make the Gauss–Newton model valid only in a small neighbourhood).

The sequence (each step printed through ``progress``):

1. Start. With nuisance priors, the constant fit's first stage (the nuisances at their
   prior means, before they bend to absorb what a constant input cannot explain);
   otherwise the constant fit itself. Each brake knot whose wheels that fit keeps
   locked starts at the locking torque (:func:`lock_level_start`): above it the misfit
   is flat in the knot and a gradient method cannot see that a lower torque fits better.
   With the pedal ramp known (no prior on it) and a brake input among the histories,
   the constant fit is first redone with the ramp free (:func:`ramp_start`); where that
   lowers the misfit by more than χ²₁(0.95)/2, the fit starts there instead (its v0,
   and its nuisances where they have no priors; each brake history that fit's ramped
   torque sampled at the knots, :func:`ramped_knots`), without the staged stage 1 and the
   locking-torque start; with nuisance priors a first fit follows with the nuisances
   held at their prior means, the readings weighted by the noise model (s² = 1, ρ = 0)
   and λ = :data:`RAMP_STAGE_LAMBDA`.
   Without anti-lock, the constant fit is also redone with a pedal release
   (:func:`release_start`: a level, a release time and the fraction left, on knots that
   follow the release; a batched scan, then Levenberg–Marquardt, the readings weighted
   by the noise model as in the ramped start's first fit), unless a ramped start is
   used; where that lowers the misfit by more than χ²₂(0.95)/2 the fit starts there
   instead, on its knots, without the staged stage 1 and the locking-torque
   start, and the result warns that v0's interval may be too narrow
   (:func:`release_caution`: after a release the rolling wheels lay little rubber).
2. Stage 1 (nuisances held at their prior means) at a strong smoothness λ = 10⁶
   (near-straight histories), then the noise level s² and AR(1) ρ re-estimated from its
   residuals: the constant fit's are inflated wherever a constant input misfits. (After
   the ramped or release start: s² and ρ from the start's residuals.)
3. λ unless given (``smoothness=``): generalised cross-validation on the problem
   linearised at that point, GCV(λ) = m‖r_λ‖² / (m − tr A_λ)², r_λ the linearised data
   residuals after the regularised Gauss–Newton step and A_λ its influence matrix, over
   λ = 10⁻²…10⁶.
4. Stage 2, every unknown free; s², ρ and λ re-estimated at its optimum, and the fit
   redone while they move (s² by more than 20%, ρ by more than 0.05, or λ), three fits
   at most.
5. At rest, if the fitted stop lies more than half a knot spacing from the time the knots
   span, the knots are placed anew over the fitted braking time (each history
   interpolated there) and the fit is redone once.

Uncertainty. Laplace at the optimum: the forward-mode Jacobian of the residuals stacked
with the √λ D₂/s rows (the smoothness prior) gives the Gauss–Newton covariance; each
knot's identifiability is the data's share of its posterior variance (the variance
budget of :func:`inverse.reconstruct`: near 1 the marks determine that knot, near 0 the
smoothness prior does).
"""

from __future__ import annotations

import math
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

import twqd_jax as tj

from ._diagnostics import misfit
from ._loss import simulate_marks, weighted_residuals, whiten
from ._problem import DEFAULT_BOUNDS, Problem, _assemble, sigmoid_np, z_from_theta
from ._profile import CHI2_95
from ._solver import best_start, solve

# the Maneuver fields that accept a tj.Profile (docs/model.md §4.10; not public in twqd_jax)
PROFILE_NAMES = ("steering_wheel_angle", "brake_torque_front", "brake_torque_rear")
KNOTS_MIN, KNOTS_MAX = 2, 32
LAMBDA_GRID = tuple(10.0 ** e for e in range(-2, 7))  # GCV grid of the smoothness weight
MAX_ITER = 150  # L-BFGS iterations, at most
GTOL = 1e-5  # stop when the gradient's norm (in z) falls below this × (1 + |L|)
FTOL = 1e-10  # ... or the relative change of the loss over 5 iterations below this
Z95 = 1.959963984540054
LAMBDA_START = 1e6  # smoothness weight of the first (staged) fit: near-straight histories first
NOISE_RTOL, RHO_ATOL = 0.2, 0.05  # refit while the noise estimate moves more than this
STAGED = True  # first fit with the nuisances held at their prior means (see fit_histories)
LOCK_START = True  # brake knots start at the locking torque (lock_level_start)
RAMP_START = True  # with the pedal ramp known: a constant fit with it free first (ramp_start)
RAMP_STARTS = (0.1, 0.2, 0.35, 0.5, 0.7, 0.9)  # s: the ramp times that fit starts from
RAMP_STAGE_LAMBDA = 0.01  # smoothness weight of the first fit after a ramped start (fit_histories)
RELEASE_START = True  # a constant fit with a pedal release (a step down) first (release_start)
RELEASE_SCAN = tuple(np.linspace(0.3, 0.95, 14))  # release times scanned (of the braking time)
RELEASE_SCAN_FRACTIONS = (0.3, 0.6)  # torque left after the release, of the locking torque
RELEASE_SCAN_V0 = (1.0, 1.03, 1.07, 1.12, 1.18, 1.25)  # v0 scanned, of the start's
RELEASE_LM_STARTS = 4  # LM solves: from the scan's best in each band of release times
RELEASE_SKIP = 6.0  # LM from a band only if its best scan misfit is within this × the best
RELEASE_WALK, RELEASE_WALK_STEPS = 0.03, 4  # v0 steps (relative) along the valley, at most
RELEASE_GAP = 0.1  # s: the knots around a release found (two), apart
RELEASE_WIDTH = 0.01  # s: the logistic width of the release step (release_knots)
RELEASE_BOUNDS = (0.05, 0.98)  # release time bounds, fractions of the braking time
RELEASE_FRACTION = (0.02, 1.0)  # bounds of the torque left after the release, of its level
RELEASE_ITER = 30  # Levenberg–Marquardt iterations per release start, at most
RELEASE_TOL = dict(gtol=1e-6, ftol=1e-6, xtol=1e-8)
CHI2_95_2 = 5.991464547107979  # χ²₂ quantile at 0.95 (the release adds two unknowns)


def check_profiles(profiles, smoothness=None) -> dict:
    """The ``profiles`` argument as {name: knot count} (brake or steering fields, 2–32
    knots each) and a checked ``smoothness`` (None or a finite λ ≥ 0)."""
    if not isinstance(profiles, dict) or not profiles:
        raise ValueError(f"profiles must be a non-empty dict name -> knot count, got {profiles!r}")
    out = {}
    for name, k in profiles.items():
        if name not in PROFILE_NAMES:
            raise ValueError(f"profiles: {name!r} is not one of {', '.join(PROFILE_NAMES)} "
                             f"(the inputs that take a history)")  # fmt: skip
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not (
                KNOTS_MIN <= int(k) <= KNOTS_MAX):
            raise ValueError(f"profiles[{name!r}] must be a knot count in {KNOTS_MIN}..{KNOTS_MAX}, "
                             f"got {k!r}")  # fmt: skip
        out[name] = int(k)
    if smoothness is not None:
        check_smoothness(smoothness)
    return out


def check_smoothness(smoothness) -> float:
    """The smoothness weight λ as a float, refused unless finite and ≥ 0 (dimensionless)."""
    s = float(smoothness)
    if not (math.isfinite(s) and s >= 0.0):
        raise ValueError(f"smoothness must be a finite weight >= 0 (dimensionless), got "
                         f"{smoothness!r}")  # fmt: skip
    return s


def second_difference(k: int) -> np.ndarray:
    """(k − 2, k) second-difference matrix D₂ (rows v[i] − 2 v[i+1] + v[i+2]); empty for
    k = 2 (a straight line is not penalised)."""
    D = np.zeros((max(k - 2, 0), k))
    for i in range(k - 2):
        D[i, i:i + 3] = (1.0, -2.0, 1.0)
    return D


def smoothness_rows(sizes, scales) -> np.ndarray:
    """Block-diagonal D₂/s over the knot vectors (rows × total knots)."""
    blocks = [second_difference(k) / s for k, s in zip(sizes, scales)]
    n = sum(sizes)
    rows = sum(b.shape[0] for b in blocks)
    out = np.zeros((rows, n))
    r = c = 0
    for b, k in zip(blocks, sizes):
        out[r:r + b.shape[0], c:c + k] = b
        r, c = r + b.shape[0], c + k
    return out


def _theta(x, lo, hi):
    return lo + (hi - lo) * jax.nn.sigmoid(x)


@jax.jit
def _residuals(x, c):
    """All residual rows at solver coordinates x: the readings (M, padded), the priors,
    the impact-speed row; and (k, f, r0, path_end [m]) diagnostics. ``c`` holds the
    arrays and the static layout (:class:`HistoryProblem`)."""
    d, st = c["data"], c["static"]
    other, hist, sizes, n_steps, impact, prior_idx = st.value
    th = _theta(x, c["lo"], c["hi"])
    p_o = len(other)
    th_o, th_k = th[:p_o], th[p_o:]
    man, p, table, anchor = _assemble(th_o, other, d)
    fields, j = {}, 0
    for n, k in zip(hist, sizes):
        fields[n] = tj.Profile(c["times"][n], th_k[j:j + k])
        j += k
    man = man.replace(**fields)
    f, info = simulate_marks(
        p, man, table, d["wheel"], d["lo"], d["hi"], dt=d["dt"], n_steps=n_steps,
        impact_at=d["impact_at"] if impact else None, seen=d["seen"], anchor=anchor,
        reverse=True, checkpoint="nested", limit=d["n_limit"],
    )  # fmt: skip
    r0, k = weighted_residuals(f, d["y"], d["sigma"], d["mask"], use_sigma=d["use_sigma"],
                               relative=d["relative"], rel=d["rel"], floor=d["floor"])  # fmt: skip
    r = d["w_data"] * whiten(r0, d["prev"], d["has_prev"], d["rho"])
    thp = th_o[np.asarray(prior_idx, int)]
    t_th = jnp.where(d["prior_log"], jnp.log(jnp.maximum(thp, 1e-300)), thp)
    r_prior = (t_th - d["prior_center"]) / d["prior_scale"]
    r_imp = d["w_imp"] * (info["speed_end"] - d["imp_mean"]) / d["imp_sd"]
    return jnp.concatenate([r, r_prior, r_imp[None]]), (k, f, r0, info["path_end"])


def _loss(x, lam, c):
    x = jnp.where(c["free"], x, c["x_fix"])  # held coordinates (a staged fit) stay put
    r, _ = _residuals(x, c)
    s = c["D"] @ _theta(x, c["lo"], c["hi"])[len(c["static"].value[0]):]
    return 0.5 * jnp.dot(r, r) + 0.5 * lam * jnp.dot(s, s)


_OPT = optax.lbfgs()  # its default line search is optax.scale_by_zoom_linesearch


@jax.jit
def _lbfgs_step(x, state, lam, c):
    """One optax L-BFGS update (value and gradient reused from the line search's state)."""
    fun = lambda z: _loss(z, lam, c)  # noqa: E731
    value, grad = optax.value_and_grad_from_state(fun)(x, state=state)
    upd, state = _OPT.update(grad, state, x, value=value, grad=grad, value_fn=fun)
    return optax.apply_updates(x, upd), state, value, grad


@jax.jit
def _jac(x, c):
    """Forward-mode Jacobian of every residual row in x, and the residuals."""
    J = jax.jacfwd(lambda z: _residuals(z, c)[0])(x)
    r, aux = _residuals(x, c)
    return J, r, aux


@jax.tree_util.register_static
class _Static:
    """Hashable static layout carried inside the jitted functions' pytree argument."""

    def __init__(self, value):
        self.value = value

    def __hash__(self):
        return hash(self.value)

    def __eq__(self, other):
        return isinstance(other, _Static) and self.value == other.value


class HistoryProblem:
    """The history fit's layout: x = (z of the constant fit's unknowns that are not
    histories, z of every knot), θ = lo + (hi − lo)·σ(z) in physical units."""

    def __init__(self, prob, data, profiles, times, bounds_k, scales):
        self.prob, self.data = prob, data
        self.hist = tuple(profiles)
        self.sizes = tuple(profiles[n] for n in self.hist)
        self.other = tuple(n for n in prob.names if n not in self.hist)
        idx = [prob.names.index(n) for n in self.other]
        lo_k = np.concatenate([np.full(k, bounds_k[n][0]) for n, k in zip(self.hist, self.sizes)])
        hi_k = np.concatenate([np.full(k, bounds_k[n][1]) for n, k in zip(self.hist, self.sizes)])
        self.lo = np.concatenate([prob.bounds[idx, 0], lo_k])
        self.hi = np.concatenate([prob.bounds[idx, 1], hi_k])
        self.p_o = len(self.other)
        self.D = smoothness_rows(self.sizes, [float(scales[n]) for n in self.hist])
        self.names = self.other + tuple(f"{n}[{i}]" for n, k in zip(self.hist, self.sizes)
                                        for i in range(k))  # fmt: skip
        prior_idx = tuple(self.other.index(pr.name) for pr in prob.priors)
        static = _Static((self.other, self.hist, self.sizes, int(prob.n_loop),
                          bool(prob.impact), prior_idx))  # fmt: skip
        self.c = dict(data=data, static=static, lo=jnp.asarray(self.lo), hi=jnp.asarray(self.hi),
                      times={n: jnp.asarray(times[n], jnp.float64) for n in self.hist},
                      D=jnp.asarray(self.D), free=jnp.ones(len(self.lo), bool),
                      x_fix=jnp.zeros(len(self.lo)))  # fmt: skip

    def theta(self, x):
        return np.asarray(_theta(jnp.asarray(x), self.c["lo"], self.c["hi"]))

    def noise(self):
        """(s², ρ): the readings' noise level and AR(1) correlation the data are weighted
        with now (w_data = 1/s)."""
        d = self.c["data"]
        return float(1.0 / np.asarray(d["w_data"]) ** 2), float(d["rho"])


def _lbfgs(hp, x0, lam, max_iter, say, hold=None):
    """Minimise the history loss at weight ``lam`` from x0 with optax L-BFGS; the
    coordinates where ``hold`` (p,) is true stay at their x0 values."""
    x = jnp.asarray(x0)
    free = np.ones(x.size, bool) if hold is None else ~np.asarray(hold, bool)
    c = dict(hp.c, free=jnp.asarray(free), x_fix=x)
    # no weak types: optax's initial state holds weakly typed scalars (the line search's
    # info) that its first update returns strongly typed, and the update compiled twice
    # (measured: 23 s each on the 2 × 4-knot test case)
    state = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype=a.dtype), _OPT.init(x))
    lam = jnp.asarray(float(lam))
    hist = []
    it = 0
    converged = False
    for it in range(1, max_iter + 1):
        x_new, state_new, value, grad = _lbfgs_step(x, state, lam, c)
        value, gnorm = float(value), float(jnp.linalg.norm(grad))
        if not (math.isfinite(value) and bool(jnp.all(jnp.isfinite(x_new)))):
            break  # keep the last finite point
        x, state = x_new, state_new
        hist.append(value)
        if gnorm < GTOL * (1.0 + abs(value)):
            converged = True
            break
        if len(hist) > 5 and abs(hist[-6] - hist[-1]) <= FTOL * (1.0 + abs(hist[-1])):
            converged = True
            break
    x = jnp.where(c["free"], x, c["x_fix"])
    loss = float(_loss(x, lam, c))
    return np.asarray(x), dict(iterations=it, converged=converged, loss=loss)


def _jacobian(hp, x):
    """(rows, p) Jacobian of all residual rows in x (forward mode) and the residuals."""
    J, r, aux = _jac(jnp.asarray(x), hp.c)
    return np.asarray(J), np.asarray(r), aux


def _split_times(t_rel, t_end, k, n_a, xp=np):
    """k knot times [s]: ``n_a`` evenly over 0 – t_rel − g, the rest evenly over
    t_rel + g – ``t_end``, g = :data:`RELEASE_GAP`/2 (NumPy or jnp; smooth in t_rel, and
    ``n_a`` may be traced)."""
    g = 0.5 * RELEASE_GAP
    i = xp.arange(k)
    before = i * (t_rel - g) / (n_a - 1)
    after = t_rel + g + (i - n_a) * (t_end - t_rel - g) / (k - n_a - 1)
    return xp.where(i < n_a, before, after)


def _split_count(t_rel, t_end, k):
    """How many of k ≥ 4 knots :func:`_split_times` puts before a release at ``t_rel``
    [s]: in proportion to the time there, at least two on each side."""
    g = 0.5 * RELEASE_GAP
    a, b = t_rel - g, t_rel + g
    return int(np.clip(round(k * a / max(a + t_end - b, 1e-9)), 2, k - 2))


def _knot_times(t_end, k, t_rel=None):
    """k knot times [s] over 0–``t_end``: evenly spaced, or, with a release at ``t_rel``
    [s], two of them :data:`RELEASE_GAP` apart around it and the rest spread evenly before
    and after (:func:`_split_count`): a step between evenly spaced knots becomes a ramp
    over a whole spacing (measured on a 12 m/s release case: v0 −11% at the release start's
    optimum on 8 even knots; on 24 the truth within the misfit's flat ridge)."""
    if t_rel is None or k < 4 or not RELEASE_GAP < t_rel < t_end - RELEASE_GAP:
        return np.linspace(0.0, t_end, k)
    return _split_times(t_rel, t_end, k, _split_count(t_rel, t_end, k))


# which wheels (FL, FR, RL, RR) a brake input acts on
_AXLE_WHEELS = {"brake_torque_front": (0, 1), "brake_torque_rear": (2, 3)}
LOCKED_SLIP = 0.5  # |slip ratio| above which a wheel counts as locked for the start


def lock_level_start(hp, th0, hist, times, start_k, t_end, dt):
    """Brake knots of the warm start lowered to the torque that holds the wheels locked.

    Above the torque at which a wheel locks, more brake torque changes nothing (the wheel
    is held at ω = 0 and slides at μ F_z): the misfit is flat in such a knot, and
    L-BFGS started from the constant fit's torque (typically above it) cannot tell
    whether a lower torque there, e.g. a pedal still being pressed, fits better. So each
    brake knot whose wheels the constant fit keeps locked around the knot time starts at
    the median over that window of max over the axle's wheels of |F_x|·R_e [N m] (the
    tire's torque that the held brake balances), where the first decrease unlocks the
    wheel and shows in the deposit. Knots of unlocked windows keep the constant value.
    """
    if not any(n in _AXLE_WHEELS for n in hist):
        return start_k
    man, p, _, _ = _assemble(jnp.asarray(th0[:hp.p_o]), hp.other, hp.data)
    man = man.replace(**{n: float(np.max(start_k[n])) for n in hist})  # the constant start
    traj = tj.simulate(p, man, dt=dt, duration=t_end + 2 * dt)
    t = np.asarray(traj.t)
    need = np.abs(np.asarray(traj.fx)) * float(p.vehicle.R_e)
    slip = np.abs(np.asarray(traj.slip_ratio))
    out = dict(start_k)
    for n in hist:
        if n not in _AXLE_WHEELS:
            continue
        w = list(_AXLE_WHEELS[n])
        tk = times[n]
        h = tk[1] - tk[0]
        vals = np.array(start_k[n], float)
        for j, tj_ in enumerate(tk):
            sel = (t >= tj_ - 0.5 * h) & (t <= tj_ + 0.5 * h) & (t <= t_end - dt)
            if not np.any(sel):
                continue
            locked = np.median(np.min(slip[sel][:, w], axis=1)) > LOCKED_SLIP
            if locked:
                level = float(np.median(np.max(need[sel][:, w], axis=1)))
                vals[j] = min(vals[j], level)
        out[n] = vals
    return out


def _fields_at(hp, x):
    """(manoeuvre with the histories, parameters) at solver coordinates x."""
    th = hp.theta(x)
    man, p, _, _ = _assemble(jnp.asarray(th[:hp.p_o]), hp.other, hp.c["data"])
    fields, j = {}, hp.p_o
    for n, k in zip(hp.hist, hp.sizes):
        fields[n] = tj.Profile(np.asarray(hp.c["times"][n]), th[j:j + k])
        j += k
    return man.replace(**fields), p


def fitted_stop_time(hp, x, dt, duration) -> float:
    """Stop time [s] of the fitted histories (nan if the vehicle did not stop)."""
    man, p = _fields_at(hp, x)
    traj = tj.simulate(p, man, dt=dt, duration=duration)
    return float(traj.stop_time) if bool(traj.stopped) else float("nan")


def respan(hp, x, times, t_end, t_rel=None):
    """Knots placed anew over 0–``t_end`` [s] (two around a release at ``t_rel`` [s] for
    the brake histories, :func:`_knot_times`), each history interpolated at them: the new
    solver coordinates and knot times (same counts, so nothing recompiles)."""
    th = hp.theta(x).copy()
    new_times, j = {}, hp.p_o
    for n, k in zip(hp.hist, hp.sizes):
        new_times[n] = _knot_times(t_end, k, t_rel if n in _AXLE_WHEELS else None)
        th[j:j + k] = np.interp(new_times[n], times[n], th[j:j + k])
        j += k
    hp.c = dict(hp.c, times={n: jnp.asarray(v, jnp.float64) for n, v in new_times.items()})
    return z_from_theta(th, hp.lo, hp.hi, clip=1e-6), new_times


def ramp_start(obs, params, setup, prob, rec0, data):
    """The constant-input fit redone with the pedal ramp free: a start for the histories.

    With ``ramp_time`` known (e.g. 0: the knots alone shape the onset) the constant fit
    can only brake at once; a pedal pressed over half a second then biases it (measured
    on test (a) of tests/test_histories.py, a linear pedal over 0.6 s from 20 m/s: v0
    +6.9% with the ramp held at 0; here, with it free, −2.6%, the ramp fitted at 0.62 s
    and the misfit 128.5 against 157.6). The same unknowns and priors as the constant fit, the
    ramp (no prior on it) added, from :data:`RAMP_STARTS` (s), the readings weighted as
    ``data``; one vmapped solve from the constant fit's values. The histories start from
    it when its misfit is lower by more than χ²₁(0.95)/2 (the ramp is one more unknown).

    Returns:
        (values, ramp [s], loss, loss of the constant fit at the same weights), or None
        where the ramp is an unknown or given a prior already.
    """
    if "ramp_time" in prob.names or any(pr.name == "ramp_time" for pr in prob.priors):
        return None
    known = {k: v for k, v in (setup.get("known") or {}).items() if k != "ramp_time"}
    priors = dict(setup.get("priors") or {}, ramp_time=None)
    setup_r = dict(setup, unknowns=tuple(setup["unknowns"]) + ("ramp_time",), known=known,
                   priors=priors)  # fmt: skip
    prob_r = Problem(obs, params, duration=prob.duration, **setup_r)
    s2, rho = float(1.0 / np.asarray(data["w_data"]) ** 2), float(data["rho"])
    j = prob_r.names.index("ramp_time")
    th = np.array([float(rec0.values[n]) if n in rec0.values else 0.0 for n in prob_r.names])
    starts = np.repeat(th[None, :], len(RAMP_STARTS), axis=0)
    starts[:, j] = RAMP_STARTS
    lo, hi = prob_r.bounds[:, 0], prob_r.bounds[:, 1]
    pad = 1e-3 * (hi - lo)
    out = solve(prob_r, np.clip(starts, lo + pad, hi - pad), data=prob_r.with_noise(s2, rho))
    b = best_start(out)
    z0 = z_from_theta(np.array([rec0.values[n] for n in prob.names], float), prob.bounds[:, 0],
                      prob.bounds[:, 1])[None, :]  # fmt: skip
    loss0 = float(solve(prob, None, max_iter=0, guide_iter=0, data=data, z0=z0)["loss"][0])
    values = dict(zip(prob_r.names, (float(v) for v in out["theta"][b])))
    return values, values.pop("ramp_time"), float(out["loss"][b]), loss0


def release_knots(level, t_rel, frac, times, width):
    """Knot values at ``times`` [s] of a pedal released at ``t_rel`` [s]: ``level`` before,
    ``frac`` × ``level`` after, the step smoothed over ``width`` [s] (a logistic) so that
    the knots move continuously with ``t_rel`` (jnp or NumPy inputs)."""
    return level * (1.0 - (1.0 - frac) * jax.nn.sigmoid((times - t_rel) / width))


def _release_map(q, arr, layout):
    """History solver coordinates x and knot times [s] of the release start's coordinates
    q = (x of the other unknowns, z of each brake history's level, z of the release time,
    z of the fraction left): each brake history :func:`release_knots` on knots that follow
    the release (:func:`_split_times`, ``arr["n_a"]`` of them before it), any other
    history held at its start ``arr["x_held"]`` on its own knots. ``layout`` (static):
    (p_o, histories, sizes, brakes)."""
    p_o, hist, sizes, brakes = layout.value
    lo, hi = arr["lo"], arr["hi"]
    nb = len(brakes)
    t_rel = _theta(q[p_o + nb], arr["t_lo"], arr["t_hi"])
    frac = _theta(q[p_o + nb + 1], RELEASE_FRACTION[0], RELEASE_FRACTION[1])
    parts, times, j = [q[:p_o]], dict(arr["times"]), p_o
    for n, k in zip(hist, sizes):
        if n in brakes:
            times[n] = _split_times(t_rel, arr["t_end"], k, arr["n_a"][n], jnp)
            level = _theta(q[p_o + brakes.index(n)], lo[j], hi[j])
            th = release_knots(level, t_rel, frac, times[n], RELEASE_WIDTH)
            u = jnp.clip((th - lo[j:j + k]) / (hi[j:j + k] - lo[j:j + k]), 1e-6, 1 - 1e-6)
            parts.append(jnp.log(u) - jnp.log1p(-u))
        else:
            parts.append(arr["x_held"][j:j + k])
        j += k
    return jnp.concatenate(parts), times


def _release_rows(q, arr, layout, c):
    x, times = _release_map(q, arr, layout)
    return _residuals(x, dict(c, times=times))[0]


@jax.jit
def _release_jac(q, arr, layout, c):
    """Residual rows of the release start at q and their forward-mode Jacobian in q."""
    f = lambda z: _release_rows(z, arr, layout, c)  # noqa: E731
    return f(q), jax.jacfwd(f)(q)


@jax.jit
def _lm_release(st, r, J):
    return tj.lm_step(st, r, J, max_iter=RELEASE_ITER, **RELEASE_TOL)


def _release_lm(q0, arr, layout, c, hold=None):
    """Levenberg–Marquardt on the release start's rows from q0, coordinate ``hold`` (an
    index) held where given: (q, misfit ½‖r‖², iterations)."""
    q0 = np.asarray(q0, float)
    keep = np.array([i for i in range(q0.size) if i != hold])
    z, st = jnp.asarray(q0[keep]), None
    for _ in range(RELEASE_ITER + 2):
        q = jnp.asarray(q0).at[keep].set(z)
        r, J = _release_jac(q, arr, layout, c)
        st = tj.lm_init(z, r) if st is None else st
        st = _lm_release(st, r, J[:, keep])
        if bool(st.done):
            break
        z = st.z_try
    return np.asarray(jnp.asarray(q0).at[keep].set(st.z)), float(st.loss), int(st.it)


@jax.jit
def _release_scan(qs, n_as, arr, layout, c):
    """The residual rows of a batch of release-start coordinates ``qs`` (one row each),
    ``n_as`` the knots before each one's release."""
    return jax.vmap(lambda q, n: _release_rows(q, dict(arr, n_a=n), layout, c))(qs, n_as)


def release_start(hp, th_other, start_k, times, t_end, say, *, dt, x_const):
    """The constant-input fit redone with a pedal release: a start for the histories.

    A driver who eases off before the stop leaves marks that fade where the wheels roll
    again; the constant fit explains their length by another speed instead, and from it
    L-BFGS on the knots does not find the release (measured on test (b) of
    tests/test_histories.py; docs/model.md §8.17). Here each brake history is a level
    held until a release time t_r [s] and a fraction f of it after (one pedal: t_r and f
    shared by the axles; :func:`release_knots`, a 10 ms logistic, on knots that follow the
    release, :func:`_split_times`), fitted with v0 and every other unknown by Levenberg–Marquardt
    (:func:`twqd_jax.lm_step`) on the history fit's own rows, weighted as ``hp`` is (the
    caller, :func:`fit_histories`, weights the readings by the noise model itself), with
    the forward-mode Jacobian in those coordinates. The misfit is multimodal in t_r, so a scan
    comes first (forward runs only, batched): t_r at :data:`RELEASE_SCAN` of the braking
    time, the torque left at :data:`RELEASE_SCAN_FRACTIONS` of the locking torque, v0 at
    :data:`RELEASE_SCAN_V0` of the start's, the levels the start's. LM then runs from the
    best candidate of each of :data:`RELEASE_LM_STARTS` bands of t_r (bands scoring
    within :data:`RELEASE_SKIP` × the best), then with v0 held :data:`RELEASE_WALK` above
    and below while the misfit falls. f = 1 is the constant input, so the start is used
    only where the misfit falls below the constant fit's by more than χ²₂(0.95)/2 (two
    more unknowns).

    Args:
        hp: the :class:`HistoryProblem`.  th_other: the other unknowns' start (physical).
        start_k: {name: knot values} of the constant start.  times: {name: knot times}.
        t_end: the braking time the knots span [s].  say: progress callable.
        dt: the fit's step [s].  x_const: the history solver
        coordinates of the constant fit itself (its misfit is the one to beat).

    Returns:
        (x, info): the history solver coordinates of the best release and a dict
        (``release_time`` [s], ``fraction``, ``levels`` [N m], ``v0`` [m/s], ``loss``,
        ``loss_constant``, ``iterations``, ``used``, ``knot_times`` [s] the knots x is
        on), or None without a brake history of 4 knots or more, or without room for a
        release in the braking time.
    """
    brakes = tuple(n for n in hp.hist if n in _AXLE_WHEELS)
    if not brakes:
        return None

    def z(v, lo, hi):  # one solver coordinate, as the start's (z_from_theta)
        return float(z_from_theta(v, lo, hi, clip=1e-4))

    th0 = np.concatenate([th_other] + [start_k[n] for n in hp.hist])
    x0 = z_from_theta(th0, hp.lo, hp.hi, clip=1e-4)
    # the release time's bounds: a gap clear of both ends of the knots' span
    t_lo = max(RELEASE_BOUNDS[0] * t_end, RELEASE_GAP)
    t_hi = min(RELEASE_BOUNDS[1] * t_end, t_end - RELEASE_GAP)
    if not t_lo < t_hi or any(hp.sizes[hp.hist.index(n)] < 4 for n in brakes):
        return None
    arr = dict(lo=hp.c["lo"], hi=hp.c["hi"], times=hp.c["times"], x_held=jnp.asarray(x0),
               t_lo=jnp.asarray(t_lo), t_hi=jnp.asarray(t_hi), t_end=jnp.asarray(t_end))  # fmt: skip
    layout = _Static((hp.p_o, hp.hist, hp.sizes, brakes))
    first = {n: hp.p_o + sum(hp.sizes[:hp.hist.index(n)]) for n in brakes}
    # the levels: the start's torques; the torque left after the release scanned as a
    # fraction of the locking torque (the median over the windows where the start keeps
    # the wheels locked): a fraction of a torque above it may still lock, showing no
    # release, and a start at the locking torque itself does not lock the wheels at all
    # (the tire's peak force exceeds its sliding force)
    locked = lock_level_start(hp, th_other, hp.hist, times, start_k, t_end, dt)
    level = {n: float(np.max(start_k[n])) for n in brakes}
    lock = {n: float(np.median(locked[n])) for n in brakes}
    base = list(x0[:hp.p_o]) + [z(level[n], hp.lo[first[n]], hp.hi[first[n]])
                                 for n in brakes]  # fmt: skip
    r_c = np.asarray(_residuals(jnp.asarray(x_const), hp.c)[0])
    loss_c = 0.5 * float(r_c @ r_c)
    # a scan of release times, fractions and speeds (forward runs only, one batched call):
    # the misfit is multimodal in the release time (measured on test (b): from 0.74 of the
    # braking time LM ends at a misfit 94.6, from 0.775 at 20.3, the truth's basin); v0 at
    # RELEASE_SCAN_V0 × the start's, never below it (the marks the constant fit explains
    # as a locked stop from v0 are, released, a locked stop down to the release speed:
    # v0 is higher; a 12 m/s case whose wheels roll 1.8 s after the release had its
    # constant fit at 10.6 m/s)
    iv = hp.other.index("v0") if "v0" in hp.other else None
    factors = RELEASE_SCAN_V0 if iv is not None else (1.0,)
    v_lo, v_hi = (hp.lo[iv], hp.hi[iv]) if iv is not None else (0.0, 1.0)
    v_start = float(th_other[iv]) if iv is not None else 0.0
    n0 = brakes[0]

    def split(t):  # knots before a release at t [s], per brake history
        return {n: _split_count(min(max(t, t_lo), t_hi), t_end, hp.sizes[hp.hist.index(n)])
                for n in brakes}  # fmt: skip

    cands, starts = [], []
    for ft in RELEASE_SCAN:
        for c in RELEASE_SCAN_FRACTIONS:
            f = min(max(c * lock[n0] / level[n0], RELEASE_FRACTION[0] * 1.01), 0.95)
            for g in factors:
                q = np.array(base + [z(ft * t_end, t_lo, t_hi), z(f, *RELEASE_FRACTION)])
                if iv is not None:
                    q[iv] = z(g * v_start, v_lo, v_hi)
                cands.append((ft, f, g))
                starts.append(q)
    n_as = [split(ft * t_end) for ft, _, _ in cands]
    n_batch = {n: jnp.asarray([d[n] for d in n_as]) for n in brakes}
    r = np.asarray(_release_scan(jnp.asarray(np.array(starts)), n_batch, arr, layout, hp.c))
    scan = np.where(np.all(np.isfinite(r), axis=1), 0.5 * np.sum(r * r, axis=1), np.inf)
    # LM from the best candidate in each of RELEASE_LM_STARTS bands of release times: the
    # best few overall sit side by side (measured on test (b), seed 3: all three at 0.9-0.95
    # of the braking time, none in the truth's basin at 0.77)
    bands = np.array_split(np.arange(len(RELEASE_SCAN)), RELEASE_LM_STARTS)
    per = len(RELEASE_SCAN_FRACTIONS) * len(factors)  # candidates per release time
    order = [min((per * i + k for i in b for k in range(per)), key=lambda c: scan[c])
             for b in bands]  # fmt: skip
    # not from a band whose best scores over RELEASE_SKIP × the best overall (measured on
    # test (b), seeds 3-5: the truth's basin scored 2.2-3.5 × the best, the early bands
    # 9-16 × and their LM ended at 2-40 × the truth basin's misfit)
    order = [c for c in order if scan[c] <= RELEASE_SKIP * min(scan)]
    best = None
    for i in order:
        arr_i = dict(arr, n_a=split(cands[int(i)][0] * t_end))
        q, loss, its = _release_lm(starts[int(i)], arr_i, layout, hp.c)
        if best is None or loss < best[1]:
            best = (q, loss, its, arr_i)
    q, loss, its, arr_i = best
    # then along v0: LM with v0 held at RELEASE_WALK steps from the best, each way while
    # the misfit falls. The misfit has a curved valley where a higher v0 trades against an
    # earlier release, along which LM crawls (measured on a 12 m/s release case: LM ended
    # at v0 11.02 m/s, misfit 4.65, after 30 and after 80 iterations alike; v0 held at
    # 12.0 reached 1.94, the release at 0.82 s against the true 0.825 s)
    walk = []
    if iv is not None:
        for sign in (1.0, -1.0):
            for _ in range(RELEASE_WALK_STEPS):
                qv = np.array(q, float)
                v = float(_theta(qv[iv], v_lo, v_hi)) * (1.0 + sign * RELEASE_WALK)
                qv[iv] = z(v, v_lo, v_hi)
                qw, lw, iw = _release_lm(qv, arr_i, layout, hp.c, hold=iv)
                walk.append((v, lw))
                if not lw < loss:
                    break
                q, loss, its = qw, lw, its + iw
    x, knots = _release_map(q, arr_i, layout)
    x, q = np.asarray(x), np.asarray(q)
    nb = len(brakes)
    t_rel = float(_theta(q[hp.p_o + nb], t_lo, t_hi))
    frac = float(_theta(q[hp.p_o + nb + 1], *RELEASE_FRACTION))
    levels = {n: float(_theta(q[hp.p_o + i], hp.lo[first[n]], hp.hi[first[n]]))
              for i, n in enumerate(brakes)}  # fmt: skip
    used = loss < loss_c - 0.5 * CHI2_95_2
    v0 = float(hp.theta(x)[hp.other.index("v0")]) if "v0" in hp.other else float("nan")
    info = dict(release_time=t_rel, fraction=frac, levels=levels, v0=v0, loss=loss,
                loss_constant=loss_c, iterations=its, used=bool(used),
                v0_walk=[[float(v), float(w)] for v, w in walk],
                knot_times={n: np.asarray(v).tolist() for n, v in knots.items()})  # fmt: skip
    say(f"history fit: the constant fit with a pedal release: at {t_rel:.2f} s to "
        f"{frac:.2f} of the torque, v0 {v0:.2f} m/s, misfit {loss:.2f} against {loss_c:.2f}"
        + ("; the histories start from it" if used else "; not used"))  # fmt: skip
    return x, info


def ramped_knots(value, times, ramp, ramp_base):
    """Knot values at ``times`` [s] whose history, times the manoeuvre's own onset ramp
    of ``ramp_base`` [s], follows ``value`` times the onset ramp of ``ramp`` [s] (both the
    engine's smoothstep, :func:`twqd_jax.input_ramp`)."""
    t = np.asarray(times, float)
    want = np.asarray(tj.input_ramp(t, float(ramp)), float)
    have = np.asarray(tj.input_ramp(t, float(ramp_base)), float)
    with np.errstate(invalid="ignore", divide="ignore"):
        # (at the onset both are 0: the limit of their ratio, 0 under a step)
        ratio = np.where(have > 0, want / np.where(have > 0, have, 1.0),
                         (max(ramp_base, 0.0) / max(ramp, 1e-9)) ** 2)  # fmt: skip
    return float(value) * np.minimum(ratio, 1.0 if ramp >= ramp_base else np.inf)


def fit_histories(rec0, obs, params, profiles, smoothness=None, *, prob, data,
                  max_iter=MAX_ITER, progress=None, setup=None) -> dict:  # fmt: skip
    """Histories of the named inputs on knots, with v0 and the other unknowns.

    Args:
        rec0: the constant-input :class:`~inverse.Reconstruction` (the warm start).
        obs, params: as :func:`inverse.reconstruct` (kept for the record).
        profiles: dict name → knot count (``brake_torque_front``, ``brake_torque_rear``
            [N m per wheel], ``steering_wheel_angle`` [rad]; 2–32 knots).
        smoothness: λ of the second-difference prior (dimensionless, ≥ 0), or None to
            choose it by generalised cross-validation.
        prob: the :class:`~inverse.Problem` of the constant fit.  data: its data arrays
            at the fitted noise level (:meth:`Problem.with_noise`).
        max_iter: L-BFGS iterations per fit.
        progress: optional callable taking one string per stage.
        setup: the keyword arguments of the constant fit's :class:`~inverse.Problem`
            (``unknowns``, ``known``, ``priors``, …), for the ramped start
            (:func:`ramp_start`); None: no ramped start.

    Returns:
        dict: ``profiles`` {name: :class:`twqd_jax.Profile`} (times [s], values in the
        field's unit), ``profiles_std`` {name: (k,) std per knot}, ``values``/``std``/
        ``ci95`` of the other unknowns (names ``other``), their ``covariance``, ``info``
        (λ and how it was chosen, the GCV scores, per-knot identifiability, iterations,
        timings, the stop time the knots span).
    """
    say = progress or (lambda msg: None)
    t0 = time.perf_counter()
    profiles = check_profiles(profiles, smoothness)
    hist = tuple(profiles)
    dt = prob.dt
    # the braking time: from the onset to the stop (or impact) of the constant fit
    t_end = float(rec0.info["steps_integrated"]) * dt
    t_end = min(max(t_end, 10 * dt), prob.duration)
    times = {n: _knot_times(t_end, k) for n, k in profiles.items()}
    # staged start (nuisances with priors): the constant fit with the nuisances at their
    # prior means (its stage A), where they have not yet bent to absorb what a constant
    # input cannot explain; the knots and the caller's unknowns are fitted there first
    nuis = [pr.name for pr in prob.priors]
    noise_model = prob.with_noise(1.0, 0.0)  # the readings weighted by the noise model itself
    staged = STAGED and bool(nuis) and bool(rec0.info.get("stage_b")) and bool(rec0.starts)
    start_vals = dict(rec0.values)
    if staged:
        start_vals.update(rec0.starts[int(rec0.info["best_start"])]["final"])
        start_vals.update({pr.name: float(pr.mean) for pr in prob.priors})
    # a pedal pressed slowly with the ramp known: start from the constant fit with it free
    ramp_info, ramped, ramped_stage = None, False, False
    if (RAMP_START and setup is not None and not bool(prob.base.anti_lock)
            and any(n in _AXLE_WHEELS for n in hist)):  # fmt: skip
        got = ramp_start(obs, params, setup, prob, rec0, data)
        if got is not None:
            vals_r, ramp_r, loss_r, loss_c = got
            ramped = loss_r < loss_c - 0.5 * CHI2_95
            ramp_info = dict(ramp_time=ramp_r, v0=vals_r["v0"], loss=loss_r, loss_constant=loss_c,
                             used=bool(ramped))  # fmt: skip
            say(f"history fit: the constant fit with the pedal ramp free: ramp {ramp_r:.2f} s, "
                f"v0 {vals_r['v0']:.2f} m/s, misfit {loss_r:.2f} against {loss_c:.2f}"
                + ("; the histories start from it" if ramped else "; not used"))  # fmt: skip
            if ramped:
                # its v0 and knots; not the staged first fit (its λ = 10⁶ would flatten the
                # onset) but one at a low λ with the nuisances at their prior means and
                # the readings weighted by the noise model (ramped_stage, below)
                start_vals = dict(vals_r)
                staged = False
                ramped_stage = bool(nuis)
                if ramped_stage:
                    start_vals.update({pr.name: float(pr.mean) for pr in prob.priors})
    bounds_k, scales, start_k = {}, {}, {}
    for n in hist:
        if n in prob.names:
            lo, hi = prob.bounds[prob.names.index(n)]
            v = start_vals[n]
        else:
            lo, hi = DEFAULT_BOUNDS[n]
            v = float(getattr(prob.base, n))
        bounds_k[n] = (float(lo), float(hi))
        scales[n] = float(hi - lo)
        start_k[n] = np.full(profiles[n], float(v))
        if ramped and n in _AXLE_WHEELS:
            pad = 1e-3 * (hi - lo)
            start_k[n] = np.clip(ramped_knots(v, times[n], ramp_r, float(prob.base.ramp_time)),
                                 lo + pad, hi - pad)  # fmt: skip
    hp = HistoryProblem(prob, data, profiles, times, bounds_k, scales)
    th_other = np.array([start_vals[n] for n in hp.other], float)
    # a pedal eased off before the stop: start from the constant fit with a release
    release_info, released, x_rel = None, False, None
    # (not after a ramped start: a release model with v0 and the nuisances free also
    # lowers the misfit of marks that fade in, measured on test (a), a linear pedal:
    # misfit 137.3 against the ramped start's 151.9, at v0 24.5 m/s, +22%, and the
    # history fit from it ended at +19%)
    if (RELEASE_START and not ramped and not bool(prob.base.anti_lock)
            and any(n in _AXLE_WHEELS for n in hist)):  # fmt: skip
        const = {n: float(rec0.values[n]) if n in rec0.values else float(getattr(prob.base, n))
                 for n in hist}  # fmt: skip
        th_c = np.concatenate([np.array([rec0.values.get(n, start_vals[n]) for n in hp.other],
                                        float)] + [np.full(profiles[n], const[n]) for n in hist])  # fmt: skip
        # weighted by the noise model itself (s² = 1, ρ = 0), as the ramped start's first
        # fit, not by the constant fit's estimates, which are inflated where a constant
        # input misfits (measured on test (b) with the friction measured to 3%, noise
        # seed 5: at the constant fit's s² 3.4, ρ 0.22 the release start chose 1.87 s,
        # v0 +1.7%, and the history fit ended at +4.3% in a wrong basin; at the noise
        # model's 2.20 s, v0 −1.2%)
        hp.c = dict(hp.c, data=noise_model)
        got = release_start(hp, th_other, start_k, times, t_end, say, dt=dt,
                            x_const=z_from_theta(th_c, hp.lo, hp.hi, clip=1e-4))  # fmt: skip
        hp.c = dict(hp.c, data=data)
        if got is not None:
            x_rel, release_info = got
            released = release_info["used"]
    if released:
        # its own braking time: the knots span the release start's stop, the step
        # sampled there anew; no staged first fit and no locking-torque start (both would
        # undo the release: the stage's λ = 10⁶ flattens it, the lock level is the
        # constant fit's)
        staged = False
        hp.c = dict(hp.c, times={n: jnp.asarray(v, jnp.float64)
                                 for n, v in release_info["knot_times"].items()})  # fmt: skip
        t_stop = fitted_stop_time(hp, x_rel, dt, prob.duration)
        h = min(float(times[n][1] - times[n][0]) for n in hist)
        th_rel = hp.theta(x_rel)
        if math.isfinite(t_stop) and abs(t_stop - t_end) > 0.5 * h:
            t_end = t_stop
        t_rel = release_info["release_time"]
        times = {n: _knot_times(t_end, k, t_rel if n in _AXLE_WHEELS else None)
                 for n, k in profiles.items()}  # fmt: skip
        hp.c = dict(hp.c, times={n: jnp.asarray(v, jnp.float64) for n, v in times.items()})
        release_info["knot_times_end_s"] = t_end
        th_other = th_rel[:hp.p_o]
        j = hp.p_o
        for n, k in zip(hist, hp.sizes):
            if n in _AXLE_WHEELS:
                start_k[n] = np.asarray(release_knots(
                    release_info["levels"][n], t_rel, release_info["fraction"], times[n],
                    RELEASE_WIDTH))  # fmt: skip
            else:
                start_k[n] = th_rel[j:j + k]
            j += k
    # the locking-torque start, not after the ramped start: measured on test (a), the knots
    # lowered to the locking torque unlocked the wheels (the start's s² 164 against 56)
    lock_start = LOCK_START and not bool(prob.base.anti_lock) and not ramped and not released
    if lock_start:  # (with ABS: a demand the modulator caps)
        start_k = lock_level_start(hp, th_other, hist, times, start_k, t_end, dt)
    th0 = np.concatenate([th_other] + [start_k[n] for n in hist])
    x0 = z_from_theta(th0, hp.lo, hp.hi, clip=1e-4)
    m = prob.m
    p = x0.size
    D = hp.D
    P_full = np.zeros((p, p))
    P_full[hp.p_o:, hp.p_o:] = D.T @ D

    def linear(x):
        """Jacobian in physical units and residual groups at x."""
        J, r, aux = _jacobian(hp, x)
        sig = sigmoid_np(x)
        dth = np.maximum((hp.hi - hp.lo) * sig * (1.0 - sig), 1e-300)
        Jp = J / dth[None, :]
        M = int(data["y"].shape[0])
        Jd, rd = Jp[:m], r[:m]
        Jpr, rpr = Jp[M:], r[M:]
        return Jd, rd, Jpr, rpr, aux

    def choose(x):
        Jd, rd, Jpr, rpr, _ = linear(x)
        # fold the prior rows' and the smoothness gradient into a data-like constant: the
        # GN step of the full linearised objective, scored on the data rows
        v = hp.theta(x)
        H_p = Jpr.T @ Jpr
        scores = []
        dofs = []
        for lam in LAMBDA_GRID:
            A = Jd.T @ Jd + H_p + lam * P_full
            g = Jd.T @ rd + Jpr.T @ rpr + lam * P_full @ v
            Ainv = np.linalg.pinv(A)
            step = -Ainv @ g
            r_new = rd + Jd @ step
            tr = float(np.trace(Jd @ Ainv @ Jd.T))
            dofs.append(tr)
            scores.append(m * float(r_new @ r_new) / max(m - tr, 1e-9) ** 2)
        scores = np.array(scores)
        j = int(np.nanargmin(scores)) if np.any(np.isfinite(scores)) else len(LAMBDA_GRID) // 2
        return float(LAMBDA_GRID[j]), scores, np.array(dofs)

    def noise_at(x):
        """(s², ρ, whitened residuals e, dof) of the readings at x, as the constant fit
        estimates them (:meth:`Problem.noise_estimate`), and (f, path_end [m])."""
        _, (_, f, r0, path_end) = _residuals(jnp.asarray(x), hp.c)
        s2, rho, e, dof = prob.noise_estimate(r0, p, floor=True)
        return s2, rho, e, dof, (np.asarray(f)[:m], np.asarray(path_end))

    def renoise(x):
        """Re-estimate the readings' noise level s² and AR(1) ρ from the residuals at x
        (the constant fit's, which this fit starts with, are inflated wherever a
        constant input could not explain the marks) and weight the data with them."""
        s2, rho = noise_at(x)[:2]
        hp.c = dict(hp.c, data=prob.with_noise(s2, rho))
        return s2, rho

    noise = []
    scores0 = dofs0 = scores1 = None
    lam = LAMBDA_START if smoothness is None else float(smoothness)
    how = "given" if smoothness is not None else "generalised cross-validation"
    t_setup = time.perf_counter() - t0
    say(f"history fit: {', '.join(f'{n} on {k} knots' for n, k in profiles.items())} over "
        f"0–{t_end:.2f} s, L-BFGS on reverse-mode gradients (the first call compiles)")
    n_fits = 0
    x = x0
    if staged or ramped_stage:
        # stage 1, the nuisances held at their prior means; after a ramped start at a low
        # λ and with the readings weighted by the noise model itself (s² = 1, ρ = 0), not
        # by the constant fit's estimates (s² ≈ 28, ρ = 0.98 on test (a)): whitened with ρ
        # near 1 the loss sees the residuals' change from reading to reading rather than
        # their level, and the fits settled where the marks' level was missed
        # (docs/model.md §8.17)
        lam_stage, how_stage = lam, ""
        if ramped_stage:
            hp.c = dict(hp.c, data=noise_model)
            lam_stage = RAMP_STAGE_LAMBDA if smoothness is None else lam
            how_stage = f" after the ramped start, the noise model's weights, λ = {lam_stage:g}"
        hold = np.array([n in nuis for n in hp.names])
        x, info1 = _lbfgs(hp, x, lam_stage, max_iter, say, hold=hold)
        n_fits += 1
        say(f"history fit: stage 1 (nuisances at their prior means{how_stage}): "
            f"{info1['iterations']} iterations, loss {info1['loss']:.6g}")
        noise.append(renoise(x))
        say(f"history fit: noise level s2 = {noise[-1][0]:.3g}, AR(1) rho = {noise[-1][1]:.2f} "
            f"from its residuals")
    elif ramped or released:  # the ramped or release start: its own residuals' noise
        noise.append(renoise(x))
        say(f"history fit: noise level s2 = {noise[-1][0]:.3g}, AR(1) rho = {noise[-1][1]:.2f} "
            f"from the residuals of the {'ramped' if ramped else 'release'} start")
    if smoothness is None:
        lam, scores0, dofs0 = choose(x)
        say(f"history fit: smoothness λ = {lam:g} by GCV over {len(LAMBDA_GRID)} values")
    for _ in range(3):
        x, opt_info = _lbfgs(hp, x, lam, max_iter, say)
        n_fits += 1
        s2_old, rho_old = hp.noise()
        noise.append(renoise(x))
        lam1 = lam
        if smoothness is None:
            lam1, scores1, _ = choose(x)
        moved = (abs(noise[-1][0] / s2_old - 1.0) > NOISE_RTOL
                 or abs(noise[-1][1] - rho_old) > RHO_ATOL or lam1 != lam)  # fmt: skip
        if not moved:
            break
        say(f"history fit: refitting with s2 = {noise[-1][0]:.3g}, AR(1) rho = "
            f"{noise[-1][1]:.2f}, λ = {lam1:g}")
        lam = lam1
    # the knots span the fitted braking time: where the fitted stop moved by more than
    # half a knot spacing from the constant fit's (a release or a late pedal lengthens
    # it), place them anew over the fitted stop (the history interpolated there) and refit
    if not prob.impact:
        t_stop = fitted_stop_time(hp, x, dt, prob.duration)
        h = min(float(times[n][1] - times[n][0]) for n in hist)
        if math.isfinite(t_stop) and abs(t_stop - t_end) > 0.5 * h:
            say(f"history fit: the fitted stop is at {t_stop:.2f} s: knots placed anew over "
                f"0–{t_stop:.2f} s, refitting")
            x, times = respan(hp, x, times, t_stop,
                              release_info["release_time"] if released else None)
            t_end = t_stop
            x, opt_info = _lbfgs(hp, x, lam, max_iter, say)
            n_fits += 1
            noise.append(renoise(x))
    opt_info["loss"] = float(_loss(jnp.asarray(x), jnp.asarray(lam), hp.c))  # (final weights)
    t_fit = time.perf_counter() - t0 - t_setup
    say(f"history fit: {opt_info['iterations']} iterations, loss {opt_info['loss']:.6g}, "
        f"{t_fit:.1f} s")
    # Laplace at the optimum: data and prior rows, and the smoothness rows √λ D₂/s
    Jd, rd, Jpr, rpr, aux = linear(x)
    th = hp.theta(x)
    S = np.zeros((D.shape[0], p))
    S[:, hp.p_o:] = math.sqrt(lam) * D
    s_res = S @ th
    J_all = np.concatenate([Jd, Jpr, S])
    r_all = np.concatenate([rd, rpr, s_res])
    unc = tj.gauss_newton_uncertainty(J_all, r_all, list(hp.names), th, residual_variance=1.0)
    C = np.asarray(unc.covariance)
    sd = np.sqrt(np.maximum(np.diag(C), 0.0))
    # data's share of each unknown's posterior variance (C H_data C)_jj / C_jj
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.diag(C @ (Jd.T @ Jd) @ C) / np.diag(C)
    z95 = Z95
    sig = sigmoid_np(x)
    dth = np.maximum((hp.hi - hp.lo) * sig * (1.0 - sig), 1e-300)
    sd_z = sd / dth
    sd_z = np.where(np.isfinite(sd_z), sd_z, np.inf)
    ci = np.stack([hp.lo + (hp.hi - hp.lo) * sigmoid_np(x - z95 * sd_z),
                   hp.lo + (hp.hi - hp.lo) * sigmoid_np(x + z95 * sd_z)], 1)  # fmt: skip
    out_profiles, out_std, ident = {}, {}, {}
    c = hp.p_o
    for n, k in zip(hist, hp.sizes):
        out_profiles[n] = tj.Profile(times[n].copy(), th[c:c + k].copy())
        out_std[n] = sd[c:c + k].copy()
        ident[n] = dict(data_share=share[c:c + k].tolist(),
                        determined=[bool(s_ > 0.5) for s_ in share[c:c + k]],
                        ci95=ci[c:c + k].tolist())  # fmt: skip
        c += k
    k_scale, f, r0, _ = aux
    # does the history fit explain the marks? the constant fit's test
    # (_diagnostics.misfit) on the history fit's own residuals at its last noise estimate
    s2_f, rho_f, e_f, dof_f, (f_f, path_end) = noise_at(x)
    verdict = misfit(prob, e_f, f_f, path_end, s2=s2_f, rho=rho_f,
                     use_sigma=prob.obs.sigma is not None, dof=dof_f)  # fmt: skip
    info = dict(
        smoothness=lam, smoothness_choice=how, lambda_grid=list(LAMBDA_GRID),
        gcv_start=None if scores0 is None else scores0.tolist(),
        gcv_dof_start=None if dofs0 is None else dofs0.tolist(),
        gcv_optimum=None if scores1 is None else scores1.tolist(),
        knot_times_end_s=t_end, optimizer="optax.lbfgs (zoom line search)",
        staged=staged, ramped_stage=bool(ramped_stage), lock_level_start=bool(lock_start),
        ramp_start=ramp_info,
        release_start=release_info,
        noise_s2=hp.noise()[0], noise_rho=hp.noise()[1], noise_history=[list(v) for v in noise],
        iterations=opt_info["iterations"], converged=opt_info["converged"],
        loss=opt_info["loss"], fits=n_fits, data_loss=0.5 * float(rd @ rd),
        setup_time_s=t_setup, fit_time_s=t_fit, wall_time_s=time.perf_counter() - t0,
        profiles_identifiability=ident,
        misfit={k_: v for k_, v in verdict.items() if k_ not in ("warnings", "notes")},
        misfit_warnings=list(verdict["warnings"]),
        constant_fit={n: dict(value=float(rec0.values[n]),
                              std=float(rec0.std[rec0.unknowns.index(n)]),
                              ci95=[float(a) for a in rec0.ci95[rec0.unknowns.index(n)]])
                      for n in rec0.unknowns},
    )  # fmt: skip
    po = hp.p_o
    return dict(
        profiles=out_profiles, profiles_std=out_std, other=hp.other,
        values=dict(zip(hp.other, th[:po].tolist())), std=sd[:po], ci95=ci[:po],
        covariance=C[:po, :po], uncertainty=unc, residuals=rd, predicted=np.asarray(k_scale) * np.asarray(f)[:m],
        r_data=np.asarray(r0)[:m], info=info,
    )  # fmt: skip




def disagreement(values, constant_fit, names=("v0", "impact_speed")) -> list:
    """Warnings for each of ``names`` whose history-fit value (``values``, SI units) lies
    outside the constant-input fit's 95% interval (``constant_fit[name]["ci95"]``, as
    ``info["histories"]["constant_fit"]`` holds it): the two fits then disagree, and a
    report should carry both (measured: a pedal eased off gave +6.6% against the constant
    fit's −2.8% with a covering interval; a pedal applied slowly, +1.6% against +3.3% with
    an interval that missed — either can be the better one)."""
    out = []
    for n in names:
        if n not in values or n not in constant_fit:
            continue
        v, (lo, hi) = float(values[n]), constant_fit[n]["ci95"]
        if not lo <= v <= hi:
            out.append(f"the history fit's {n} = {v:.2f} m/s lies outside the constant-input "
                       f"fit's 95% interval [{lo:.2f}, {hi:.2f}] m/s: the two fits disagree; "
                       f"trust the history fit only where it converged and its residuals "
                       f"show no structure, and report both")  # fmt: skip
    return out


def release_caution(release, constant_fit) -> list:
    """A warning where the history fit started from a pedal release (``release``, the
    :func:`release_start` info; ``constant_fit`` as ``info["histories"]["constant_fit"]``
    holds it): after the release the wheels roll and lay little rubber, so the marks bound
    the speed there only weakly, and a higher v0 trades against an earlier release along a
    valley of the misfit that the Laplace interval, a local quadratic, does not follow
    (measured on test (b) of tests/test_histories.py and notebook 5: on four noise draws
    the interval missed the true v0 once, by 0.04 m/s, and held it within 0.14 m/s of
    its edge on two more; docs/model.md §8.17)."""
    if not release or not release.get("used"):
        return []
    ci = constant_fit.get("v0", {}).get("ci95")
    also = (f"; report the constant-input fit's v0 interval [{ci[0]:.2f}, {ci[1]:.2f}] m/s "
            f"beside it" if ci else "")  # fmt: skip
    return [f"the history fit starts from a pedal release at {release['release_time']:.2f} s: "
            f"after it the marks bound the speed only weakly and v0's interval may be too narrow"
            + also]


def merge(rec0, fit) -> object:
    """The :class:`~inverse.Reconstruction` of a history fit: ``rec0`` (the constant-input
    fit) with v0 and the other non-history unknowns, their std, intervals and covariance,
    the residuals, prediction and loss from the history fit, and ``profiles``,
    ``profiles_std`` and ``info["histories"]`` added. The entries of the history inputs
    under ``values``/``std`` (and ``estimate``) stay those of the constant fit, their
    cross-covariances with the other unknowns set to zero: the histories themselves are in
    ``profiles``."""
    import dataclasses

    names = list(rec0.unknowns)
    values = dict(rec0.values)
    std = np.array(rec0.std, float)
    ci95 = np.array(rec0.ci95, float)
    cov = np.array(rec0.covariance, float)
    idx = [names.index(n) for n in fit["other"]]
    for j, n in zip(idx, fit["other"]):
        values[n] = float(fit["values"][n])
    std[idx] = fit["std"]
    ci95[idx] = fit["ci95"]
    hist = [names.index(n) for n in fit["profiles"] if n in names]
    keep = np.diag(cov).copy()
    for j in hist:
        cov[j, :] = 0.0
        cov[:, j] = 0.0
        cov[j, j] = keep[j]
    cov[np.ix_(idx, idx)] = fit["covariance"]
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(std, std)
    fields = {n: values[n] for n in fit["other"] if n in tj.MANEUVER_TABLE}
    estimate = rec0.estimate.replace(**fields) if fields else rec0.estimate
    info = dict(rec0.info)
    hinfo = dict(fit["info"])
    info["histories"] = hinfo
    info["profiles_identifiability"] = hinfo["profiles_identifiability"]
    notes = list(info.get("notes", []))
    lam = hinfo["smoothness"]
    notes.append(
        f"input histories ({', '.join(f'{n}: {len(p.times)} knots' for n, p in fit['profiles'].items())}) "
        f"fitted with v0 and the other unknowns (L-BFGS, smoothness λ = {lam:g}, "
        f"{hinfo['smoothness_choice']}); v0 = {values.get('v0', float('nan')):.2f} m/s against "
        f"{hinfo['constant_fit'].get('v0', {}).get('value', float('nan')):.2f} m/s from the "
        f"constant-input fit; the constant torques stay under values, the histories are in "
        f"profiles"
    )  # fmt: skip
    info["notes"] = notes
    # the constant fit's warnings are about that fit (reported beside): labelled so; the
    # verdict on the marks is the history fit's own
    hinfo["constant_fit_misfit"] = info.get("misfit")
    info["misfit"] = hinfo["misfit"]
    warnings = [f"constant-input fit: {w}" for w in info.get("warnings", [])]
    warnings += hinfo["misfit_warnings"]
    if not hinfo["converged"]:
        warnings.append("the history fit did not meet its convergence test")
    warnings += disagreement(values, hinfo["constant_fit"])
    warnings += release_caution(hinfo.get("release_start"), hinfo["constant_fit"])
    info["warnings"] = warnings
    return dataclasses.replace(
        rec0, estimate=estimate, values=values, std=std, ci95=ci95, covariance=cov,
        correlation=corr, loss=float(hinfo["loss"]), residuals=np.asarray(fit["r_data"]),
        predicted=np.asarray(fit["predicted"]), info=info, profiles=dict(fit["profiles"]),
        profiles_std={n: np.asarray(v) for n, v in fit["profiles_std"].items()},
    )  # fmt: skip


__all__ = ["check_profiles", "check_smoothness", "fit_histories", "merge", "second_difference"]
