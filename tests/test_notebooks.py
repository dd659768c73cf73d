"""The notebooks run top to bottom (executed with nbclient in a fresh kernel).

Notebooks 1, 3 and 4 are in the default run (10–30 s each), so a notebook that breaks
fails CI. Two are slow checks, each with its calls guarded in the default run:
notebook 2 (reconstruction, 140 s on 2 busy cores: two fits with the profile of v0) by
tests/test_forensic.py, whose impact fit is the notebook's own call and checks the fields
it plots, and tests/test_inverse.py; notebook 5 (input histories recovered from a pedal
release: a full history fit, several minutes) by tests/test_histories.py.
"""

import os
from pathlib import Path

import nbclient  # in the test extra: a missing install fails, not skips
import nbformat
import pytest

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
TIMEOUT = 300  # s per cell: far above the < 2 min a notebook takes, so only a hang fails


def _run(name):
    path = NOTEBOOKS / name
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(
        nb,
        timeout=TIMEOUT,
        kernel_name="python3",
        resources={"metadata": {"path": str(NOTEBOOKS)}},
    )
    env = dict(os.environ, MPLBACKEND="Agg")
    old = dict(os.environ)
    os.environ.update(env)
    try:
        client.execute()
    finally:
        os.environ.clear()
        os.environ.update(old)
    errors = [
        o
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.get("outputs", [])
        if o.get("output_type") == "error"
    ]
    assert not errors


def test_forward_simulation_notebook():
    _run("01_forward_simulation.ipynb")


def test_sweeps_sensitivities_notebook():
    _run("03_sweeps_sensitivities.ipynb")


@pytest.mark.slow
def test_reconstruction_notebook():
    _run("02_reconstruction.ipynb")


def test_case_to_report_notebook():
    _run("04_case_to_report.ipynb")


@pytest.mark.slow
def test_input_histories_notebook():
    _run("05_input_histories.ipynb")
