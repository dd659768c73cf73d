"""The ``twqd`` command-line conventions: --version, the exit codes 0/1/2, one-line
errors and warnings, paths checked before any computation, rounding of written numbers."""

import subprocess
import sys
import time
import warnings

import numpy as np
import pytest

import twqd_jax
from twqd_jax.cli import _common, main
from twqd_jax.cli import simulate as simulate_cmd
from twqd_jax.cli import sweep as sweep_cmd


def test_version_prints_the_package_version_and_exits_0(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"twqd {twqd_jax.__version__}"


def test_version_from_the_installed_command():
    out = subprocess.run([sys.executable, "-m", "twqd_jax.cli", "--version"],
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert out.returncode == 0 and out.stdout.strip() == f"twqd {twqd_jax.__version__}"


def test_exit_codes_are_the_documented_ones():
    assert (_common.EXIT_OK, _common.EXIT_FAILED, _common.EXIT_USAGE) == (0, 1, 2)


def test_usage_errors_exit_2(capsys):
    assert main([]) == 2  # no command
    assert main(["frobnicate"]) == 2
    assert main(["simulate", "--no-such-option"]) == 2
    assert main(["simulate", "--dt", "abc"]) == 2
    assert "usage:" in capsys.readouterr().err


@pytest.fixture
def no_simulation(monkeypatch):
    """Any simulation or sweep called fails the test: the command must stop before."""

    def forbidden(*a, **k):
        raise AssertionError("the computation started before the input was checked")

    monkeypatch.setattr(simulate_cmd, "simulate", forbidden)
    monkeypatch.setattr(sweep_cmd, "sweep", forbidden)


@pytest.mark.parametrize("command", [["simulate"], ["sweep", "--v0", "10:20:2"]])
def test_unwritable_out_exits_2_before_computing(tmp_path, capsys, no_simulation, command):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    t0 = time.perf_counter()
    assert main([*command, "--out", str(blocker / "sub")]) == 2
    assert time.perf_counter() - t0 < 5.0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out" in err and "is a file" in err
    assert "Traceback" not in err


def test_bad_value_exits_2_before_computing(capsys, no_simulation):
    assert main(["simulate", "--v0", "0.7 g"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("twqd simulate: error: --v0") and err.count("\n") == 1
    assert main(["sweep", "--v0", "10:20:2", "--out", "x", "--units", "us", "--mu-scale", "a"]) == 2


def test_os_error_on_a_user_path_exits_2_in_one_line(tmp_path, capsys):
    missing = tmp_path / "none.toml"
    assert main(["params", "--params", str(missing)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "none.toml" in err and "Traceback" not in err
    assert main(["params", "-o", str(tmp_path / "new" / "x.toml")]) == 0  # folder made
    assert (tmp_path / "new" / "x.toml").stat().st_size > 1000


def test_os_error_exits_2_in_one_line(monkeypatch, capsys):
    def unreadable(args):
        raise PermissionError(13, "Permission denied", "/case/marks.csv")

    monkeypatch.setattr(simulate_cmd, "run", unreadable)
    assert main(["simulate"]) == 2
    assert capsys.readouterr().err == (
        "twqd simulate: error: Permission denied: '/case/marks.csv'\n"
    )


def test_failed_computation_exits_1(monkeypatch, capsys):
    def failing(args):
        raise _common.ComputationFailed("did not converge\n(after 50 iterations)")

    monkeypatch.setattr(simulate_cmd, "run", failing)
    assert main(["simulate"]) == 1
    assert capsys.readouterr().err == (
        "twqd simulate: error: did not converge (after 50 iterations)\n"
    )


def test_warnings_are_one_line_each_on_stderr(monkeypatch, capsys):
    def warns(args):
        warnings.warn("the vehicle had not stopped\nraise --duration")
        warnings.warn("second one", RuntimeWarning)
        return 0

    monkeypatch.setattr(simulate_cmd, "run", warns)
    assert main(["simulate"]) == 0
    assert capsys.readouterr().err.splitlines() == [
        "twqd simulate: warning: the vehicle had not stopped raise --duration",
        "twqd simulate: warning: second one",
    ]


def test_check_output_paths(tmp_path):
    assert _common.check_output_dir(tmp_path / "new" / "deep") == tmp_path / "new" / "deep"
    assert not (tmp_path / "new").exists()  # nothing created
    (tmp_path / "f").write_text("")
    with pytest.raises(ValueError, match="--out: .* is a file, expected a folder"):
        _common.check_output_dir(tmp_path / "f")
    with pytest.raises(ValueError, match="--output: .* is a folder, expected a file"):
        _common.check_output_file(tmp_path, "--output")
    with pytest.raises(ValueError, match="--marks: no such file"):
        _common.check_input_file(tmp_path / "marks.csv", "--marks")


def test_round_floats_to_the_computation_precision():
    noisy = np.float32(4879.2197265625)
    assert float(noisy) == 4879.2197265625
    got = _common.round_floats({"a": noisy, "b": [np.float32(0.1), 3, True], "c": "x"}, 7)
    assert got == {"a": 4879.22, "b": [0.1, 3, True], "c": "x"}
    assert _common.round_floats(float("nan"), 7) != _common.round_floats(float("nan"), 7)
    import jax

    x64 = jax.config.jax_enable_x64  # twqd runs in float32 unless jax_enable_x64
    assert _common.output_digits() == (10 if x64 else 7)
    assert _common.round_sig(1.23456789012345, 10) == 1.234567890


def test_show_in_us_units_keeps_si_beside():
    assert _common.show(20.1168, "speed", "us") == "45.00 mph (20.12 m/s)"
    assert _common.show(30.48, "length", "us", ".1f") == "100.0 ft (30.5 m)"
    assert _common.show(20.0, "speed", "si") == "20.00 m/s"


def test_reconstruct_units_us_shows_mph_ft_with_si_beside():
    """``twqd reconstruct --units us``: each reported unknown with a US unit, converted
    exactly (1 mph = 0.44704 m/s, 1 lbf ft = 1.3558179483314004 N m), SI beside it;
    dimensionless unknowns are not repeated."""
    import types

    from twqd_jax.cli.reconstruct import format_in_units

    rec = types.SimpleNamespace(
        unknowns=("v0", "brake_torque_front", "mu_scale", "impact_speed"),
        values={"v0": 22.352, "brake_torque_front": 1355.8179483314004, "mu_scale": 1.0,
                "impact_speed": 4.4704},
        ci95=[(20.1168, 24.5872), (1000.0, 1600.0), (0.9, 1.1), (0.0, 8.9408)],
    )  # fmt: skip
    text = format_in_units(rec, "us")
    lines = text.splitlines()
    assert lines[0].startswith("in us units")
    assert "50.00 mph (22.35 m/s), 95% interval [45.00, 55.00] mph" in lines[1]
    assert lines[2].startswith("brake_torque_front") and "1000.00 lbf ft (1355.82 N m)" in lines[2]
    assert "mu_scale" not in text
    assert "10.00 mph (4.47 m/s), 95% interval [0.00, 20.00] mph" in lines[3]
    assert format_in_units(rec, "si") == ""
