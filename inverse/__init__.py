"""Reconstruction of pre-crash speed and braking from measured tire-mark intensity.

An investigator measures how dark each wheel's mark is along its length; this package
finds the manoeuvre (initial speed [m/s], brake torques [N m per wheel], optionally
steering [rad], input ramp [s] and road friction scale) whose simulated marks
(:mod:`twqd_jax`) match, with Gauss–Newton uncertainty, identifiability warnings and the
classic skid-to-stop formula alongside (docs/model.md §8)::

    import inverse, twqd_jax as tj
    obs = inverse.load_marks(inverse.EXAMPLE_MARKS)
    rec = inverse.reconstruct(obs, tj.default_params("dry_asphalt"))
    print(inverse.format_table(rec))

Modules, each importing only those above it: :mod:`~inverse._observations` (mark files,
synthetic marks, the observation operator), :mod:`~inverse._baseline` (skid formulas),
:mod:`~inverse._loss` (forward model and noise model), :mod:`~inverse._priors` (uncertain
inputs as priors), :mod:`~inverse._problem` (unknowns, bounds, data arrays, residuals),
:mod:`~inverse._diagnostics` (does the model explain the marks?), :mod:`~inverse._solver`
(multi-start Levenberg–Marquardt on :func:`twqd_jax.lm_step`, start design),
:mod:`~inverse._profile` (the profile likelihood of v0), :mod:`~inverse._result` (the
:class:`Reconstruction` and its JSON), :mod:`~inverse._report` (table, plot, the report's
record and files; :mod:`~inverse._html` renders ``report.html``),
:mod:`~inverse._reconstruct` (:func:`reconstruct`), :mod:`~inverse._case` (case files:
:func:`load_case`, :func:`reconstruct_case`). Only :mod:`twqd_jax`'s public names
are used.
"""

from importlib.resources import files as _files

from twqd_jax import Uncertainty, gauss_newton_uncertainty

from ._baseline import (
    critical_speed,
    drag_factor_speed,
    phased_speed,
    skid_formula_estimate,
    skid_to_stop_speed,
)
from ._observations import DEFAULT_DT, WHEELS, MarkObservation, load_marks, synthesize
from ._priors import DEFAULT_PRIORS, P_REF, Prior
from ._case import Case, CaseError, check_out_dir, check_readable, load_case, reconstruct_case
from ._profile import CHI2_95
from ._problem import DEFAULT_BOUNDS, DEFAULT_UNKNOWNS, ENDS, UNITS, UNKNOWN_NAMES, Problem
from ._histories import fit_histories
from ._reconstruct import reconstruct
from ._report import ASSUMPTIONS, SCHEMA_VERSION, format_budget, format_table, plot_fit, \
    report_record, write_report
from ._result import Reconstruction

EXAMPLE_MARKS = str(_files(__name__) / "data" / "example_marks.csv")
"""Path of the example mark file shipped with the package (``twqd reconstruct`` default)."""
EXAMPLE_IMPACT_MARKS = str(_files(__name__) / "data" / "example_impact_marks.csv")
"""Path of the shipped example whose marks end at an impact (``--end impact``)."""

__all__ = [
    "ASSUMPTIONS",
    "CHI2_95",
    "Case",
    "CaseError",
    "SCHEMA_VERSION",
    "check_out_dir",
    "check_readable",
    "load_case",
    "reconstruct_case",
    "report_record",
    "write_report",
    "DEFAULT_BOUNDS",
    "DEFAULT_DT",
    "DEFAULT_PRIORS",
    "ENDS",
    "P_REF",
    "Prior",
    "format_budget",
    "DEFAULT_UNKNOWNS",
    "EXAMPLE_IMPACT_MARKS",
    "EXAMPLE_MARKS",
    "UNITS",
    "UNKNOWN_NAMES",
    "WHEELS",
    "MarkObservation",
    "Problem",
    "Reconstruction",
    "Uncertainty",
    "critical_speed",
    "drag_factor_speed",
    "fit_histories",
    "format_table",
    "gauss_newton_uncertainty",
    "load_marks",
    "phased_speed",
    "plot_fit",
    "reconstruct",
    "skid_formula_estimate",
    "skid_to_stop_speed",
    "synthesize",
]
