"""Uncertain inputs carried as priors: the default spreads, the user's priors, their form.

A prior makes a quantity the caller does not know exactly a fitted unknown of its own
(a nuisance parameter) with one extra residual row,

    r = (T(θ) − T(mean)) / sd_T,

T the identity (a normal prior, sd_T = sd) or the logarithm (a log-normal prior, median
``mean``, sd_T = √(ln(1 + (sd/mean)²)) ≈ sd/mean). The fit is then the posterior mode
(MAP) and the Gauss–Newton (Laplace) covariance of the stacked residuals is marginal over
the priors (docs/model.md §8.12). Log-normal is used where a quantity is positive and its
spread is relative (masses, friction and wear coefficients, stiffnesses, torques,
speeds); normal where it is signed or an exponent (steering-wheel angle, wear exponent)
and for the speed at an impact.

Names a prior may carry:

* a parameter leaf by its field name, as :func:`twqd_jax.default_params` takes it (``m``,
  ``wear_a``, ``wear_b``, ``cx_coef``, ``a``, …), except the leaves that define the
  friction table (road roughness, rubber viscoelasticity: carry the road's friction
  uncertainty as ``mu_scale`` or ``drag_factor``);
* ``mu_scale``, the road's friction scale;
* ``drag_factor``: a measured drag factor f (the vehicle's full-slide deceleration / g on
  this road, e.g. from a test skid or a drag sled). It becomes a prior on ``mu_scale``
  through the model: mean f / f₁, relative sd sd_f / f, where f₁ is the model's own
  full-slide drag factor at ``mu_scale`` = 1 (a four-wheel locked stop from 50 km/h, so
  rolling resistance, drag and load transfer are the model's, not μ = f);
* a manoeuvre field that is not an unknown (``steering_wheel_angle``, ``ramp_time``, …).

The wear law w = a·P^b is carried as its level at a reference friction power and its
shape: when ``wear_b`` is fitted, the coefficient used is a·P_ref^(b₀ − b) (b₀ the
parameter file's exponent, P_ref = :data:`P_REF`), so a prior on ``wear_a`` is a prior on
the wear rate at P_ref and a prior on ``wear_b`` turns the law about that point instead
of rescaling it by P^Δb (a factor 1.6 at 20 kW for Δb = 0.05).

Plain Python on concrete numbers (it runs once, before the fit).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

import twqd_jax as tj

P_REF = 2.0e4  # W: pivot of the wear exponent (a locked wheel at 15–25 m/s: 15–60 kW)
FRICTION_SCALE = "mu_scale"
DRAG_FACTOR = "drag_factor"
IMPACT_SPEED = "impact_speed"
DRAG_TEST_SPEED = 50.0 / 3.6  # m/s: the test skid that defines the model's drag factor
N_SD = 6.0  # a nuisance is fitted within mean ± 6 sd (in T), inside its valid range
# leaves that define the friction table (not fitted: the table is built once per fit)
FRICTION_LEAVES = tuple(n for n in tj.PARAM_INFO["road"] if n != FRICTION_SCALE) + (
    "E0", "E_inf", "tau", "n", "nu",
)  # fmt: skip
NORMAL = ("steering_wheel_angle", "wear_b", "ramp_time", IMPACT_SPEED)  # signed, exponent, ≥ 0


@dataclasses.dataclass(frozen=True)
class DefaultPrior:
    """A documented default prior: centred on the value the caller's parameters hold.

    Attributes:
        spread: relative sd (log-normal) or sd in SI units (normal).
        kind: ``"lognormal"`` or ``"normal"``.
        source: why this spread (what varies between real cars, tires and roads).
    """

    spread: float
    kind: str
    source: str
    mean: float | None = None  # None: the value in the caller's parameters


DEFAULT_PRIORS: dict[str, DefaultPrior] = {
    FRICTION_SCALE: DefaultPrior(
        0.10, "lognormal",
        "road friction scale, 10% (log-normal): the sliding friction of one surface class "
        "(dry dense asphalt) varies by about ±10–15% between roads, seasons and tires, and "
        "a drag-sled or test-skid measurement is rarely better than ±5–10% (give "
        "drag_factor=(f, sd) when the road was measured)",
    ),
    "m": DefaultPrior(
        0.05, "lognormal",
        "vehicle mass, 5% (log-normal): curb mass from a data sheet plus occupants, fuel "
        "and load, 75–300 kg on a 1.5 t car",
    ),
    "wear_a": DefaultPrior(
        0.30, "lognormal",
        "wear-law level at P_ref = 20 kW, 30% (log-normal): tread abrasion rates of "
        "passenger-car tires of one size differ by a factor of about two between "
        "products and with tread compound, temperature and age; the paper's one tire "
        "fixed its value to a few per cent only",
    ),
    "wear_b": DefaultPrior(
        0.10, "normal",
        "wear-law exponent, ±0.1 (normal, about the level at P_ref): published fits of "
        "w = a·P^b put b between about 1 and 1.3 for passenger-car tread compounds",
    ),
    "a": DefaultPrior(
        0.07, "lognormal",
        "CG to front axle, 7% (log-normal): the longitudinal CG position follows the axle "
        "loads, which shift with occupants and load by several per cent of the wheelbase",
    ),
    "cx_coef": DefaultPrior(
        0.15, "lognormal",
        "longitudinal slip stiffness per unit load, 15% (log-normal): it differs between "
        "tire products by ±15–20% and changes with inflation, temperature and tread depth",
    ),
    "ramp_time": DefaultPrior(
        0.10, "normal",
        "pedal application (brake build-up) time, 0.25 ± 0.1 s (normal): the build-up "
        "of a panic stop takes 0.1–0.4 s with driver and brake system; the marks' onset "
        "depends on it (give known ramp_time= if it was measured)",
        mean=0.25,
    ),
}
"""name -> :class:`DefaultPrior`: what a user rarely knows exactly (docs/model.md §8.12).
Each is centred on the caller's parameter value; its spread is how much that quantity
varies between real cars, tires and roads."""


@dataclasses.dataclass(frozen=True)
class Prior:
    """One prior on a fitted quantity (SI units).

    Attributes:
        name: the quantity.  mean: its mean (the median of a log-normal).  sd: its
        standard deviation (SI).  kind: ``"lognormal"`` or ``"normal"``.
        source: where it came from (``"default: …"``, ``"user"``, ``"drag_factor …"``).
    """

    name: str
    mean: float
    sd: float
    kind: str
    source: str = "user"

    @property
    def center(self) -> float:
        """T(mean): the prior's centre in its fitted coordinate."""
        return math.log(self.mean) if self.kind == "lognormal" else self.mean

    @property
    def scale(self) -> float:
        """sd_T: the prior's spread in its fitted coordinate (log units for a log-normal)."""
        if self.kind == "lognormal":
            return math.sqrt(math.log1p((self.sd / self.mean) ** 2))
        return self.sd

    def interval(self) -> tuple[float, float]:
        """mean ± :data:`N_SD` sd in T, back in SI units (the fit's bounds before the valid
        range is applied)."""
        lo, hi = self.center - N_SD * self.scale, self.center + N_SD * self.scale
        if self.kind == "lognormal":
            return math.exp(lo), math.exp(hi)
        return lo, hi

    def describe(self, short: bool = False) -> str:
        """``m ~ log-normal(mean 1500, sd 75) [source]`` (without the source if ``short``)."""
        kind = "log-normal" if self.kind == "lognormal" else "normal"
        text = f"{self.name} ~ {kind}(mean {self.mean:.4g}, sd {self.sd:.3g})"
        return text if short else f"{text} [{self.source}]"


def param_group(name: str):
    """The :data:`twqd_jax.PARAM_INFO` group of a parameter leaf, or None."""
    for group, infos in tj.PARAM_INFO.items():
        if name in infos:
            return group
    return None


def unit_of(name: str) -> str:
    """SI unit of a fitted quantity ("-" if dimensionless)."""
    if name in tj.MANEUVER_TABLE:
        return tj.MANEUVER_TABLE[name].unit
    if name == IMPACT_SPEED:
        return "m/s"
    group = param_group(name)
    if group is not None:
        return tj.PARAM_INFO[group][name].unit or "-"
    return "-"


def valid_range(name: str) -> tuple[float, float]:
    """Range a fitted quantity may take [SI]: a manoeuvre field's fit range, a parameter
    leaf's valid interval, the friction scale 0.3–2."""
    if name in tj.MANEUVER_TABLE:
        info = tj.MANEUVER_TABLE[name]
        return float(info.fit_lo), float(info.fit_hi)
    if name == FRICTION_SCALE:
        return 0.3, 2.0
    if name == IMPACT_SPEED:
        return 0.0, 70.0
    info = tj.PARAM_INFO[param_group(name)][name]
    lo, hi, _, _ = info.bounds
    return lo, min(hi, 1e12)


def _value_in(params, name) -> float:
    group = param_group(name)
    return float(np.asarray(getattr(getattr(params, group), name)))


def model_drag_factor(params) -> float:
    """The model's full-slide drag factor f₁ at ``mu_scale`` = 1: a four-wheel locked stop
    from :data:`DRAG_TEST_SPEED` (50 km/h), f₁ = v²/(2 g d_stop) (dimensionless)."""
    import jax
    import jax.numpy as jnp

    p = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float64), params)
    p = p.replace(road=p.road.replace(mu_scale=1.0))
    man = tj.Maneuver(DRAG_TEST_SPEED, 0.0, 3000.0, 3000.0, 0.0)
    traj = tj.simulate(p, man, dt=tj.DEFAULT_DT, duration=tj.default_duration(p, man))
    d = float(traj.stopping_distance)
    return DRAG_TEST_SPEED**2 / (2.0 * float(p.vehicle.g) * d)


def _check_pair(name, value) -> tuple[float, float]:
    try:
        mean, sd = (float(x) for x in value)
    except (TypeError, ValueError):
        raise ValueError(f"priors[{name!r}] must be a pair (mean, sd) in SI units, "
                         f"got {value!r}") from None  # fmt: skip
    if not (math.isfinite(mean) and math.isfinite(sd) and sd > 0):
        raise ValueError(f"priors[{name!r}] = {(mean, sd)}: mean must be finite and sd > 0")
    return mean, sd


def resolve_priors(priors, default_priors, params, *, unknowns, known, relative,
                   impact=False) -> tuple[Prior, ...]:  # fmt: skip
    """The priors of one fit, checked, in a fixed order (defaults first).

    Args:
        priors: dict name -> (mean, sd) in SI units, or name -> None to drop a default;
            ``None`` for none.
        default_priors: whether :data:`DEFAULT_PRIORS` apply (updated by ``priors``).
        params: the caller's :class:`twqd_jax.Params` (centres of the defaults).
        unknowns: the fit's unknowns (a prior on one adds only its row).
        known: the known manoeuvre fields (a prior on one of them is refused: say it once).
        relative: relative mode: the wear level ``wear_a`` is absorbed by the intensity
            scale, so its default prior is dropped.
        impact: whether the marks end at an impact (an ``impact_speed`` prior is allowed).

    Raises:
        ValueError: naming the prior, for an unknown name, a friction-table leaf, a bad
            pair, a log-normal prior with a mean ≤ 0, a mean outside the quantity's valid
            range, or a prior on a manoeuvre field that is also given in ``known``.
    """
    priors = dict(priors or {})
    known = dict(known or {})
    out: dict[str, Prior] = {}
    if default_priors:
        for name, rule in DEFAULT_PRIORS.items():
            if (relative and name == "wear_a") or name in known:
                continue
            if rule.mean is not None:
                mean = rule.mean
            elif name == FRICTION_SCALE:
                mean = float(params.road.mu_scale)
            else:
                mean = _value_in(params, name)
            sd = rule.spread * abs(mean) if rule.kind == "lognormal" else rule.spread
            out[name] = Prior(name, mean, sd, rule.kind, "default: " + rule.source)
    if DRAG_FACTOR in priors and FRICTION_SCALE in priors:
        raise ValueError("priors: give drag_factor or mu_scale, not both (both set the "
                         "road's friction scale)")  # fmt: skip
    for name, value in priors.items():
        if value is None:
            out.pop(FRICTION_SCALE if name == DRAG_FACTOR else name, None)
            continue
        mean, sd = _check_pair(name, value)
        if name == DRAG_FACTOR:
            if mean <= 0:
                raise ValueError(f"priors['drag_factor'] mean must be > 0, got {mean}")
            f1 = model_drag_factor(params)
            out[FRICTION_SCALE] = Prior(
                FRICTION_SCALE, mean / f1 * float(params.road.mu_scale),
                sd / f1 * float(params.road.mu_scale), "lognormal",
                f"drag_factor {mean:g} ± {sd:g} measured; the model's drag factor at "
                f"mu_scale = 1 is {f1:.4f}",
            )  # fmt: skip
            continue
        if name == IMPACT_SPEED:
            if not impact:
                raise ValueError("priors['impact_speed'] needs end='impact'")
            out[name] = Prior(name, mean, sd, "normal")
            continue
        if name in FRICTION_LEAVES:
            raise ValueError(
                f"priors[{name!r}]: a leaf that defines the friction table is not fitted; "
                "carry the road's friction uncertainty as mu_scale or drag_factor"
            )
        if name in tj.MANEUVER_TABLE:
            if name in known:
                raise ValueError(f"priors[{name!r}]: {name} is also given in known=; give it "
                                 "in one place")  # fmt: skip
        elif name != FRICTION_SCALE and param_group(name) is None:
            allowed = "a parameter leaf, mu_scale, drag_factor, impact_speed or a manoeuvre field"
            raise ValueError(f"priors: unknown name {name!r} (allowed: {allowed})")
        kind = "normal" if name in NORMAL else "lognormal"
        lo, hi = valid_range(name)
        if kind == "lognormal" and mean <= 0:
            raise ValueError(f"priors[{name!r}]: a positive quantity needs mean > 0, got {mean}")
        if not (lo <= mean <= hi):
            raise ValueError(f"priors[{name!r}]: mean {mean:g} {unit_of(name)} is outside "
                             f"[{lo:g}, {hi:g}]")  # fmt: skip
        if relative and name == "wear_a":
            raise ValueError("priors['wear_a']: in relative mode the wear level is absorbed "
                             "by the intensity scale; drop this prior")  # fmt: skip
        out[name] = Prior(name, mean, sd, kind)
    order = [n for n in DEFAULT_PRIORS if n in out] + [n for n in out if n not in DEFAULT_PRIORS]
    return tuple(out[n] for n in order)


def prior_bounds(prior: Prior) -> tuple[float, float]:
    """Bounds of a nuisance unknown [SI]: mean ± 6 sd (in its coordinate) within the
    quantity's valid range."""
    lo, hi = prior.interval()
    vlo, vhi = valid_range(prior.name)
    return max(lo, vlo), min(hi, vhi)


__all__ = [
    "DEFAULT_PRIORS",
    "DRAG_FACTOR",
    "IMPACT_SPEED",
    "P_REF",
    "DefaultPrior",
    "Prior",
    "resolve_priors",
]
