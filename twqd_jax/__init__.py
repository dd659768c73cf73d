"""twqd-jax: a differentiable JAX engine for tire wear quantity and difference (TWQD).

Forward chain (docs/model.md §1): road roughness → real contact area → kinetic sliding
friction → Fiala tire forces → 9-DOF vehicle → friction power → wear a·P^b → per-wheel
wear, its differences, and the rubber deposited along each wheel's mark.

Public API::

    params = twqd_jax.default_params("dry_asphalt")
    traj = twqd_jax.simulate(params, twqd_jax.Maneuver(20.0, -1.5, 700.0, 450.0))
    diffs = twqd_jax.wear_differences(traj)

The modules behind this namespace are private (leading underscore); everything a user or
the ``inverse`` package needs is exported here.
"""

from ._distributed import arrange_cpu_devices as _arrange_cpu_devices

# one CPU device per usable core before JAX's backend starts, unless the user chose a
# count or the backend is running (docs/model.md §9.6); changes no other setting
_arrange_cpu_devices()

from ._calibrate import Calibration, Target, calibrate
from ._design import grid, latin_hypercube, random_design, stack_params, with_leaves
from ._distributed import arranged_cpu_devices, gather_sweep
from ._integrate import rk4, run_steps, steps_bucket
from ._friction import (
    MODELS,
    FrictionTable,
    build_friction_table,
    cole_cole_modulus,
    kinetic_friction,
    persson_components,
    roughness_psd,
    savkoor_friction,
    table_friction,
)
from ._lm import LMResult, LMState, lm_init, lm_step
from ._inputs import Profile, input_ramp
from ._maneuver import (
    MANEUVER_FIELDS,
    MANEUVER_TABLE,
    REFERENCE_MANEUVER,
    FieldInfo,
    Maneuver,
    check_maneuver,
)
from ._paramfile import (
    PARAM_INFO,
    check_params,
    load_case,
    load_maneuver,
    load_params,
    save_params,
)
from ._params import (
    ROADS,
    Params,
    RoadParams,
    RubberParams,
    TireParams,
    VehicleParams,
    default_params,
    static_loads,
)
from ._sensitivity import SensitivityTable, TornadoTable, sensitivity, tornado_table
from ._simulate import (
    DEFAULT_DT,
    Trajectory,
    brake_deceleration,
    brake_torque_for,
    carry_anchor,
    default_duration,
    friction_table,
    model_step,
    rk4_step,
    simulate,
    still_moving,
)
from ._summary import (
    FLAT_OUTPUTS,
    MARK_VISIBILITY,
    OUTPUT_UNITS,
    SUMMARY_FIELDS,
    ScenarioSummary,
    flat_summary,
    mark_length,
    mark_visible,
    summarize,
    summary_from_trajectory,
)
from ._sweep import sweep
from ._sweep_result import SweepResult, read_sweep_parquet
from ._tire import fiala_forces, friction_power
from ._uncertainty import Uncertainty, gauss_newton_uncertainty, student_t_quantile
from ._units import KG_TO_MG, format_quantity, parse_quantity
from ._vehicle import (
    GATE_DONE,
    VehicleState,
    apply_latch,
    derivatives,
    initial_state,
    mechanical_energy,
)
from ._wear import (
    DIFFERENCES,
    WHEEL_ALIASES,
    WHEELS,
    differences,
    wear_differences,
    wear_rate,
    wheel_index,
    wheel_name,
)

try:  # the installed distribution's version; the literal where twqd-jax is not installed
    from importlib.metadata import version as _dist_version

    __version__ = _dist_version("twqd-jax")
except Exception:  # PackageNotFoundError: run from a source tree
    __version__ = "0.1.0"

__all__ = [
    "DEFAULT_DT",
    "DIFFERENCES",
    "FLAT_OUTPUTS",
    "OUTPUT_UNITS",
    "SUMMARY_FIELDS",
    "ScenarioSummary",
    "GATE_DONE",
    "KG_TO_MG",
    "LMResult",
    "LMState",
    "MANEUVER_FIELDS",
    "MANEUVER_TABLE",
    "MARK_VISIBILITY",
    "MODELS",
    "PARAM_INFO",
    "REFERENCE_MANEUVER",
    "ROADS",
    "WHEELS",
    "WHEEL_ALIASES",
    "Calibration",
    "FieldInfo",
    "FrictionTable",
    "Maneuver",
    "Params",
    "Profile",
    "RoadParams",
    "RubberParams",
    "SensitivityTable",
    "TornadoTable",
    "SweepResult",
    "Target",
    "TireParams",
    "Trajectory",
    "Uncertainty",
    "apply_latch",
    "arranged_cpu_devices",
    "VehicleParams",
    "VehicleState",
    "brake_deceleration",
    "brake_torque_for",
    "build_friction_table",
    "calibrate",
    "carry_anchor",
    "check_maneuver",
    "check_params",
    "cole_cole_modulus",
    "default_duration",
    "default_params",
    "derivatives",
    "differences",
    "fiala_forces",
    "flat_summary",
    "format_quantity",
    "friction_power",
    "friction_table",
    "gather_sweep",
    "gauss_newton_uncertainty",
    "grid",
    "initial_state",
    "input_ramp",
    "kinetic_friction",
    "latin_hypercube",
    "lm_init",
    "lm_step",
    "load_case",
    "load_maneuver",
    "load_params",
    "mark_length",
    "mark_visible",
    "mechanical_energy",
    "model_step",
    "parse_quantity",
    "persson_components",
    "random_design",
    "read_sweep_parquet",
    "rk4",
    "rk4_step",
    "run_steps",
    "steps_bucket",
    "roughness_psd",
    "save_params",
    "savkoor_friction",
    "sensitivity",
    "simulate",
    "stack_params",
    "static_loads",
    "still_moving",
    "student_t_quantile",
    "summarize",
    "summary_from_trajectory",
    "sweep",
    "table_friction",
    "tornado_table",
    "wear_differences",
    "wear_rate",
    "wheel_index",
    "wheel_name",
    "with_leaves",
]
