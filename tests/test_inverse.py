"""Tests of the inverse package: mark files, the misfit, reconstruction, uncertainty, CLI,
and its module structure (a DAG on twqd_jax's public API).

Every reconstruction in this file uses the same unknowns, step, horizon and padded size,
so the solver is compiled once (module-scoped fixtures); the 20-random-case and the
40-replicate coverage checks are in test_inverse_slow.py (``-m slow``).
"""

import ast
import json
from pathlib import Path

import jax
import numpy as np
import pytest

import inverse
import twqd_jax as tj
from inverse._solver import evaluate, start_design
from twqd_jax import gauss_newton_uncertainty, student_t_quantile
from twqd_jax.cli import main

INVERSE_DIR = Path(inverse.__file__).parent

# The paper's speed-sweep case at 15 m/s (docs/model.md §8): -1.5 rad, 700/450 N m per wheel.
PAPER_15 = tj.Maneuver(15.0, -1.5, 700.0, 450.0)
KNOWN = dict(steering_wheel_angle=-1.5)
S = np.arange(0.0, 28.0, 0.5)  # readings every 0.5 m to 4 m past the ~24 m marks
PAD = 256  # every file below is padded to this many rows: one compiled solver
# These fits check the optimiser, the operator and the uncertainty algebra on marks the model
# made itself, so the model parameters are taken as exact (no priors). What a fit is worth
# on marks the model did not make is tested in test_forensic.py.
EXACT = dict(default_priors=False)  # the fitted model's own marks, its parameters exact
# a fit on them checks the optimiser's exactness and the Laplace machinery (the profile
# likelihood of v0 is checked on marks the model did not make: tests/test_forensic.py)
FIT = dict(EXACT, profile=False)


@pytest.fixture(scope="module")
def params():
    return tj.default_params("dry_asphalt")


@pytest.fixture(scope="module")
def clean(params):
    return inverse.synthesize(params, PAPER_15, S)


@pytest.fixture(scope="module")
def clean_fit(clean, params):
    return inverse.reconstruct(clean, params, known=KNOWN, pad_to=PAD, **FIT)


# ---------------------------------------------------------------------------------------
# accuracy 1, 3, 4, 5
# ---------------------------------------------------------------------------------------
def test_noise_free_recovery_paper_case(clean_fit, clean):
    """Accuracy 1 (one paper case; 20 random manoeuvres in the slow file). The acceptance
    tolerances are v0 0.5%, torques 3%; on exact data the fit is exact to the optimiser's
    tolerance, so the real margin is orders of magnitude."""
    rec = clean_fit
    assert rec.converged
    assert rec.values["v0"] == pytest.approx(15.0, rel=5e-3)
    assert rec.values["brake_torque_front"] == pytest.approx(700.0, rel=3e-2)
    assert rec.values["brake_torque_rear"] == pytest.approx(450.0, rel=3e-2)
    truth = np.array([15.0, 700.0, 450.0])
    for st in rec.starts:  # the starts do not include the truth (≥ 2% away in some unknown)
        start = np.array([st["start"][n] for n in rec.unknowns])
        assert np.max(np.abs(start - truth) / truth) > 0.02
    assert float(rec.estimate.steering_wheel_angle) == -1.5  # known value kept
    assert rec.residuals.shape == (clean.n,)
    assert rec.identifiability["poorly_determined"] == []
    # the time loop ends at the stop (~2 s for these ~24 m marks), not at the horizon, and
    # within a few tenths of a second of the fitted stop (the latch decay)
    steps, dt = rec.info["steps_integrated"], rec.info["dt"]
    assert steps < rec.info["n_steps"]
    stop = tj.simulate(rec.params, rec.estimate, dt=dt).stop_time
    assert float(stop) < steps * dt < float(stop) + 1.0


def test_relative_mode_recovers_v0(clean, params):
    """Accuracy 3: intensity in an arbitrary unit (×1e9, offset-free); v0 within 1%
    (the acceptance tolerance) and the eliminated scale is recovered."""
    obs = inverse.MarkObservation(clean.wheel, clean.s, clean.deposit * 1e9, None, "relative")
    rec = inverse.reconstruct(obs, params, known=KNOWN, relative=True, pad_to=PAD, **FIT)
    assert rec.values["v0"] == pytest.approx(15.0, rel=1e-2)
    assert rec.intensity_scale == pytest.approx(1e9, rel=1e-2)
    assert rec.info["dof"] == obs.n - 3 - 1


def test_single_rear_mark_flags_torques(params):
    """Accuracy 4: only the RL mark, 5% noise. The front torque is then seen only through
    the deceleration and trades off with v0: the result must say so (and the intervals
    must cover the truth rather than be tight and wrong)."""
    obs = inverse.synthesize(params, PAPER_15, {"RL": S}, noise=0.05, key=jax.random.PRNGKey(3))
    rec = inverse.reconstruct(obs, params, known=KNOWN, pad_to=PAD, **FIT)
    poor = rec.identifiability["poorly_determined"]
    assert any("brake_torque" in p for p in poor), poor
    assert any("brake_torque" in w for w in rec.warnings)
    full = inverse.reconstruct(
        inverse.synthesize(params, PAPER_15, S, noise=0.05, key=jax.random.PRNGKey(3)),
        params, known=KNOWN, pad_to=PAD, **FIT,
    )  # fmt: skip
    j = rec.unknowns.index("brake_torque_front")
    assert rec.std[j] > 5 * full.std[j]  # much wider than with all four marks
    lo, hi = rec.ci95[j]
    assert lo < 700.0 < hi


def test_loss_gradient_matches_finite_differences(clean, params):
    """Accuracy 5: the gradient Jᵀr that the optimiser uses (forward-mode Jacobian, same
    compiled code) against central differences of its loss, at a point away from the
    optimum. Steps h = 1e-4 relative: truncation O(h²) and rounding O(ε/h) errors are below
    1e-6 relative. The loss is only piecewise smooth, though: each reading's cell mean
    interpolates the cumulative deposit linearly between time samples ~3 cm apart, so its
    slope jumps where a sample crosses a cell edge, and a central difference over ±h sees
    a blend of neighbouring slopes (measured up to 1.3e-4 relative). Tolerance 1e-3."""
    prob = inverse.Problem(clean, params, known=KNOWN, pad_to=PAD, **EXACT)
    x = np.array([15.6, 760.0, 420.0])
    h = 1e-4 * x
    pts = [x]
    for j in range(3):
        e = np.zeros(3)
        e[j] = h[j]
        pts += [x + e, x - e]
    pts.append(x)  # 8 points: the solver's compiled batch size
    phi, grad = evaluate(prob, np.array(pts))
    fd = np.array([(phi[1 + 2 * j] - phi[2 + 2 * j]) / (2 * h[j]) for j in range(3)])
    np.testing.assert_allclose(grad[0], fd, rtol=1e-3)
    assert phi[0] == pytest.approx(float(prob.loss(x)), rel=1e-10)


def test_problem_refuses_theta_of_the_wrong_length(clean, params):
    # with the default priors the unknowns include the nuisances (mu_scale, m, ...): a
    # theta of the caller's three values alone used to be read past its end under jit
    # (JAX clamps the index) and evaluated nonsense (mu_scale = the last torque) silently
    prob = inverse.Problem(clean, params, known=KNOWN, pad_to=PAD)
    assert len(prob.names) > 3
    with pytest.raises(ValueError, match=r"theta must hold one value per unknown, \d+ in the "
                                         r"order v0, brake_torque_front"):
        prob.residuals(np.array([15.6, 760.0, 420.0]))


# ---------------------------------------------------------------------------------------
# 6: every refusal of load_marks
# ---------------------------------------------------------------------------------------
def _write(tmp_path, text, name="m.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


GOOD = "wheel,s,deposit\nFL,0,1e-9\nFL,0.5,2e-9\nRR,0,1e-9\n"


@pytest.mark.parametrize(
    "text, line, reason",
    [
        ("", None, "empty file"),
        ("# only a comment\n\n", None, "empty file"),
        ("wheel,s,deposit\n", None, "empty file"),
        ("wheel,deposit\nFL,1e-9\n", "line 1", "missing column 's'"),
        ("wheel,s\nFL,0\n", "line 1", "missing column 'deposit'"),
        ("s,deposit\n0,1e-9\n", "line 1", "missing column 'wheel'"),
        ("wheel,s,deposit,colour\nFL,0,1e-9,red\n", "line 1", "unknown column"),
        ("wheel,s,deposit\nFL,0,1e-9\nXX,0.5,1e-9\n", "line 3", "unknown wheel"),
        ("wheel,s,deposit\nFL,0,nan\n", "line 2", "deposit is NaN"),
        ("wheel,s,deposit\nFL,nan,1e-9\n", "line 2", "s is NaN"),
        ("wheel,s,deposit,sigma\nFL,0,1e-9,NaN\n", "line 2", "sigma is NaN"),
        ("wheel,s,deposit\nFL,0,1e-9\nFL,-0.5,1e-9\n", "line 3", "negative s"),
        ("wheel,s,deposit\nFL,0,1e-9\nFL,1,1e-9\nFL,0.5,1e-9\n", "line 4", "does not increase"),
        ("wheel,s,deposit\nFL,0,1e-9\nFL,0,1e-9\n", "line 3", "does not increase"),
        ("wheel,s,deposit\nFL,0,-1e-9\n", "line 2", "negative deposit"),
        ("wheel,s,deposit,sigma\nFL,0,1e-9,-1e-10\n", "line 2", "negative sigma"),
        ("wheel,s,deposit,sigma\nFL,0,1e-9,0\n", "line 2", "sigma = 0"),
        ("wheel,s,deposit\nFL,zero,1e-9\n", "line 2", "not a number"),
        ("wheel,s,deposit\nFL,0\n", "line 2", "expected 3 fields"),
        ("wheel,s,deposit\nFL,inf,1e-9\n", "line 2", "infinite"),
    ],
)
def test_load_marks_refusals(tmp_path, text, line, reason):
    with pytest.raises(ValueError) as exc:
        inverse.load_marks(_write(tmp_path, text))
    msg = str(exc.value)
    assert reason in msg
    if line:
        assert line in msg


def test_load_marks_reads_and_round_trips(tmp_path, clean):
    obs = inverse.load_marks(_write(tmp_path, "# c\n" + GOOD.replace("RR,0", "rr,0")))
    assert obs.n == 3 and obs.wheels == ("FL", "RR") and obs.sigma is None
    p = tmp_path / "rt.csv"
    noisy = inverse.MarkObservation(clean.wheel, clean.s, clean.deposit, clean.deposit + 1e-12)
    noisy.to_csv(p)
    back = inverse.load_marks(p)
    np.testing.assert_array_equal(back.s, noisy.s)
    np.testing.assert_array_equal(back.deposit, noisy.deposit)
    np.testing.assert_array_equal(back.sigma, noisy.sigma)
    np.testing.assert_array_equal(back.wheel, noisy.wheel)


def test_example_file_loads():
    obs = inverse.load_marks(inverse.EXAMPLE_MARKS)
    assert obs.wheels == ("FL", "FR", "RL", "RR")
    assert np.any(obs.deposit == 0)  # readings past the end of the marks are part of it


# ---------------------------------------------------------------------------------------
# synthesize, the observation operator, argument checks
# ---------------------------------------------------------------------------------------
def test_synthesize_matches_simulation_and_noise(params, clean):
    traj = tj.simulate(params, PAPER_15, dt=inverse.DEFAULT_DT)
    path = np.asarray(traj.path_length)[:, 2]
    point = np.interp(S, path, np.asarray(traj.deposit)[:, 2])
    cell = clean.for_wheel("RL")[1]
    inside = (S > 5.0) & (S < path[-1] - 1.0)  # away from the onset transient and the end
    # a cell mean equals the point value up to the curvature over 0.5 m (< 1%)
    np.testing.assert_allclose(cell[inside], point[inside], rtol=1e-2)
    assert np.all(cell[S > path[-1] + 0.5] == 0)
    a = inverse.synthesize(params, PAPER_15, S, noise=0.05, key=jax.random.PRNGKey(1))
    b = inverse.synthesize(params, PAPER_15, S, noise=0.05, key=jax.random.PRNGKey(1))
    np.testing.assert_array_equal(a.deposit, b.deposit)
    ratio = a.deposit[clean.deposit > 0] / clean.deposit[clean.deposit > 0]
    assert 0.03 < np.std(ratio) < 0.07


def test_reconstruct_argument_checks(clean, params):
    with pytest.raises(ValueError, match="unknowns"):
        inverse.reconstruct(clean, params, unknowns=("speed",))
    with pytest.raises(ValueError, match="bounds"):
        inverse.reconstruct(clean, params, bounds={"v0": (0.0, 50.0)})
    with pytest.raises(ValueError, match="known"):
        inverse.reconstruct(clean, params, known={"v0": 10.0})
    with pytest.raises(ValueError, match="n_starts"):
        inverse.reconstruct(clean, params, n_starts=0)
    with pytest.raises(ValueError, match="neither an unknown nor given"):
        inverse.reconstruct(clean, params, unknowns=("v0",))


# ---------------------------------------------------------------------------------------
# uncertainty core and classic formulas
# ---------------------------------------------------------------------------------------
def test_gauss_newton_matches_linear_regression():
    """For a linear model the Gauss–Newton covariance is the exact OLS covariance."""
    rng = np.random.default_rng(0)
    X = rng.normal(size=(200, 3))
    beta = np.array([1.0, -2.0, 0.5])
    y = X @ beta + 0.1 * rng.normal(size=200)
    est, *_ = np.linalg.lstsq(X, y, rcond=None)
    r = X @ est - y
    u = gauss_newton_uncertainty(X, r, ["a", "b", "c"], est)
    s2 = r @ r / 197
    np.testing.assert_allclose(u.covariance, s2 * np.linalg.inv(X.T @ X), rtol=1e-10)
    q = student_t_quantile(0.975, 197)
    assert q == pytest.approx(1.9720790337, rel=1e-6)  # scipy.stats.t.ppf(0.975, 197)
    np.testing.assert_allclose(u.ci95[:, 1] - u.ci95[:, 0], 2 * q * u.std)
    np.testing.assert_allclose(np.diag(u.correlation), 1.0)
    assert u.identifiability["poorly_determined"] == []
    json.dumps(gauss_newton_uncertainty(X, r, "abc", est).to_dict())


def test_identifiability_names_trade_offs():
    J = np.array([[1.0, 2.0, 0.0], [2.0, 4.0 + 1e-7, 1.0], [3.0, 6.0, -1.0], [0.0, 0.0, 1.0]])
    u = gauss_newton_uncertainty(J, np.full(4, 0.01), ["v0", "brake_torque_front", "x"],
                                 [1.0, 1.0, 1.0], residual_variance=1.0)  # fmt: skip
    assert "v0 and brake_torque_front trade off" in u.identifiability["poorly_determined"]
    J[:, 2] = 0.0  # an unknown without effect: infinite std, named alone
    u = gauss_newton_uncertainty(J, np.full(4, 0.01), ["a", "b", "c"], [1.0, 1.0, 1.0])
    assert np.isinf(u.std[2])
    assert "c is poorly determined" in u.identifiability["poorly_determined"]
    with pytest.raises(ValueError, match="residuals"):
        gauss_newton_uncertainty(J, np.zeros(3), ["a", "b", "c"], [1.0, 1.0, 1.0])


def test_skid_formulas():
    assert inverse.skid_to_stop_speed(30.0, 0.7) == pytest.approx((2 * 0.7 * 9.81 * 30) ** 0.5)
    assert inverse.drag_factor_speed(30.0, 0.7, 0.5) == pytest.approx((9.81 * 30 * 0.7) ** 0.5)
    v = inverse.phased_speed(5.0, [(0.7, 10.0), (0.3, 20.0)])
    assert v == pytest.approx((25 + 2 * 9.81 * (7.0 + 6.0)) ** 0.5)
    # chord 40 m, middle ordinate 2 m: R = 1600/16 + 1 = 101 m
    assert inverse.critical_speed(40.0, 2.0, 0.8) == pytest.approx((0.8 * 9.81 * 101) ** 0.5)
    with pytest.raises(ValueError, match="mu"):
        inverse.skid_to_stop_speed(30.0, -0.7)
    with pytest.raises(ValueError, match="efficiency"):
        inverse.drag_factor_speed(30.0, 0.7, 1.5)


def test_skid_baseline_reported(clean_fit):
    rec = clean_fit
    d = rec.observation.mark_lengths()
    assert rec.skid_distance == max(d.values())
    assert rec.skid_formula_v0 == pytest.approx(
        inverse.skid_to_stop_speed(rec.skid_distance, rec.skid_mu, g=9.81)
    )
    # partial braking decelerates less than μg: the skid formula overestimates v0 here
    assert rec.skid_formula_v0 > rec.values["v0"]


# ---------------------------------------------------------------------------------------
# command line (in-process)
# ---------------------------------------------------------------------------------------
def test_cli_reconstruct_end_to_end(tmp_path, clean, capsys):
    marks = tmp_path / "marks.csv"
    clean.to_csv(marks)
    out = tmp_path / "out"
    code = main(["reconstruct", str(marks), "--known", "steering_wheel_angle=-1.5",
                 "--out", str(out), "--no-cache", "--no-default-priors", "--no-profile"])  # fmt: skip
    assert code == 0
    captured = capsys.readouterr()
    assert "brake_torque_front" in captured.out and "skid-formula baseline" in captured.out
    assert "model parameters taken as exact" in captured.out
    assert "start 1" in captured.err  # progress
    rec = json.loads((out / "reconstruction.json").read_text())
    assert rec["unknowns"]["v0"]["value"] == pytest.approx(15.0, rel=5e-3)
    assert rec["skid_formula"]["v0"] > 0
    assert (out / "fit.png").stat().st_size > 10_000


def test_cli_refuses_bad_file(tmp_path, capsys):
    bad = _write(tmp_path, "wheel,s,deposit\nFL,0,-1\n")
    assert main(["reconstruct", str(bad), "--out", str(tmp_path / "o"), "--no-cache"]) == 2
    assert "negative deposit" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------
# structure: one source for bounds, units, wheels, visibility, torque; no cycles
# ---------------------------------------------------------------------------------------
def _module_imports(path):
    """(inverse modules imported, private twqd_jax names used) by one source file, from
    every import statement (also those inside functions) and every ``tj._x`` access."""
    tree = ast.parse(path.read_text(), filename=str(path))
    inner, private = set(), set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            names = [a.name for a in node.names]
            if node.level == 1 or mod == "inverse" or mod.startswith("inverse."):
                base = mod.split(".")[-1] if mod and mod != "inverse" else None
                inner.update([base] if base else names)
            if mod.startswith("twqd_jax._") or (mod == "twqd_jax" and any(
                    n.startswith("_") for n in names)):  # fmt: skip
                private.add(f"from {mod} import {', '.join(names)}")
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("inverse."):
                    inner.add(a.name.split(".")[1])
                if a.name.startswith("twqd_jax._"):
                    private.add(f"import {a.name}")
        elif isinstance(node, ast.Attribute) and node.attr.startswith("_"):
            if isinstance(node.value, ast.Name) and node.value.id in ("tj", "twqd_jax"):
                private.add(f"{node.value.id}.{node.attr}")
    return inner, private


def test_inverse_import_graph_is_a_dag_on_public_twqd_jax():
    """The inverse modules import each other without a cycle (lazy imports inside
    functions count too) and use only twqd_jax's public names."""
    files = {p.stem: p for p in INVERSE_DIR.glob("*.py")}
    graph, private = {}, {}
    for name, path in files.items():
        inner, priv = _module_imports(path)
        graph[name] = sorted(m for m in inner if m in files and m != name)
        if priv:
            private[path.name] = sorted(priv)
    state = {}

    def visit(node, trail):
        state[node] = "open"
        for nxt in graph[node]:
            if state.get(nxt) == "open":
                raise AssertionError("import cycle: " + " -> ".join(trail + [node, nxt]))
            if nxt not in state:
                visit(nxt, trail + [node])
        state[node] = "done"

    for name in sorted(graph):
        if name not in state:
            visit(name, [])
    assert {"_observations", "_problem", "_solver", "_result"} <= set(graph)
    assert "_solver" not in graph["_problem"] and "_result" not in graph["_solver"]
    assert private == {}, f"private twqd_jax imports in inverse/: {private}"


def test_bounds_units_wheels_from_the_engine():
    for name, info in tj.MANEUVER_TABLE.items():
        assert inverse.DEFAULT_BOUNDS[name] == (info.fit_lo, info.fit_hi)
        assert inverse.UNITS[name] == info.unit
    assert inverse.DEFAULT_BOUNDS["mu_scale"] == (0.3, 2.0) and inverse.UNITS["mu_scale"] == "-"
    assert inverse.UNKNOWN_NAMES == tj.MANEUVER_FIELDS + ("mu_scale",)
    assert set(inverse.DEFAULT_UNKNOWNS) <= set(inverse.UNKNOWN_NAMES)
    assert inverse.WHEELS is tj.WHEELS


def test_mark_lengths_follow_the_engine_visibility_rule():
    """A reading counts as visible exactly where twqd_jax.mark_visible says so (above
    MARK_VISIBILITY of the file's peak); the mark ends midway to the next reading."""
    peak = 1e-6
    k = tj.MARK_VISIBILITY
    dep = np.array([peak, 0.5 * peak, (k + 1e-6) * peak, (k - 1e-6) * peak, 0.0])
    s = np.arange(5.0)
    obs = inverse.MarkObservation(np.zeros(5, int), s, dep)
    assert np.array_equal(tj.mark_visible(dep, peak), [True, True, True, False, False])
    assert obs.mark_lengths() == {"FL": 2.5}
    assert obs.mark_lengths(fraction=0.6) == {"FL": 0.5}


def test_start_design_latin_hypercube_and_stopping_torque(params):
    """The starts come from twqd_jax.latin_hypercube (strata 20–80%); each start's total
    torque is brake_torque_for(v0²/(2d)) = m·R_e·v0²/(4d) times a factor in [0.8, 1.25]."""
    names = inverse.DEFAULT_UNKNOWNS
    bounds = np.array([inverse.DEFAULT_BOUNDS[n] for n in names])
    veh = params.vehicle
    d, v_skid = 24.0, 18.0
    starts = start_design(names, bounds, v_skid, 8, 3, mark_length=d, vehicle=veh)
    u = tj.latin_hypercube(np.random.default_rng(3), 8, 5, jitter=(0.2, 0.8))
    np.testing.assert_allclose(starts[:, 0], (0.6 + 0.45 * u[:, 0]) * v_skid, rtol=1e-14)
    m, R_e = float(veh.m), float(veh.R_e)
    v0 = starts[:, 0]
    stop_torque = m * R_e * v0**2 / (4.0 * d)
    np.testing.assert_allclose(np.asarray(tj.brake_torque_for(veh, v0**2 / (2 * d))),
                               stop_torque, rtol=1e-14)  # fmt: skip
    np.testing.assert_allclose((starts[:, 1] + starts[:, 2]) / stop_torque,
                               0.8 + 0.45 * u[:, 4], rtol=1e-12)  # fmt: skip
    beta = starts[:, 2] / starts[:, 1]
    np.testing.assert_allclose(beta, 0.35 + 0.55 * u[:, 1], rtol=1e-12)


def test_result_record_and_solver_codes(clean_fit, tmp_path):
    """The JSON record of a fit (no lazy import behind it), and every start's solver
    result named by twqd_jax.LMResult."""
    rec = clean_fit
    d = rec.to_dict()
    assert d["unknowns"]["v0"]["unit"] == "m/s" and d["units"]["brake_torque_rear"] == "N m"
    assert set(d["estimate"]) == set(tj.MANEUVER_FIELDS) | {"mu_scale"}
    rec.to_json(tmp_path / "r.json")
    assert json.loads((tmp_path / "r.json").read_text())["n_iterations"] == rec.n_iterations
    names = {r.name.lower() for r in tj.LMResult}
    for st in rec.starts:
        assert st["result"] in names
        assert st["converged"] == tj.LMResult[st["result"].upper()].converged
    assert rec.starts[rec.info["best_start"]]["converged"]
