"""The report of a reconstruction (report.html, reconstruction.json) and the exit codes of
`twqd reconstruct`.

One quick reconstruction (the shipped rest marks, 2 starts, no priors, no profile: about
30 s) is shared by the module; the other exit codes replay its result through a
monkeypatched ``inverse.reconstruct``, so no second fit runs.
"""

import argparse
import dataclasses
import hashlib
import json
import re
import shutil
import warnings
from html.parser import HTMLParser
from pathlib import Path

import pytest

import inverse
from inverse._html import SECTIONS
from twqd_jax.cli import reconstruct as rcli

CASE = """\
title = "report test case"
marks = "marks.csv"
out = "rep"

[fit]
starts = 2
profile = false

[known]
steering_wheel_angle = "0 deg"

[priors]
defaults = false

[end]
at = "rest"
"""


def _main(argv):
    """``twqd reconstruct ...`` in process, as ``twqd`` runs it (ValueError → 2)."""
    parser = argparse.ArgumentParser(prog="twqd")
    rcli.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as exc:
        import sys

        print(f"twqd {args.command}: error: {exc}", file=sys.stderr)
        return 2


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """(case folder, the Reconstruction, exit code, stdout, stderr) of one CLI run."""
    import contextlib
    import io

    folder = tmp_path_factory.mktemp("case")
    shutil.copy(inverse.EXAMPLE_MARKS, folder / "marks.csv")
    (folder / "case.toml").write_text(CASE)
    kept = {}
    real = inverse.reconstruct

    def keep(*a, **k):
        kept["rec"] = real(*a, **k)
        return kept["rec"]

    out, err = io.StringIO(), io.StringIO()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(out), \
            contextlib.redirect_stderr(err):  # fmt: skip
        mp.setattr(inverse, "reconstruct", keep)
        code = _main(["reconstruct", str(folder / "case.toml"), "--no-cache"])
    return folder, kept["rec"], code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def record(run):
    return json.loads((run[0] / "rep" / "reconstruction.json").read_text())


@pytest.fixture(scope="module")
def html(run):
    return (run[0] / "rep" / "report.html").read_text(encoding="utf-8")


class _Sections(HTMLParser):
    def __init__(self):
        super().__init__()
        self.ids, self.external, self.images = [], [], []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "section":
            self.ids.append(a.get("id"))
        for key in ("src", "href"):
            if key in a and not a[key].startswith(("data:", "#")):
                self.external.append(a[key])
        if tag == "img":
            self.images.append(a.get("src", ""))


def test_exit_0_and_outputs(run):
    folder, rec, code, out, err = run
    assert code == 0, err
    assert any(s["converged"] for s in rec.starts)
    for name in ("reconstruction.json", "report.html", "fit.png"):
        assert (folder / "rep" / name).stat().st_size > 1000
    assert "v0" in out and "skid-formula baseline" in out
    assert "Traceback" not in err


def test_report_has_every_section_self_contained(html):
    p = _Sections()
    p.feed(html)
    assert p.ids == list(SECTIONS)
    assert p.external == []  # no external resources
    assert len(p.images) == 1 and p.images[0].startswith("data:image/png;base64,")
    assert len(p.images[0]) > 10_000
    assert "@media print" in html


def test_report_hashes_match_the_inputs(run, record, html):
    folder = run[0]
    files = {"case": folder / "case.toml", "marks": folder / "marks.csv"}
    assert {i["role"] for i in record["inputs"]} == set(files)
    for entry in record["inputs"]:
        path = files[entry["role"]]
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        assert entry["sha256"] == digest and entry["bytes"] == path.stat().st_size
        section = html.split('id="inputs"')[1].split("</section>")[0]
        assert digest in section and path.name in section


def test_record_content(record, run):
    rec = run[1]
    assert record["schema_version"] == inverse.SCHEMA_VERSION
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00", record["created_utc"])
    for lib in ("twqd-jax", "python", "jax", "jaxlib", "numpy", "optax"):
        assert record["software"][lib]
    assert record["command"] == f"twqd reconstruct {run[0] / 'case.toml'} --no-cache"
    assert record["status"] == "converged" and record["fit"]["starts"] == 2
    assert record["parameters"]["vehicle"]["m"]["value"] == 1500.0
    assert set(record["parameters"]) == {"friction_law", "vehicle", "tire", "road", "rubber"}
    assert record["priors"] == []  # defaults = false, none given
    assert record["case"]["title"] == "report test case"
    v0 = record["unknowns"]["v0"]
    assert v0["value"] == pytest.approx(float(rec.values["v0"]), rel=1e-9)
    assert v0["km/h"]["value"] == pytest.approx(v0["value"] * 3.6, rel=1e-9)
    assert v0["mph"]["ci95"][1] == pytest.approx(v0["ci95"][1] / 0.44704, rel=1e-9)
    assert record["baselines"][0]["v0"] == pytest.approx(rec.skid_formula_v0, rel=1e-9)
    assert record["assumptions"] == list(inverse.ASSUMPTIONS)
    assert record["warnings"] == rec.warnings


def test_json_floats_rounded(run):
    text = (run[0] / "rep" / "reconstruction.json").read_text()
    digits = [len(m.group(1).replace(".", "").lstrip("0")) for m in
              re.finditer(r"(?<![\w.])-?(\d+\.\d+)(?:e[-+]?\d+)?", text)]  # fmt: skip
    assert digits and max(digits) <= inverse._report.JSON_DIGITS


def test_report_sections_carry_the_numbers(record, html):
    def section(sid):
        return html.split(f'id="{sid}"')[1].split("</section>")[0]

    v0 = record["unknowns"]["v0"]
    assert f"{v0['value']:.4g}" in section("estimate") and "km/h" in section("estimate")
    assert "mph" in section("summary")
    assert "SHA-256" in section("inputs")
    assert "kg" in section("parameters") and "mg/" in section("parameters")  # wear in mg
    assert "taken as exact" in section("priors")
    assert "sqrt(2 mu g d)" in section("baselines")
    for a in inverse.ASSUMPTIONS[:3]:
        assert a.split("(")[0].strip()[:40].replace("'", "&#x27;") in section("assumptions")
    assert record["software"]["jax"] in section("software")
    assert "twqd reconstruct" in section("reproduce")
    for w in record["warnings"]:
        assert w[:30] in section("warnings")


def test_drag_factor_baseline(run):
    rec = run[1]
    (plain, measured) = inverse._report.baselines(rec, drag_factor=(0.72, 0.04))
    assert measured["v0"] == pytest.approx(inverse.drag_factor_speed(rec.skid_distance, 0.72))
    assert measured["std"] == pytest.approx(measured["v0"] * 0.04 / 0.72 / 2, rel=1e-6)


def _replay(monkeypatch, rec, **change):
    """Make inverse.reconstruct return ``rec`` (changed) without fitting."""
    fake = dataclasses.replace(rec, **change)
    monkeypatch.setattr(inverse, "reconstruct", lambda *a, **k: fake)
    return fake


def test_exit_1_no_start_converged(run, tmp_path, monkeypatch, capsys):
    rec = run[1]
    _replay(monkeypatch, rec, converged=False,
            starts=[dict(s, converged=False) for s in rec.starts])  # fmt: skip
    code = _main(["reconstruct", str(run[0] / "case.toml"), "--out", str(tmp_path / "o"),
                  "--no-plot", "--no-cache", "--quiet"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 1 and "no start converged" in err
    record = json.loads((tmp_path / "o" / "reconstruction.json").read_text())
    assert record["status"] == "not converged"
    assert "not an estimate" in (tmp_path / "o" / "report.html").read_text()


def test_exit_1_computation_failed(run, tmp_path, monkeypatch, capsys):
    def boom(*a, **k):
        raise FloatingPointError("NaN in the Jacobian")

    monkeypatch.setattr(inverse, "reconstruct", boom)
    code = _main(["reconstruct", str(run[0] / "case.toml"), "--out", str(tmp_path / "o"),
                  "--no-cache", "--quiet"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 1 and "computation failed" in err and "NaN in the Jacobian" in err
    assert "Traceback" not in err


def _no_fit(monkeypatch):
    def fail(*a, **k):
        raise AssertionError("a computation ran on bad input")

    monkeypatch.setattr(inverse, "reconstruct", fail)


@pytest.mark.parametrize("argv, message", [
    (["missing.csv"], "no such file"),
    (["missing.toml"], "cannot read case file"),
    (["{case}", "--prior", "m=1500,75"], "cannot be given beside a case file"),
    (["{marks}", "--out", "{blocker}/sub"], "cannot write"),
    (["{case}", "--out", "{blocker}/sub"], "cannot write"),
    (["{bad}"], "line 4: fit.starts"),
    (["{marks}", "--known", "v1=3"], "unknown name"),
])  # fmt: skip
def test_exit_2_bad_input_nothing_computed(run, tmp_path, monkeypatch, capsys, argv, message):
    _no_fit(monkeypatch)
    (tmp_path / "blocker").write_text("a file")
    bad = tmp_path / "bad.toml"
    shutil.copy(run[0] / "marks.csv", tmp_path / "marks.csv")
    bad.write_text('marks = "marks.csv"\nout = "o"\n[fit]\nstarts = 100\n')
    subs = dict(case=str(run[0] / "case.toml"), marks=str(run[0] / "marks.csv"),
                blocker=str(tmp_path / "blocker"), bad=str(bad))  # fmt: skip
    argv = [a.format(**subs) for a in argv]
    monkeypatch.chdir(tmp_path)
    assert _main(["reconstruct", *argv, "--no-cache"]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert err.count("twqd reconstruct: error:") == 1
    assert not (tmp_path / "o").exists() and not (tmp_path / "twqd-reconstruct").exists()


def test_exit_2_bad_usage():
    with pytest.raises(SystemExit) as exc:
        _main(["reconstruct", "--starts", "many"])
    assert exc.value.code == 2


def test_warnings_one_line_each_and_quiet(run, tmp_path, monkeypatch, capsys):
    rec = run[1]

    def noisy(*a, **k):
        warnings.warn("a library\nwarning over two lines", UserWarning)
        return rec

    monkeypatch.setattr(inverse, "reconstruct", noisy)
    code = _main(["reconstruct", str(run[0] / "case.toml"), "--out", str(tmp_path / "o"),
                  "--no-plot", "--no-cache", "--quiet"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 0
    assert "twqd reconstruct: warning: a library warning over two lines\n" in err
    assert "UserWarning" not in err and ".py:" not in err
    assert not re.search(r"^\[ *\d+\.\d s\]", err, re.M)  # --quiet: no progress
    for w in rec.warnings:
        assert f"twqd reconstruct: warning: {w}" in err
    record = json.loads((tmp_path / "o" / "reconstruction.json").read_text())
    assert "a library warning over two lines" in " ".join(
        " ".join(w.split()) for w in record["warnings"])


def test_help_documents_exit_codes(capsys):
    with pytest.raises(SystemExit):
        _main(["reconstruct", "--help"])
    text = capsys.readouterr().out
    assert "Exit status: 0 success; 1" in text and "2 bad usage or input" in text


def test_reconstruct_case_python_route(run, tmp_path, monkeypatch):
    """inverse.reconstruct_case writes the same three files (replayed fit)."""
    import inverse._reconstruct as recmod

    monkeypatch.setattr(recmod, "reconstruct", lambda *a, **k: run[1])
    rec = inverse.reconstruct_case(inverse.load_case(run[0] / "case.toml", check_out=False),
                                   out=tmp_path / "py", plot=False)  # fmt: skip
    assert rec is run[1]
    record = json.loads((tmp_path / "py" / "reconstruction.json").read_text())
    assert record["command"] == f"twqd reconstruct {run[0] / 'case.toml'} --out={tmp_path / 'py'}"
    inverse.reconstruct_case(inverse.load_case(run[0] / "case.toml", check_out=False),
                             out=tmp_path / "py", plot=False, n_starts=3, profile=False)
    record = json.loads((tmp_path / "py" / "reconstruction.json").read_text())
    assert record["command"].endswith("--starts=3 --no-profile")
    assert Path(tmp_path / "py" / "report.html").exists()
    assert not (tmp_path / "py" / "fit.png").exists()
