"""Case files (inverse.load_case): every refusal names the file, the key and its line;
the shipped examples and the template load; `twqd case init` writes a usable template.

No reconstruction runs here (the report and the exit codes: tests/test_report.py).
"""

import argparse
import shutil
from pathlib import Path

import pytest

import inverse
from inverse._case import TEMPLATE, key_line, parse_mean_sd
from twqd_jax.cli import case as case_cli

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"

GOOD = """\
title = "test case"
marks = "marks.csv"
out = "rep"

[vehicle]
m = "1480 kg"

[road]
base = "dry_asphalt"

[fit]
unknowns = ["v0", "brake_torque_front", "brake_torque_rear"]
starts = 2

[known]
steering_wheel_angle = "0 deg"

[priors]
drag_factor = "0.72 ± 0.04"
m = "1480 kg ± 40 kg"
wear_b = "none"

[end]
at = "rest"
"""


@pytest.fixture
def folder(tmp_path):
    shutil.copy(inverse.EXAMPLE_MARKS, tmp_path / "marks.csv")
    return tmp_path


def _write(folder, text, name="case.toml"):
    path = folder / name
    path.write_text(text)
    return path


def _line_of(text, needle):
    return next(i for i, ln in enumerate(text.splitlines(), 1) if needle in ln)


def _refused(folder, text, key, needle, *, found=None):
    """load_case refuses ``text``: one problem, at ``key``, on the line holding
    ``needle``, the message naming the file, the line and ``found``."""
    path = _write(folder, text)
    with pytest.raises(inverse.CaseError) as err:
        inverse.load_case(path)
    exc = err.value
    assert isinstance(exc, ValueError)
    keys = [k for k, _, _ in exc.problems]
    assert key in keys, exc.problems
    _, line, msg = exc.problems[keys.index(key)]
    assert line == _line_of(text, needle), (line, msg)
    assert key in msg
    assert f"{path}, line {line}: " in str(exc)
    if found is not None:
        assert found in msg
    return msg


def test_good_case_loads_in_si(folder):
    case = inverse.load_case(_write(folder, GOOD))
    assert case.title == "test case" and case.marks_path == folder / "marks.csv"
    assert case.out == folder / "rep" and case.out.is_dir()  # created, writable
    assert float(case.params.vehicle.m) == 1480.0
    assert case.priors["m"] == (1480.0, 40.0)
    assert case.priors["drag_factor"] == pytest.approx((0.72, 0.04))
    assert case.priors["wear_b"] is None and case.drag_factor == pytest.approx((0.72, 0.04))
    kw = case.reconstruct_kwargs()
    assert kw["n_starts"] == 2 and kw["known"] == {"steering_wheel_angle": 0.0}
    assert kw["end"] == "rest" and "impact_at" not in kw
    assert [r for r, _ in case.inputs()] == ["case", "marks"]


def test_missing_marks_key(folder):
    text = GOOD.replace('marks = "marks.csv"\n', "")
    path = _write(folder, text)
    with pytest.raises(inverse.CaseError) as err:
        inverse.load_case(path)
    (key, line, msg), = err.value.problems
    assert key == "marks" and "missing" in msg and "required" in msg
    assert str(path) in str(err.value)


@pytest.mark.parametrize("text, key, needle, found", [
    (GOOD.replace('title = "test case"', 'titel = "x"'), "titel", "titel", "allowed"),
    (GOOD.replace('m = "1480 kg"\n', 'mass = "1480 kg"\n', 1), "vehicle.mass", "mass =",
     "unknown key"),
    (GOOD.replace("starts = 2", "starts = 2\niterations = 5"), "fit.iterations", "iterations",
     "allowed"),
    (GOOD.replace('at = "rest"', 'at = "rest"\nspeed = 3'), "end.speed", "speed = 3", "allowed"),
])  # fmt: skip
def test_unknown_key(folder, text, key, needle, found):
    _refused(folder, text, key, needle, found=found)


def test_bad_unit(folder):
    text = GOOD.replace('m = "1480 kg ± 40 kg"', 'm = "1480 kq ± 40 kg"')
    msg = _refused(folder, text, "priors.m", "1480 kq", found="'kq'")
    assert "use one of kg" in msg  # what is allowed
    text = GOOD.replace('m = "1480 kg"\n', 'm = "1.48 m"\n', 1)
    _refused(folder, text, "vehicle.m", '"1.48 m"', found="length")


def test_prior_unit_on_one_side_only(folder):
    text = GOOD.replace('m = "1480 kg ± 40 kg"', 'm = "1480 ± 40 kg"')
    _refused(folder, text, "priors.m", "1480 ± 40", found="both sides")


@pytest.mark.parametrize("old, new, key, found", [
    ('m = "1480 kg"\n', 'm = "-5 kg"\n', "vehicle.m", "-5 kg"),
    ("starts = 2", "starts = 0", "fit.starts", "1..64"),
    ('steering_wheel_angle = "0 deg"', 'steering_wheel_angle = "900 deg"',
     "known.steering_wheel_angle", "outside the allowed range"),
    ('m = "1480 kg ± 40 kg"', 'm = "1480 kg ± 0 kg"', "priors.m", "> 0"),
    ('drag_factor = "0.72 ± 0.04"', 'drag_factor = "7.2 ± 0.04"', "priors.drag_factor",
     "(0, 2]"),
    ('m = "1480 kg ± 40 kg"', 'm = "90000 kg ± 40 kg"', "priors.m", "outside the allowed range"),
])  # fmt: skip
def test_bad_value_range(folder, old, new, key, found):
    text = GOOD.replace(old, new, 1)
    _refused(folder, text, key, new.strip(), found=found)


def test_bad_choice_and_type(folder):
    _refused(folder, GOOD.replace('at = "rest"', 'at = "crash"'), "end.at", "crash",
             found="'impact'")  # fmt: skip
    _refused(folder, GOOD.replace('base = "dry_asphalt"', 'base = "ice"'), "road.base", "ice",
             found="wet_asphalt")  # fmt: skip
    _refused(folder, GOOD.replace("starts = 2", 'starts = "two"'), "fit.starts", "two",
             found="integer")  # fmt: skip
    _refused(folder, GOOD.replace('"v0", "brake', '"speed", "brake'), "fit.unknowns",
             "unknowns =", found="'speed'")  # fmt: skip


def test_impact_keys_need_an_impact(folder):
    text = GOOD.replace('at = "rest"', 'at = "rest"\nimpact_speed = "40 km/h ± 7 km/h"')
    _refused(folder, text, "end.impact_speed", "impact_speed", found="at = 'impact'")


def test_missing_mark_file(folder):
    (folder / "marks.csv").unlink()
    msg = _refused(folder, GOOD, "marks", "marks =", found="no such file")
    assert str(folder / "marks.csv") in msg


def test_bad_mark_file_passes_on_its_own_line(folder):
    (folder / "marks.csv").write_text("wheel,s,deposit\nFL,0,-1\n")
    msg = _refused(folder, GOOD, "marks", "marks =")
    assert "negative deposit" in msg and "line 2" in msg  # the mark file's own line


def test_missing_vehicle_file(folder):
    text = GOOD.replace("[vehicle]\n", '[vehicle]\nfile = "nope.toml"\n')
    _refused(folder, text, "vehicle.file", "nope.toml", found="no such file")


def test_unwritable_out_folder(folder):
    (folder / "blocker").write_text("a file, not a folder")
    text = GOOD.replace('out = "rep"', 'out = "blocker/rep"')
    _refused(folder, text, "out", "blocker/rep", found="cannot write")


def test_bad_toml_syntax_keeps_tomllib_line(folder):
    text = GOOD.replace('starts = 2', 'starts = = 2')
    path = _write(folder, text)
    with pytest.raises(inverse.CaseError) as err:
        inverse.load_case(path)
    (_, line, msg), = err.value.problems
    assert line == _line_of(text, "starts = = 2") and "not valid TOML" in msg
    assert f"line {line}" in str(err.value) and str(path) in str(err.value)


def test_every_problem_reported_at_once(folder):
    text = GOOD.replace('titel', 'x').replace("starts = 2", "starts = 99").replace(
        'at = "rest"', 'at = "crash"')
    path = _write(folder, text)
    with pytest.raises(inverse.CaseError) as err:
        inverse.load_case(path)
    assert {"fit.starts", "end.at"} <= {k for k, _, _ in err.value.problems}


def test_key_line_scan():
    text = 'm = 1\n[vehicle]\nm = "1 kg"\n\n[priors]\n"m" = "1 kg ± 1 kg"\n[end]\n'
    assert key_line(text, "m") == 1
    assert key_line(text, "vehicle.m") == 3
    assert key_line(text, "priors.m") == 6
    assert key_line(text, "end") == 7 and key_line(text, "end.at") == 7  # the table's header
    assert key_line(text, "fit.starts") is None


def test_mean_sd_forms():
    assert parse_mean_sd("1480 kg ± 40 kg", "mass", "m") == (1480.0, 40.0)
    assert parse_mean_sd("0.72 +- 0.04", "dimensionless", "f") == (0.72, 0.04)
    assert parse_mean_sd("72 km/h +/- 18 km/h", "speed", "v") == pytest.approx((20.0, 5.0))
    for bad in ("1480 kg", "± 3", "1 kg ± -1 kg"):
        with pytest.raises(ValueError):
            parse_mean_sd(bad, "mass", "m")


@pytest.mark.parametrize("name", ["rest_case.toml", "impact_case.toml"])
def test_shipped_examples_load(name, tmp_path):
    case = inverse.load_case(EXAMPLES / name, check_out=False)
    assert case.marks_path.resolve() == Path(
        inverse.EXAMPLE_MARKS if name.startswith("rest") else inverse.EXAMPLE_IMPACT_MARKS
    ).resolve()
    assert case.end == ("rest" if name.startswith("rest") else "impact")
    if case.end == "impact":
        assert case.impact_speed == pytest.approx((40 / 3.6, 7 / 3.6))


def test_case_init_writes_a_template_that_loads(tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="twqd")
    case_cli.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["case", "init", str(tmp_path / "new")])
    assert args.func(args) == 0
    path = tmp_path / "new" / "case.toml"
    assert path.read_text() == TEMPLATE and "twqd reconstruct" in capsys.readouterr().err
    # the empty mark file is refused (no readings), at the marks key: the template itself
    # is otherwise valid
    with pytest.raises(inverse.CaseError) as err:
        inverse.load_case(path, check_out=False)
    assert [k for k, _, _ in err.value.problems] == ["marks"]
    shutil.copy(inverse.EXAMPLE_MARKS, tmp_path / "new" / "marks.csv")
    case = inverse.load_case(path, check_out=False)
    assert case.default_priors and case.unknowns == inverse.DEFAULT_UNKNOWNS
    # an existing case is not overwritten
    with pytest.raises(ValueError, match="already exist"):
        args.func(args)


# -- input histories ([fit] profiles, smoothness) and anti-lock brakes ([known] anti_lock) --

HIST = GOOD.replace("starts = 2", "starts = 2\nprofiles = { brake_torque_front = 8, "
                    "brake_torque_rear = 6 }\nsmoothness = 1.5").replace(
    'steering_wheel_angle = "0 deg"', 'steering_wheel_angle = "0 deg"\nanti_lock = true')


def test_profiles_smoothness_and_anti_lock_load(folder):
    case = inverse.load_case(_write(folder, HIST))
    assert case.profiles == {"brake_torque_front": 8, "brake_torque_rear": 6}
    assert case.smoothness == 1.5 and case.known["anti_lock"] is True
    kw = case.reconstruct_kwargs()
    assert kw["profiles"] == {"brake_torque_front": 8, "brake_torque_rear": 6}
    assert kw["smoothness"] == 1.5
    assert kw["known"] == {"steering_wheel_angle": 0.0, "anti_lock": True}
    rec = case.settings()  # the report's record of the case (reconstruction.json "case")
    assert rec["profiles"] == kw["profiles"] and rec["smoothness"] == 1.5
    assert rec["known"]["anti_lock"] is True


def test_without_profiles_nothing_is_passed(folder):
    case = inverse.load_case(_write(folder, GOOD))
    kw = case.reconstruct_kwargs()
    assert case.profiles == {} and case.smoothness is None
    assert "profiles" not in kw and "smoothness" not in kw and "anti_lock" not in kw["known"]
    # smoothness absent: chosen by GCV in reconstruct, so not passed
    case = inverse.load_case(_write(folder, HIST.replace("smoothness = 1.5\n", "")))
    assert case.smoothness is None and "smoothness" not in case.reconstruct_kwargs()


def test_profiles_as_a_subtable(folder):
    text = GOOD + "\n[fit.profiles]\nsteering_wheel_angle = 4\n"
    case = inverse.load_case(_write(folder, text))
    assert case.profiles == {"steering_wheel_angle": 4}
    bad = GOOD + "\n[fit.profiles]\nsteering_wheel_angle = 4\nbrake_torque_rear = 64\n"
    _refused(folder, bad, "fit.profiles", "brake_torque_rear = 64", found="2..32")  # its line


@pytest.mark.parametrize("old, new, key, needle, found", [
    ("profiles = { brake_torque_front = 8, ", "profiles = { brake_torque_front = 40, ",
     "fit.profiles", "profiles =", "2..32"),
    ("profiles = { brake_torque_front = 8, ", "profiles = { brake_torque_front = 1, ",
     "fit.profiles", "profiles =", "got 1"),
    ("profiles = { brake_torque_front = 8, ", 'profiles = { brake_torque_front = "8", ',
     "fit.profiles", "profiles =", "knot count"),
    ("brake_torque_rear = 6 }", "brake_torque_rear = 6.0 }", "fit.profiles", "profiles =",
     "6.0"),
    ("profiles = { brake_torque_front = 8, ", "profiles = { ramp_time = 8, ", "fit.profiles",
     "profiles =", "brake_torque_front, brake_torque_rear"),
    ("profiles = { brake_torque_front = 8, brake_torque_rear = 6 }", "profiles = {}",
     "fit.profiles", "profiles =", "e.g. profiles ="),
    ("profiles = { brake_torque_front = 8, brake_torque_rear = 6 }",
     'profiles = ["brake_torque_front"]', "fit.profiles", "profiles =", "a table"),
    ("smoothness = 1.5", "smoothness = -1", "fit.smoothness", "smoothness =", ">= 0"),
    ("smoothness = 1.5", "smoothness = nan", "fit.smoothness", "smoothness =", "finite"),
    ("smoothness = 1.5", "smoothness = true", "fit.smoothness", "smoothness =", "true/false"),
    ("smoothness = 1.5", 'smoothness = "1 m"', "fit.smoothness", "smoothness =",
     "dimensionless"),
    ("anti_lock = true", "anti_lock = 1", "known.anti_lock", "anti_lock =", "true or false"),
    ("anti_lock = true", 'anti_lock = "yes"', "known.anti_lock", "anti_lock =",
     "true or false"),
])  # fmt: skip
def test_bad_history_and_anti_lock_values(folder, old, new, key, needle, found):
    assert old in HIST
    _refused(folder, HIST.replace(old, new, 1), key, needle, found=found)


def test_smoothness_needs_profiles(folder):
    text = GOOD.replace("starts = 2", "starts = 2\nsmoothness = 1.0")
    _refused(folder, text, "fit.smoothness", "smoothness =", found="needs fit.profiles")


def test_every_history_problem_reported_at_once(folder):
    text = HIST.replace("brake_torque_front = 8, brake_torque_rear = 6",
                        "brake_torque_front = 99, brake = 8, brake_torque_rear = 0").replace(
        "smoothness = 1.5", "smoothness = -2").replace("anti_lock = true", "anti_lock = 0")
    path = _write(folder, text)
    with pytest.raises(inverse.CaseError) as err:
        inverse.load_case(path)
    found = [(k, m) for k, _, m in err.value.problems]
    assert [k for k, _ in found].count("fit.profiles") == 3, found
    assert {"fit.smoothness", "known.anti_lock"} <= {k for k, _ in found}
    msg = str(err.value)
    assert "'brake'" in msg and "got 99" in msg and "got 0" in msg and "got -2" in msg


def test_reconstruct_case_passes_profiles_and_anti_lock(folder, monkeypatch):
    """reconstruct_case gives reconstruct the case's histories and switch, and records
    them (no fit runs: reconstruct and the report writer are stand-ins)."""
    import inverse._reconstruct as rec_mod
    import inverse._report as rep_mod

    seen = {}

    def fake_reconstruct(obs, params, **kw):
        seen["kw"] = kw
        return "REC"

    def fake_write_report(rec, out, **kw):
        seen["report"] = kw

    monkeypatch.setattr(rec_mod, "reconstruct", fake_reconstruct)
    monkeypatch.setattr(rep_mod, "write_report", fake_write_report)
    path = _write(folder, HIST)
    assert inverse.reconstruct_case(path, plot=False) == "REC"
    kw = seen["kw"]
    assert kw["profiles"] == {"brake_torque_front": 8, "brake_torque_rear": 6}
    assert kw["smoothness"] == 1.5 and kw["known"]["anti_lock"] is True
    report = seen["report"]
    assert report["command"] == f"twqd reconstruct {path}"  # the case file records them
    assert report["case"]["profiles"] == kw["profiles"]
    assert report["case"]["smoothness"] == 1.5 and report["case"]["known"]["anti_lock"]
    # a Python override with no command-line form is named in the reproduce command
    inverse.reconstruct_case(path, plot=False, profiles={"brake_torque_front": 4})
    assert seen["kw"]["profiles"] == {"brake_torque_front": 4}
    assert "profiles={'brake_torque_front': 4}" in seen["report"]["command"]


def test_cli_case_route_passes_profiles_and_anti_lock(folder, monkeypatch, capsys):
    from twqd_jax.cli import main

    seen = {}

    def fake_reconstruct(obs, params, **kw):
        seen.update(kw)
        raise ValueError("stand-in: no fit")

    monkeypatch.setattr(inverse, "reconstruct", fake_reconstruct)
    path = _write(folder, HIST)
    assert main(["reconstruct", str(path), "--quiet", "--no-cache", "--starts", "1"]) == 2
    assert "stand-in" in capsys.readouterr().err
    assert seen["profiles"] == {"brake_torque_front": 8, "brake_torque_rear": 6}
    assert seen["smoothness"] == 1.5 and seen["known"]["anti_lock"] is True
    assert seen["n_starts"] == 1
    # the options of the mark-file route are refused beside a case file, naming the key
    assert main(["reconstruct", str(path), "--profile", "brake_torque_front=4",
                 "--anti-lock"]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert "[fit] profiles" in err and "[known] anti_lock = true" in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_template_history_lines_uncommented_load(tmp_path):
    """The template's commented profiles/smoothness/anti_lock lines, uncommented, load."""
    lines = TEMPLATE.splitlines(keepends=True)
    wanted = ("# profiles = ", "# smoothness = ", "# anti_lock = ")
    assert all(sum(ln.startswith(w) for ln in lines) == 1 for w in wanted)
    text = "".join(ln[2:] if ln.startswith(wanted) else ln for ln in lines)
    (tmp_path / "case.toml").write_text(text)
    shutil.copy(inverse.EXAMPLE_MARKS, tmp_path / "marks.csv")
    case = inverse.load_case(tmp_path / "case.toml", check_out=False)
    assert case.profiles == {"brake_torque_front": 8, "brake_torque_rear": 8}
    assert case.smoothness == 1.0 and case.known["anti_lock"] is True
    kw = case.reconstruct_kwargs()
    assert kw["profiles"] == case.profiles and kw["known"]["anti_lock"] is True
