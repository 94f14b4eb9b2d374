"""Command line contracts (docs/design.md, "Command line" and "JSON")."""
import json
from pathlib import Path

import pytest

from phverify.cli import main

CASES = Path(__file__).resolve().parents[2] / "cases"
# restricted to the fast groups so the test stays quick as heavier properties are added
FAST = ["--checks", "structure,energy"]

BAD_CASE = '''
import sympy as sp
import phverify
x1, x2 = sp.symbols("x1 x2")
system = phverify.PHSystem(states=(x1, x2), J=[[0, 1], [1, 0]], R=[[1, 0], [0, 0]],
                           Q=[[1, 0], [0, 1]], B=[[1], [0]], name="not skew")
'''


@pytest.fixture(scope="module")
def folder_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    code = main(["check", str(CASES), "--report-dir", str(out / "reports"), "--json", str(out / "result.json"),
                 "--quiet", *FAST])
    return code, out


@pytest.mark.slow
def test_cases_folder_exits_zero_with_json(folder_run):
    code, out = folder_run
    assert code == 0
    document = json.loads((out / "result.json").read_text())
    names = {c["name"] for c in document["cases"]}
    expected = {p.stem for p in CASES.glob("*.py") if not p.name.startswith("_")}
    assert names == expected
    assert {"paper_example_1", "paper_example_2"} <= names
    for case in document["cases"]:
        assert case["exit_code"] == 0
        assert "ddr" in case["schemes"]
        assert case["schemes"]["ddr"]["energy_balance"]["status"] == "proved"
        assert isinstance(case["schemes"]["ddr"]["energy_balance"]["evidence"], str)


def test_linear_cases_have_midpoint_and_nonlinear_do_not(folder_run):
    _, out = folder_run
    cases = {c["name"]: c for c in json.loads((out / "result.json").read_text())["cases"]}
    assert cases["paper_example_1"]["schemes"]["midpoint"]["energy_balance"]["status"] == "proved"
    midpoint = cases["paper_example_2"]["schemes"]["midpoint"]
    assert midpoint and all(f["status"] == "skipped" and "constant J and R" in f["evidence"] for f in midpoint.values())
    assert cases["paper_example_2"]["models"]["midpoint"]["supported"] is False


def test_the_run_section_times_the_schemes_and_the_figures(folder_run):
    """The run entries (the only part that varies between identical runs) carry the seconds per scheme
    and, from ``check``, the seconds spent drawing the case's figures."""
    _, out = folder_run
    for case in json.loads((out / "result.json").read_text())["cases"]:
        run = case["run"]
        assert set(run["scheme_seconds"]) == set(case["schemes"])
        assert isinstance(run["figure_seconds"], float) and run["figure_seconds"] >= 0


def test_reports_are_written_per_case(folder_run):
    _, out = folder_run
    for p in CASES.glob("*.py"):
        if not p.name.startswith("_"):
            report = out / "reports" / f"{p.stem}.md"
            assert report.is_file() and report.stat().st_size > 0


def test_malformed_case_exits_two_with_one_line(tmp_path, capsys):
    bad = tmp_path / "bad_case.py"
    bad.write_text(BAD_CASE)
    reports = tmp_path / "reports"
    code = main(["check", str(bad), "--report-dir", str(reports), "--json", str(tmp_path / "r.json"), "--quiet"])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "J is not skew-symmetric" in err
    assert "Traceback" not in err
    assert not (reports / "bad_case.md").exists()
    document = json.loads((tmp_path / "r.json").read_text())
    assert document["cases"][0]["name"] == "bad_case" and document["cases"][0]["exit_code"] == 2


def test_malformed_case_does_not_stop_good_ones(tmp_path, capsys):
    bad = tmp_path / "bad_case.py"
    bad.write_text(BAD_CASE)
    reports = tmp_path / "reports"
    code = main(["check", str(bad), str(CASES / "paper_example_1.py"), "--report-dir", str(reports), "--quiet", *FAST])
    assert code == 2
    assert (reports / "paper_example_1.md").is_file()
    assert not (reports / "bad_case.md").exists()


def test_missing_path_exits_two(tmp_path, capsys):
    missing = tmp_path / "no_such_case.py"
    code = main(["check", str(missing), "--report-dir", str(tmp_path / "reports")])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "does not exist" in err and "no_such_case.py" in err
    assert not (tmp_path / "reports").exists() or not any((tmp_path / "reports").iterdir())


def test_case_file_that_raises_exits_two(tmp_path, capsys):
    bad = tmp_path / "crashes.py"
    bad.write_text("raise RuntimeError('boom')\n")
    assert main(["check", str(bad), "--report-dir", str(tmp_path / "reports")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "boom" in err
