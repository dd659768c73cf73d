"""The reconstruction problem: unknowns, bounds, data arrays, residuals (docs/model.md §8).

A :class:`Problem` holds everything about one mark observation that the solver needs:
the checked unknowns and their bounds, the known part of the manoeuvre, the padded data
arrays, the integration step and the observation horizon. Its residual functions are
pure functions of the unknowns.

Unknowns live in bounds through a smooth reparametrisation θ = lo + (hi − lo)·σ(z)
(σ the logistic function); the solver works in z (:func:`residuals_z`), the Jacobian in
physical units follows by the chain rule (:func:`dtheta_dz`).

Bounds and units of the manoeuvre fields come from :data:`twqd_jax.MANEUVER_TABLE`
(``fit_lo``, ``fit_hi``, ``unit``); the road friction scale ``mu_scale`` is an unknown of
its own, 0.3–2 (dimensionless).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

import twqd_jax as tj

from ._baseline import skid_formula_estimate
from ._diagnostics import ar1_estimate, significant_rho
from ._loss import DEFAULT_FLOOR, DEFAULT_REL, simulate_marks, weighted_residuals, whiten
from ._observations import DEFAULT_DT, WHEELS, MarkObservation
from ._priors import FRICTION_SCALE, IMPACT_SPEED, P_REF, param_group, prior_bounds, \
    resolve_priors, unit_of

DEFAULT_UNKNOWNS = ("v0", "brake_torque_front", "brake_torque_rear")
ENDS = ("rest", "impact")
NOISE = "measurement noise"  # the readings' row group (Problem.row_groups, the budget)
UNKNOWN_NAMES = tuple(tj.MANEUVER_TABLE) + (FRICTION_SCALE,)
DEFAULT_BOUNDS = {name: (info.fit_lo, info.fit_hi) for name, info in tj.MANEUVER_TABLE.items()}
DEFAULT_BOUNDS[FRICTION_SCALE] = (0.3, 2.0)
UNITS = {name: info.unit for name, info in tj.MANEUVER_TABLE.items()}
UNITS[FRICTION_SCALE] = "-"
A_MIN = 2.0  # m/s²: the horizon covers the observed extent at this (gentle) deceleration
PAD = 64  # readings are padded to a multiple of this, so files share compiled solvers
GUIDE_SIGMA = 0.1  # guide row: mark length error in units of this × the reading spacing
# known manoeuvre fields a caller does not give (steering straight, the engine's ramp)
KNOWN_DEFAULTS = dict(v0=20.0, steering_wheel_angle=0.0, brake_torque_front=0.0,
                      brake_torque_rear=0.0, ramp_time=0.15)  # fmt: skip


# ---------------------------------------------------------------------------------------
# checks (plain Python, at the boundary)
# ---------------------------------------------------------------------------------------
def check_unknowns(unknowns) -> tuple:
    """The unknowns as a tuple of distinct names among :data:`UNKNOWN_NAMES`."""
    if isinstance(unknowns, str):
        unknowns = (unknowns,)
    unknowns = tuple(unknowns)
    if not unknowns:
        raise ValueError("unknowns must name at least one of " + ", ".join(UNKNOWN_NAMES))
    for u in unknowns:
        if u not in UNKNOWN_NAMES:
            raise ValueError(f"unknowns: {u!r} is not one of {', '.join(UNKNOWN_NAMES)}")
    if len(set(unknowns)) != len(unknowns):
        raise ValueError(f"unknowns must not repeat a name, got {unknowns}")
    return unknowns


def check_bounds(unknowns, bounds) -> np.ndarray:
    """(p, 2) lower and upper bound of each unknown [its unit, :data:`UNITS`], within
    :data:`DEFAULT_BOUNDS` (the default)."""
    bounds = dict(bounds or {})
    for k in bounds:
        if k not in UNKNOWN_NAMES:
            raise ValueError(f"bounds: {k!r} is not one of {', '.join(UNKNOWN_NAMES)}")
    out = []
    for u in unknowns:
        lo, hi = bounds.get(u, DEFAULT_BOUNDS[u])
        lo, hi = float(lo), float(hi)
        dlo, dhi = DEFAULT_BOUNDS[u]
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"bounds[{u!r}] must be finite with lower < upper, got {(lo, hi)}")
        if lo < dlo or hi > dhi:
            raise ValueError(
                f"bounds[{u!r}] = {(lo, hi)} leaves the physical range [{dlo}, {dhi}] {UNITS[u]}"
            )
        out.append((lo, hi))
    return np.array(out, dtype=float)


def base_maneuver(unknowns, known):
    """(manoeuvre with the known fields, known friction scale or None). ``known`` may
    also hold ``anti_lock`` (True/False: the manoeuvre's static ABS switch, docs/model.md
    §4.11), so every problem built from the same ``known`` runs the same brake."""
    known = dict(known or {})
    anti_lock = known.pop("anti_lock", False)
    if not isinstance(anti_lock, (bool, np.bool_)):
        raise ValueError(f"known['anti_lock'] must be True or False, got {anti_lock!r}")
    for k in known:
        if k not in UNKNOWN_NAMES:
            raise ValueError(f"known: {k!r} is not one of {', '.join(UNKNOWN_NAMES)}")
        if k in unknowns:
            raise ValueError(f"known: {k!r} is also listed in unknowns")
    for k in ("v0", "brake_torque_front", "brake_torque_rear"):
        if k not in unknowns and k not in known:
            raise ValueError(f"{k} is neither an unknown nor given in known=")
    fields = {k: float(known.get(k, KNOWN_DEFAULTS[k])) for k in tj.MANEUVER_FIELDS}
    man = tj.Maneuver(**fields, anti_lock=bool(anti_lock))
    tj.check_maneuver(man)
    mu_scale = known.get(FRICTION_SCALE)
    return man, (None if mu_scale is None else float(mu_scale))


def observation_horizon(obs: MarkObservation, base: tj.Maneuver) -> float:
    """Integration horizon of the fit [s]: the time to stop within the longest visible
    mark (plus one reading spacing) at a gentle deceleration ``A_MIN`` = 2 m/s², plus the
    input ramp and 0.5 s, rounded up to 0.5 s (nearby files share a compiled solver). A
    fit whose vehicle has neither stopped nor passed the last reading by then is redone
    with twice the horizon (:func:`inverse.reconstruct`)."""
    d = max(obs.mark_lengths().values())
    spacings = [obs.for_wheel(w)[0] for w in obs.wheels]
    gaps = [np.min(np.diff(s)) for s in spacings if s.size > 1]
    d += max(gaps) if gaps else 0.1
    t = math.sqrt(2.0 * max(d, 0.5) / A_MIN) + float(base.ramp_time) + 0.5
    return float(math.ceil(2.0 * t) / 2.0)


# ---------------------------------------------------------------------------------------
# the bounded reparametrisation
# ---------------------------------------------------------------------------------------
def z_from_theta(theta, lo, hi, clip=1e-9):
    """Solver coordinates z of physical unknowns ``theta`` (NumPy; the logit, clipped
    ``clip`` of the range inside the bounds)."""
    x = np.clip((theta - lo) / (hi - lo), clip, 1 - clip)
    return np.log(x) - np.log1p(-x)


def sigmoid_np(z):
    """Logistic function in NumPy without overflow for a start driven far past a bound."""
    z = np.asarray(z, float)
    e = np.exp(-np.abs(z))
    return np.where(z >= 0, 1.0 / (1.0 + e), e / (1.0 + e))


def theta_from_z(z, lo, hi):
    """Physical unknowns at solver coordinates ``z`` (NumPy)."""
    return lo + (hi - lo) * sigmoid_np(z)


def dtheta_dz(z, lo, hi):
    """dθ/dz of the reparametrisation at ``z`` (NumPy), physical units per unit z."""
    sig = sigmoid_np(z)
    return (hi - lo) * sig * (1.0 - sig)


# ---------------------------------------------------------------------------------------
# residuals as pure functions of one point
# ---------------------------------------------------------------------------------------
def _assemble(theta, names, data):
    """(manoeuvre, parameters, friction table, anchor) at physical unknowns ``theta``:
    manoeuvre fields, the friction scale and parameter leaves (nuisances) by name. A
    fitted mass carries the sprung mass with it (the load sits in the body), a fitted CG
    position ``a`` keeps the wheelbase, a fitted wear exponent turns the wear law about
    ``P_REF`` (:mod:`inverse._priors`)."""
    base, params, table = data["base"], data["params"], data["table"]
    fields, leaves = {}, {}
    scale = table.scale
    for i, n in enumerate(names):
        if n == FRICTION_SCALE:
            scale = theta[i]
        elif n in tj.MANEUVER_TABLE:
            fields[n] = theta[i]
        else:
            leaves[n] = theta[i]
    man = base.replace(**fields) if fields else base
    if "m" in leaves:
        leaves["m_s"] = params.vehicle.m_s * leaves["m"] / params.vehicle.m
    if "a" in leaves and "b" not in leaves:  # the CG moves, the wheelbase stays
        leaves["b"] = params.vehicle.a + params.vehicle.b - leaves["a"]
    if "wear_b" in leaves:
        a = leaves.get("wear_a", params.rubber.wear_a)
        leaves["wear_a"] = a * jnp.exp((params.rubber.wear_b - leaves["wear_b"]) * math.log(P_REF))
    p = params.replace(road=params.road.replace(mu_scale=scale))
    if leaves:
        p = tj.with_leaves(p, {f"{param_group(n)}.{n}": v for n, v in leaves.items()})
    anchor = 0.0 * sum(leaves.values()) if leaves else 0.0
    return man, p, table.replace(scale=scale), anchor


def residuals_theta(theta, data, *, names, n_steps, impact=False, axis_name=None,
                    stage_loop=True):  # fmt: skip
    """Weighted residuals at physical ``theta`` (p,) and a dict of diagnostics.

    Rows: the readings (M,: AR(1)-whitened with ``data["rho"]``, times ``data["w_data"]``
    = 1/s, zero on the padding), one guide row per wheel (weighted by ``data["w_len"]``:
    the observed minus the simulated mark length), one row per prior
    ((T(θ) − T(mean))/sd_T, :mod:`inverse._priors`), and the impact-speed prior row
    (weighted by ``data["w_imp"]``, 0 without one). Diagnostics: ``k`` intensity scale,
    ``f`` cell means [kg/m], ``r_data`` the readings' residuals before whitening and
    weighting, ``gate``, ``path_end`` [m], ``steps``, ``speed_end`` [m/s].
    """
    if jnp.shape(theta) != (len(names),):  # (static: checked once, at trace time)
        raise ValueError(f"theta must hold one value per unknown, {len(names)} in the order "
                         f"{', '.join(names)}; got shape {jnp.shape(theta)}")
    man, p, table, anchor = _assemble(theta, names, data)
    f, info = simulate_marks(
        p, man, table, data["wheel"], data["lo"], data["hi"], dt=data["dt"], n_steps=n_steps,
        axis_name=axis_name, stage_loop=stage_loop, anchor=anchor,
        impact_at=data["impact_at"] if impact else None, seen=data["seen"],
        limit=data["n_limit"],
    )  # fmt: skip
    r0, k = weighted_residuals(
        f, data["y"], data["sigma"], data["mask"], use_sigma=data["use_sigma"],
        relative=data["relative"], rel=data["rel"], floor=data["floor"],
    )  # fmt: skip
    r = data["w_data"] * whiten(r0, data["prev"], data["has_prev"], data["rho"])
    r_len = (data["w_len"] * data["len_mask"] * (data["len_obs"] - info["path_end"])
             / data["len_sigma"])  # fmt: skip
    th = theta[data["prior_idx"]]
    t_th = jnp.where(data["prior_log"], jnp.log(jnp.maximum(th, 1e-300)), th)
    r_prior = (t_th - data["prior_center"]) / data["prior_scale"]
    v_imp = info["speed_end"]
    r_imp = data["w_imp"] * (v_imp - data["imp_mean"]) / data["imp_sd"]
    r = jnp.concatenate([r, r_len, r_prior, r_imp[None]])
    return r, dict(k=k, f=f, r_data=r0, gate=info["gate"], path_end=info["path_end"],
                   steps=info["steps"], speed_end=v_imp)  # fmt: skip


def residuals_z(z, data, *, names, n_steps, impact=False, axis_name=None):
    """:func:`residuals_theta` at solver coordinates ``z`` (p,)."""
    theta = data["lo_b"] + (data["hi_b"] - data["lo_b"]) * jax.nn.sigmoid(z)
    return residuals_theta(theta, data, names=names, n_steps=n_steps, impact=impact,
                           axis_name=axis_name)  # fmt: skip


# ---------------------------------------------------------------------------------------
# the problem
# ---------------------------------------------------------------------------------------
class Problem:
    """The reconstruction problem for one observation: data arrays and pure functions.

    Built by :func:`inverse.reconstruct`; exposed for tests, notebooks and benchmarks
    (the loss the optimiser minimises, its gradient, the residual Jacobian).

    Args: as :func:`inverse.reconstruct` (``obs``, ``params``, ``unknowns``, ``known``,
    ``bounds``, ``relative``, ``dt`` [s], ``duration`` [s], ``rel``, ``floor``, ``pad_to``,
    ``priors``, ``default_priors``, ``end``, ``impact_at`` [m], ``impact_speed``).

    Attributes:
        names: every fitted unknown: the caller's ``unknowns``, then the nuisances that
            priors add.  primary: the caller's unknowns.  priors: the
            :class:`~inverse._priors.Prior` of the fit.  bounds: (p, 2) [SI units].
        base: the known manoeuvre.  params: float64 parameters (with a known friction
        scale).  end: ``"rest"`` or ``"impact"``.  impact_at: point of impact along the
        path [m] (None at rest).  impact_prior: (mean, sd) [m/s] or None.
        dt: RK4 step [s].  duration: observation horizon [s] (:func:`observation_horizon`).
        n_steps: the horizon in RK4 steps.  n_loop: the static length of the compiled
        loop that runs them (:func:`twqd_jax.steps_bucket`).  obs: the readings compared
        (at an impact, those before it).  m: their number.  n_dropped: readings past the
        impact point.
        skid_distance: longest visible mark [m].  v_skid: skid-formula v0 [m/s] (to a
        stop, or to the impact speed of the prior) and mu_skid the friction coefficient
        used for it.  data: dict of arrays passed to the solver (readings padded to a
        multiple of 64 rows or to ``pad_to``).
    """

    def __init__(self, obs, params, *, unknowns=DEFAULT_UNKNOWNS, known=None, bounds=None,
                 relative=False, dt=DEFAULT_DT, duration=None, rel=DEFAULT_REL,
                 floor=DEFAULT_FLOOR, pad_to=None, priors=None, default_priors=True,
                 end="rest", impact_at=None, impact_speed=None):  # fmt: skip
        if not isinstance(obs, MarkObservation):
            raise ValueError(f"obs must be an inverse.MarkObservation, got {type(obs).__name__}")
        if not isinstance(params, tj.Params):
            raise ValueError(f"params must be twqd_jax.Params, got {type(params).__name__}")
        if jnp.result_type(float) != jnp.float64:
            raise ValueError(
                "reconstruct needs float64: call jax.config.update('jax_enable_x64', True) "
                "before using JAX (the twqd CLI does this)"
            )
        if not (0.0 < float(rel) < 1.0) or not (0.0 < float(floor) < 1.0):
            raise ValueError(f"rel and floor must be in (0, 1), got {rel}, {floor}")
        if not float(np.max(obs.deposit)) > 0:
            raise ValueError("obs has no positive deposit: there is no mark to reconstruct from")
        if end not in ENDS:
            raise ValueError(f"end must be 'rest' or 'impact', got {end!r}")
        self.end = end
        self.primary = check_unknowns(unknowns)
        self.base, known_scale = base_maneuver(self.primary, known)
        self.relative = bool(relative)
        self.dt = float(dt)
        if not (0.0 < self.dt <= 0.01):
            raise ValueError(f"dt must be in (0, 0.01] s, got {dt}")
        params = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float64), params)
        if known_scale is not None:
            params = params.replace(road=params.road.replace(mu_scale=known_scale))
        self.params = params

        # where the marks end
        self.impact_at, self.impact_prior, self.n_dropped = None, None, 0
        if end == "rest":
            if impact_at is not None or impact_speed is not None:
                raise ValueError("impact_at and impact_speed need end='impact'")
        else:
            reach = float(np.max(obs.s))
            if impact_at is None:
                impact_at = max(obs.mark_lengths().values())
            impact_at = float(impact_at)
            if not (math.isfinite(impact_at) and 0.5 <= impact_at <= 1e4):
                raise ValueError(f"impact_at must be a distance in [0.5, 1e4] m, got {impact_at}")
            keep = obs.s <= impact_at
            if not np.any(keep & (obs.deposit > 0)):
                raise ValueError(f"impact_at = {impact_at:g} m leaves no mark before the impact "
                                 f"(the readings reach {reach:g} m)")  # fmt: skip
            self.n_dropped = int(np.sum(~keep))
            obs = MarkObservation(obs.wheel[keep], obs.s[keep], obs.deposit[keep],
                                  None if obs.sigma is None else obs.sigma[keep], obs.source)  # fmt: skip
            self.impact_at = impact_at
            if impact_speed is not None:
                try:
                    mean, sd = (float(x) for x in impact_speed)
                except (TypeError, ValueError):
                    raise ValueError("impact_speed must be a pair (mean, sd) in m/s, got "
                                     f"{impact_speed!r}") from None  # fmt: skip
                if not (math.isfinite(mean) and 0 <= mean <= 70 and math.isfinite(sd) and sd > 0):
                    raise ValueError(f"impact_speed = {(mean, sd)}: mean must be in [0, 70] m/s "
                                     "and sd > 0")  # fmt: skip
                self.impact_prior = (mean, sd)
        self.obs = obs

        # the unknowns: the caller's, then the nuisances of the priors
        self.priors = resolve_priors(
            priors, default_priors, params, unknowns=self.primary, known=known,
            relative=self.relative, impact=end == "impact",
        )  # fmt: skip
        if any(pr.name == IMPACT_SPEED for pr in self.priors):
            if self.impact_prior is not None:
                raise ValueError("give the impact-speed prior once: impact_speed= or "
                                 "priors['impact_speed']")  # fmt: skip
            pr = next(pr for pr in self.priors if pr.name == IMPACT_SPEED)
            self.impact_prior = (pr.mean, pr.sd)
        self.priors = tuple(pr for pr in self.priors if pr.name != IMPACT_SPEED)
        nuisances = tuple(pr.name for pr in self.priors if pr.name not in self.primary)
        self.names = self.primary + nuisances
        b = [tuple(x) for x in check_bounds(self.primary, bounds)]
        by_name = {pr.name: pr for pr in self.priors}
        b += [prior_bounds(by_name[n]) for n in nuisances]
        self.bounds = np.array(b, dtype=float)
        for n, (lo, hi) in zip(self.names, self.bounds):
            pr = by_name.get(n)
            if pr is not None and not (lo < pr.mean < hi):
                raise ValueError(f"the prior of {n} (mean {pr.mean:g} {unit_of(n)}) lies outside "
                                 f"its bounds [{lo:g}, {hi:g}]")  # fmt: skip

        self.table = tj.friction_table(params)
        lengths = obs.mark_lengths()
        self.skid_distance = max(lengths.values())
        self.v_skid, self.mu_skid = skid_formula_estimate(self.skid_distance, params)
        self.v_skid_rest = self.v_skid
        if self.impact_prior is not None:
            self.v_skid = math.sqrt(self.impact_prior[0] ** 2 + self.v_skid**2)
        if duration is not None and not (0.0 < float(duration) <= 300.0):
            raise ValueError(f"duration must be in (0, 300] s, got {duration}")
        self.duration = float(duration) if duration else observation_horizon(obs, self.base)
        self.n_steps = int(math.ceil(self.duration / self.dt - 1e-9))
        # the static length of the compiled loop, run to n_steps (data["n_limit"]): the
        # horizons of one bucket share the solver's programs (twqd_jax.steps_bucket)
        self.n_loop = tj.steps_bucket(self.n_steps)
        m = obs.n
        self.m = m
        M = PAD * int(math.ceil(m / PAD))
        if pad_to is not None:
            if int(pad_to) < m:
                raise ValueError(f"pad_to must be ≥ the number of readings {m}, got {pad_to}")
            M = int(pad_to)
        lo, hi = obs.cell_edges()
        if self.impact_at is not None:  # cells end at the impact: nothing is compared past it
            hi = np.minimum(hi, self.impact_at)
            hi = np.maximum(hi, lo + 1e-6)
        pad = M - m

        def padded(x, fill):
            return jnp.asarray(np.concatenate([np.asarray(x, float), np.full(pad, fill)]))

        sigma = obs.sigma if obs.sigma is not None else np.ones(m)
        # guide rows of the solver's first stage: the observed mark length of each wheel
        len_obs, len_sig, len_mask = np.zeros(4), np.ones(4), np.zeros(4)
        for name, length in lengths.items():
            w = WHEELS.index(name)
            if length > 0:
                sw = obs.for_wheel(name)[0]
                k = int(np.searchsorted(sw, length))
                gap = float(sw[min(k, sw.size - 1)] - sw[max(k - 1, 0)]) if sw.size > 1 else 0.1
                len_obs[w], len_sig[w], len_mask[w] = length, max(GUIDE_SIGMA * gap, 0.01), 1.0
        # the previous reading of the same wheel (AR(1) whitening)
        prev = np.arange(M)
        has_prev = np.zeros(M)
        same = obs.wheel[1:] == obs.wheel[:-1]
        prev[1:m][same] = np.arange(m - 1)[same]
        has_prev[1:m][same] = 1.0
        seen = np.zeros(4)
        seen[np.unique(obs.wheel)] = 1.0
        imp_mean, imp_sd = self.impact_prior or (0.0, 1.0)
        self.data = dict(
            base=jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float64), self.base),
            params=params, table=self.table,
            wheel=jnp.asarray(np.concatenate([obs.wheel, np.zeros(pad, int)])),
            lo=padded(lo, 0.0), hi=padded(hi, 1.0), y=padded(obs.deposit, 0.0),
            sigma=padded(sigma, 1.0), mask=padded(np.ones(m), 0.0),
            use_sigma=jnp.asarray(obs.sigma is not None), relative=jnp.asarray(self.relative),
            rel=jnp.asarray(float(rel)), floor=jnp.asarray(float(floor)),
            dt=jnp.asarray(self.dt), n_limit=jnp.asarray(self.n_steps, jnp.int32),
            lo_b=jnp.asarray(self.bounds[:, 0]),
            hi_b=jnp.asarray(self.bounds[:, 1]),
            len_obs=jnp.asarray(len_obs), len_sigma=jnp.asarray(len_sig),
            len_mask=jnp.asarray(len_mask), w_len=jnp.asarray(0.0),
            w_data=jnp.asarray(1.0), rho=jnp.asarray(0.0),
            prev=jnp.asarray(prev), has_prev=jnp.asarray(has_prev), seen=jnp.asarray(seen),
            prior_idx=jnp.asarray(np.array([self.names.index(pr.name) for pr in self.priors],
                                           dtype=int)),
            prior_log=jnp.asarray(np.array([pr.kind == "lognormal" for pr in self.priors], bool)),
            prior_center=jnp.asarray(np.array([pr.center for pr in self.priors], float)),
            prior_scale=jnp.asarray(np.array([pr.scale for pr in self.priors], float)),
            impact_at=jnp.asarray(self.impact_at if self.impact_at is not None else 0.0),
            w_imp=jnp.asarray(1.0 if self.impact_prior is not None else 0.0),
            imp_mean=jnp.asarray(float(imp_mean)), imp_sd=jnp.asarray(float(imp_sd)),
        )  # fmt: skip

    def row_groups(self) -> dict:
        """Row slices of the residual vector of :func:`residuals_theta` by source: the
        readings (``"measurement noise"``, the real ones only), then ``"prior <name>"`` for
        each prior and ``"prior impact_speed"`` if there is one (the padding, the guide rows
        and an unused impact row are left out)."""
        M = int(self.data["y"].shape[0])
        groups = {NOISE: slice(0, self.m)}
        k = M + 4  # after the padded readings and the four guide rows
        for pr in self.priors:
            groups[f"prior {pr.name}"] = slice(k, k + 1)
            k += 1
        if self.impact_prior is not None:
            groups["prior impact_speed"] = slice(k, k + 1)
        return groups

    @property
    def impact(self) -> bool:
        """Whether the marks end at an impact (the time loop ends at ``impact_at``)."""
        return self.end == "impact"

    def with_guide(self, weight: float) -> dict:
        """The data arrays with the guide rows weighted by ``weight`` (0: the loss alone)."""
        return dict(self.data, w_len=jnp.asarray(float(weight)))

    def with_noise(self, s2: float, rho: float) -> dict:
        """The data arrays with the readings weighted by 1/√s2 and AR(1)-whitened with
        ``rho`` (the noise level and correlation estimated from a previous fit)."""
        return dict(self.data, w_data=jnp.asarray(1.0 / math.sqrt(s2)), rho=jnp.asarray(rho))

    def noise_estimate(self, r, p: int, *, floor: bool = False):
        """(s², ρ, e, dof): the readings' noise level and AR(1) correlation estimated from
        their residuals ``r`` (the first :attr:`m` rows, unwhitened, weighted by the noise
        model) at a fit of ``p`` unknowns: ρ the lag-one correlation along each wheel's
        mark (:func:`inverse._diagnostics.significant_rho`: 0 unless significant), e the
        residuals whitened with it, dof = m − p (− 1 in relative mode, for the fitted
        intensity scale) and s² = eᵀe / dof (1 when the readings carry their own σ).

        ``floor``: dof at least 1 and s² above 0 (the history fit, whose knots may come
        close to the readings' count) instead of an error when m ≤ p."""
        m = self.m
        r = np.asarray(r)[:m]
        prev = np.asarray(self.data["prev"])[:m]
        has_prev = np.asarray(self.data["has_prev"])[:m]
        rho = significant_rho(ar1_estimate(r, prev, has_prev), int(has_prev.sum()))
        e = np.asarray(whiten(r, prev, has_prev, rho))
        dof = m - p - (1 if self.relative else 0)
        if floor:
            dof = max(dof, 1)
        elif dof <= 0:
            raise ValueError(f"need more readings ({m}) than unknowns ({p}) to estimate the noise")
        s2 = 1.0 if self.obs.sigma is not None else float(e @ e) / dof
        return (max(s2, 1e-300) if floor else s2), rho, e, dof

    # pure functions of the physical unknowns (for tests, notebooks, the report)
    def residuals(self, theta, *, stage_loop=True):
        """Weighted residuals (m,) of the readings at physical unknowns ``theta`` (p,);
        ``stage_loop`` as in :func:`inverse._loss.simulate_marks` (same values to
        rounding)."""
        r, _ = residuals_theta(jnp.asarray(theta, jnp.float64), self.data, names=self.names,
                               n_steps=self.n_loop, impact=self.impact,
                               stage_loop=stage_loop)  # fmt: skip
        return r[: self.m]  # (the guide rows are zero outside the first stage)

    def loss(self, theta):
        """The data part of the loss, ½Σr² over the readings (dimensionless), at physical
        ``theta`` (p,)."""
        r = self.residuals(theta)
        return 0.5 * jnp.dot(r, r)

    def jacobian(self, theta):
        """(m, p) Jacobian of the weighted residuals in physical units (forward mode)."""
        return jax.jacfwd(self.residuals)(jnp.asarray(theta, jnp.float64))

    def gradient(self, theta):
        """Gradient of :meth:`loss`, Jᵀr (p,), per physical unit of each unknown."""
        return self.jacobian(theta).T @ self.residuals(theta)


__all__ = [
    "DEFAULT_BOUNDS",
    "DEFAULT_UNKNOWNS",
    "ENDS",
    "FRICTION_SCALE",
    "UNITS",
    "UNKNOWN_NAMES",
    "Problem",
    "observation_horizon",
]
