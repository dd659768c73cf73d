"""`twqd simulate` end to end, in process."""

import json

import pytest

from twqd_jax.cli import main


def test_simulate_writes_table_csv_json_and_plots(tmp_path, capsys):
    rc = main(["simulate", "--v0", "36 km/h", "--steer", "-60 deg", "--dt", "0.002",
               "--duration", "4", "--out", str(tmp_path)])  # fmt: skip
    assert rc == 0
    out = capsys.readouterr().out
    for word in ("FL", "FR", "RL", "RR", "rear axle", "right side", "stopping distance"):
        assert word in out
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["maneuver"]["v0"] == pytest.approx(10.0)  # 36 km/h
    assert summary["stopped"]
    header = (tmp_path / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert "wear_kg_RR" in header and "deposit_kg_m_FL" in header
    for png in ("wear.png", "differences.png", "trajectory.png"):
        assert (tmp_path / png).stat().st_size > 10_000


def test_simulate_refuses_bad_input(capsys):
    assert main(["simulate", "--v0", "-3"]) == 2
    assert "v0" in capsys.readouterr().err
    assert main(["simulate", "--v0", "20 kg"]) == 2
    assert "speed" in capsys.readouterr().err


@pytest.fixture(scope="module")
def locked(tmp_path_factory):
    """A four-wheel locked stop from 45 mi/h, run once through the command line."""
    import contextlib
    import io

    out = tmp_path_factory.mktemp("locked")
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        rc = main(["simulate", "--v0", "45 mi/h", "--steer", "0", "--brake-front", "1500",
                   "--brake-rear", "1500", "--units", "us", "--out", str(out)])  # fmt: skip
    return rc, stdout.getvalue(), out


def test_locked_wheel_peak_slip_is_one_not_the_crawl(locked):
    """A locked wheel slides at slip ratio -1; the summary must say ≈ 1, not the 1.6 (or
    9, or 14) that the last centimetres per second before the stop show."""
    import numpy as np

    rc, _, out = locked
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["slip_min_speed_m_s"] == 2.0
    for w in ("FL", "FR", "RL", "RR"):
        assert summary["wheels"][w]["peak_slip_ratio"] == pytest.approx(1.0, abs=0.01)
    data = np.genfromtxt(out / "trajectory.csv", delimiter=",", names=True)
    assert np.max(np.abs(data["slip_ratio_FL"])) > 1.2  # the crawl, left out above


def test_units_us_shows_mph_and_ft_with_si_beside(locked):
    rc, text, out = locked
    assert "v0 = 45.00 mph (20.12 m/s)" in text
    assert "mark length [ft]" in text and "peak load [lbf]" in text
    assert " ft (" in text.split("stopping distance")[-1]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["maneuver"]["v0"] == 20.1168  # files stay SI
    assert summary["wheels"]["FL"]["peak_load_N"] > 1000.0


def test_json_numbers_are_rounded(locked):
    _, _, out = locked
    from twqd_jax.cli._common import output_digits

    text = (out / "summary.json").read_text()
    numbers = [t.strip(",") for t in text.split() if t[:1].isdigit()]
    digits = [len(n.replace(".", "").replace("-", "").lstrip("0").split("e")[0]) for n in numbers]
    assert max(digits) <= output_digits()


def test_quiet_prints_nothing_on_stdout(tmp_path, capsys):
    rc = main(["simulate", "--v0", "36 km/h", "--steer", "-60 deg", "--dt", "0.002",
               "--duration", "4", "--quiet"])  # fmt: skip
    assert rc == 0 and capsys.readouterr().out == ""
