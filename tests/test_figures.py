"""`twqd figures` writes every figure; `twqd sweep` writes its CSV and plots (fast variants)."""

import csv

import numpy as np
import pytest

from twqd_jax.cli import main
from twqd_jax.cli.sweep import parse_axis
from twqd_jax._figures import FIGURE_FILES


def _is_png(path):
    with open(path, "rb") as fh:
        return fh.read(8) == b"\x89PNG\r\n\x1a\n"


def test_twqd_figures_fast_writes_every_file(tmp_path, capsys):
    assert main(["figures", "--out", str(tmp_path), "--fast", "--quiet"]) == 0
    for name in FIGURE_FILES:
        path = tmp_path / name
        assert path.exists(), name
        assert _is_png(path) and path.stat().st_size > 10_000, name
    printed = capsys.readouterr().out.split()
    assert len(printed) == len(FIGURE_FILES)


def test_twqd_sweep_writes_csv_and_heatmaps(tmp_path, capsys):
    rc = main(
        [
            "sweep",
            "--v0",
            "8:10:2",
            "--brake-front",
            "600,800",
            "--dt",
            "5e-3",
            "--duration",
            "4",
            "--out",
            str(tmp_path),
        ]
    )
    assert rc == 0
    err = capsys.readouterr().err
    assert "4/4 scenarios done" in err  # progress of the work queue
    rows = list(csv.DictReader(open(tmp_path / "sweep.csv")))
    assert len(rows) == 4
    assert {float(r["v0"]) for r in rows} == {8.0, 10.0}
    assert all(float(r["total_wear_FL_mg"]) > 0 for r in rows)
    for key in ("total_wear_all", "stopping_distance"):
        assert _is_png(tmp_path / f"heatmap_{key}.png")


def test_parse_axis_forms():
    vals, rng = parse_axis("15:35:21", "speed", "--v0")
    assert len(vals) == 21 and vals[0] == 15.0 and vals[-1] == 35.0 and rng == (15.0, 35.0)
    np.testing.assert_allclose(parse_axis("72 km/h,90 km/h", "speed", "--v0")[0], [20.0, 25.0])
    assert list(parse_axis("700", "torque", "--brake-front")[0]) == [700.0]
    with pytest.raises(ValueError, match="--v0"):
        parse_axis("1:2:3:4", "speed", "--v0")


def test_twqd_sweep_bad_axis_is_an_error(tmp_path, capsys):
    assert main(["sweep", "--v0", "fast", "--out", str(tmp_path)]) == 2
    assert "--v0" in capsys.readouterr().err


def test_paper_cases_run_each_road_on_its_own_parameters():
    # run_cases sweeps the manoeuvre cases and the road cases in one batch, the road cases
    # on their presets' parameters (the compiled sweep is the one `twqd figures` uses).
    # The brake sweep's 800/550 N m case is the road case on dry asphalt: the same
    # scenario in two lanes, equal to rounding (float64; measured 3e-15 against the two
    # separate sweeps run_cases made before); the other roads' friction differs, so must
    # their wear (measured: 11-19 times the dry road's per wheel, the wheels sliding)
    from twqd_jax._figures import ROAD_CASE, SWEEPS, run_cases
    from twqd_jax._params import ROADS

    cases = run_cases()
    labels, road = cases["road"]
    assert labels == [r.replace("_", " ") for r in ROADS]
    _, brake = cases["brake"]
    i = [m for _, m in SWEEPS["brake"]].index(ROAD_CASE)
    j = list(ROADS).index("dry_asphalt")
    for f in ("total_wear", "stop_time", "stopping_distance"):
        a = np.asarray(getattr(brake.summary, f))[i]
        b = np.asarray(getattr(road.summary, f))[j]
        np.testing.assert_allclose(b, a, rtol=1e-12, err_msg=f)
    wear = np.asarray(road.summary.total_wear)
    for k in range(len(ROADS)):
        if k != j:
            assert np.all(np.abs(wear[k] / wear[j] - 1.0) > 0.01), (ROADS[k], wear[k], wear[j])
