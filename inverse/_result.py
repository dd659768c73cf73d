"""The result of a reconstruction and its JSON record (docs/model.md §8).

The JSON record keeps SI units (deposits in kg/m), with ``null`` for infinite or
undefined numbers (an unconstrained std, say).
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np

import twqd_jax as tj

from ._observations import WHEELS, MarkObservation
from ._priors import FRICTION_SCALE, unit_of


def _num(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _clean(x):
    """JSON-safe copy: floats finite or None, tuples as lists."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return _num(x)
    return x


def _nums(a):
    return [_num(x) if np.ndim(x) == 0 else _nums(x) for x in np.asarray(a, dtype=float)]


@dataclasses.dataclass(frozen=True)
class Reconstruction:
    """Result of :func:`inverse.reconstruct`.

    Arrays over the unknowns follow the order of ``unknowns``; values are in the units of
    ``inverse.UNITS`` (v0 m/s, steering-wheel angle rad, torques N m per wheel, ramp s,
    friction scale dimensionless).

    Attributes:
        estimate: the reconstructed :class:`twqd_jax.Maneuver` (known fields as given).
        unknowns: (p,) names of the fitted unknowns.
        values: dict name → estimate, physical units, incl. ``mu_scale``.
        std: (p,) standard deviations.  ci95: (p, 2) 95% intervals.
        covariance, correlation: (p, p).
        identifiability: dict (:class:`twqd_jax.Uncertainty`), with
            ``poorly_determined`` warnings.
        loss: ½Σr² at the optimum (weighted residuals, dimensionless).
        converged: whether the best start met a convergence test.
        n_iterations: iterations of the best start.
        residuals: (m,) weighted residuals (order of ``observation``'s rows).
        predicted: (m,) fitted reading in the observation's unit (× ``intensity_scale``).
        intensity_scale: k, observation units per kg/m (1 in absolute mode).
        skid_formula_v0: classic √(2 μ g d) estimate [m/s] from the longest mark.
        skid_mu: μ used for it.  skid_distance: d [m].
        starts: list of dicts per start (``start``, ``final`` (values), ``loss``,
            ``n_iterations``, ``converged``, ``result`` (the name of its
            :class:`twqd_jax.LMResult`)).
        relative: relative mode.  observation: the :class:`MarkObservation` fitted.
        params: the parameters with the fitted friction scale.
        uncertainty: the :class:`twqd_jax.Uncertainty` of the fitted unknowns (without
            the derived ``impact_speed``).
        info: dict of diagnostics (``dt`` [s], ``duration`` [s], ``n_steps`` (the
            observation horizon in steps), ``steps_integrated`` (steps the final
            evaluation's time loop ran: it ends when the last start's vehicle has
            stopped, or at the impact), ``stopped``, ``wall_time_s``,
            ``residual_variance``, ``ar1_rho``, ``noise_model``, ``misfit`` (the verdict
            of :func:`inverse._diagnostics.misfit`: ``explained``, ``s2``, ``rho``,
            ``runs_z``, ``chi2``…), ``end``, ``impact_at`` [m], ``impact_prior``,
            ``priors`` (list of dicts), ``at_bound``, ``warnings``, ``notes``).
        budget: dict unknown → {source: share of its variance}: ``"measurement noise"``
            and ``"prior <name>"`` for each prior (shares sum to 1).
        profiles: dict input name → the recovered :class:`twqd_jax.Profile` (knot times
            [s] from the braking onset, values in the input's unit: N m per wheel, rad of
            steering wheel) when ``reconstruct(profiles=...)`` was asked for them; empty
            otherwise.
        profiles_std: dict input name → (k,) standard deviation of each knot value (the
            Laplace approximation with the smoothness prior), same units.

    Values are in SI units: ``impact_speed`` m/s, mass kg, the wear coefficient in
    kg/(s·W^b), ``unit_of`` gives each.
    """

    estimate: tj.Maneuver
    unknowns: tuple
    values: dict
    std: np.ndarray
    ci95: np.ndarray
    covariance: np.ndarray
    correlation: np.ndarray
    identifiability: dict
    loss: float
    converged: bool
    n_iterations: int
    residuals: np.ndarray
    predicted: np.ndarray
    intensity_scale: float
    skid_formula_v0: float
    skid_mu: float
    skid_distance: float
    starts: list
    relative: bool
    observation: MarkObservation
    params: object
    uncertainty: tj.Uncertainty
    info: dict
    budget: dict = dataclasses.field(default_factory=dict)
    profiles: dict = dataclasses.field(default_factory=dict)
    profiles_std: dict = dataclasses.field(default_factory=dict)

    @property
    def warnings(self) -> list:
        """Human-readable warnings: poorly determined directions, bounds, convergence,
        and whether the model explains the marks."""
        return list(self.identifiability["poorly_determined"]) + list(self.info["warnings"])

    @property
    def notes(self) -> list:
        """What the uncertainty includes and leaves out (priors, correlated residuals,
        what fixes v0 at an impact)."""
        return list(self.info.get("notes", []))

    @property
    def explained(self) -> bool:
        """Whether the residuals are consistent with the noise model (no misfit warning)."""
        return bool(self.info.get("misfit", {}).get("explained", True))

    def to_dict(self) -> dict:
        """JSON-friendly record: SI units (the unit of each unknown under ``unknowns`` and
        ``units``; deposits in kg/m, or the file's unit in relative mode), ``None`` for
        infinite or undefined numbers."""
        unknowns = {}
        for j, name in enumerate(self.unknowns):
            unknowns[name] = dict(
                value=_num(self.values[name]), std=_num(self.std[j]),
                ci95=[_num(self.ci95[j, 0]), _num(self.ci95[j, 1])], unit=unit_of(name),
                budget={k: _num(v) for k, v in self.budget.get(name, {}).items()},
            )  # fmt: skip
        v0 = float(self.estimate.v0)
        v_skid = self.skid_formula_v0
        ident = self.identifiability
        obs = self.observation
        estimate = {k: float(getattr(self.estimate, k)) for k in tj.MANEUVER_FIELDS}
        estimate[FRICTION_SCALE] = float(self.values[FRICTION_SCALE])
        out = dict(
            unknowns=unknowns,
            estimate=estimate,
            covariance=_nums(self.covariance),
            correlation=_nums(self.correlation),
            identifiability=dict(
                singular_values=_nums(ident["singular_values"]),
                condition_number=_num(ident["condition_number"]),
                poorly_determined=list(ident["poorly_determined"]),
                directions=[
                    dict(
                        singular_value=_num(d["singular_value"]),
                        relative_std=_num(d["relative_std"]),
                        vector=_nums(d["vector"]), names=list(d["names"]), poor=bool(d["poor"]),
                    )  # fmt: skip
                    for d in ident["directions"]
                ],
            ),
            skid_formula=dict(
                v0=_num(v_skid), mu=_num(self.skid_mu), distance_m=_num(self.skid_distance),
                difference_m_s=_num(v0 - v_skid),
                difference_rel=_num((v0 - v_skid) / v_skid) if v_skid > 0 else None,
            ),  # fmt: skip
            loss=_num(self.loss),
            converged=bool(self.converged),
            n_iterations=int(self.n_iterations),
            relative=bool(self.relative),
            intensity_scale=_num(self.intensity_scale),
            warnings=self.warnings,
            notes=self.notes,
            explained=self.explained,
            starts=self.starts,
            info=_clean({k: v for k, v in self.info.items() if k not in ("warnings", "notes")}),
            observation=dict(
                source=obs.source, n=obs.n, wheels=list(obs.wheels),
                wheel=[WHEELS[w] for w in obs.wheel], s=_nums(obs.s), deposit=_nums(obs.deposit),
                sigma=None if obs.sigma is None else _nums(obs.sigma),
                predicted=_nums(self.predicted), residuals=_nums(self.residuals),
            ),  # fmt: skip
            units=dict({n: unit_of(n) for n in self.unknowns},
                       deposit="kg/m (or the file's unit in relative mode)"),
        )
        if self.profiles:  # (only a history fit has them: other records are unchanged)
            out["profiles"] = {
                n: dict(times=_nums(p.times), values=_nums(p.values),
                        std=_nums(self.profiles_std.get(n, np.full(np.shape(p.values), np.nan))),
                        unit=unit_of(n), times_unit="s")
                for n, p in self.profiles.items()
            }  # fmt: skip
        return out

    def to_json(self, path) -> None:
        """Write :meth:`to_dict` as JSON to ``path`` (``inf``/``nan`` written as null)."""
        with open(path, "w") as fh:
            json.dump(self.to_dict(), fh, indent=2, allow_nan=False)
            fh.write("\n")


__all__ = ["Reconstruction"]
