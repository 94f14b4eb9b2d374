"""CLI additions of issue 11: --version, phverify new, --horizons, folder runs (skipped
files, final line, index), JSON top level, requested unsupported schemes, solver advice,
default expectations from the theory."""
import hashlib
import json
import re
import shutil
from pathlib import Path

import pytest
import tomllib

import phverify
from phverify.cli import main
from phverify.ocp.solution import solver_advice

ROOT = Path(__file__).resolve().parents[2]
CASES = ROOT / "cases"
FAST = ["--checks", "structure,energy", "--quiet"]


def test_version_matches_the_package(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert capsys.readouterr().out.strip() == f"phverify {version}" == f"phverify {phverify.__version__}"


@pytest.mark.slow
def test_new_writes_a_template_that_passes_check_unchanged(tmp_path, capsys):
    target = tmp_path / "my_system"
    assert main(["new", str(target)]) == 0
    case = tmp_path / "my_system.py"
    written = case.read_bytes()
    code = main(["check", str(case), "--quiet", "--report-dir", str(tmp_path / "reports"),
                 "--json", str(tmp_path / "r.json")])
    assert code == 0, capsys.readouterr()
    assert case.read_bytes() == written
    document = json.loads((tmp_path / "r.json").read_text())
    schemes = document["cases"][0]["schemes"]
    assert schemes["ddr"]["turnpike"]["status"] in ("proved", "passed")
    sd = schemes["midpoint"]["strict_dissipativity"]   # the paper's Proposition 4, without an expect entry
    assert sd["status"] == "failed" and sd["expected_source"] == "theory" and "Proposition 4" in sd["expected_by"]


def test_new_refuses_an_existing_file_unless_forced(tmp_path, capsys):
    case = tmp_path / "mine.py"
    case.write_text("# my own work\n")
    assert main(["new", str(case)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "already exists" in err and "--force" in err
    assert case.read_text() == "# my own work\n"
    assert main(["new", str(case), "--force"]) == 0
    assert "phverify.PHSystem" in case.read_text()


def test_horizons_override_the_case(tmp_path):
    main(["new", str(tmp_path / "h")])
    code = main(["check", str(tmp_path / "h.py"), "--scheme", "ddr", "--checks", "turnpike",
                 "--horizons", "5,10,20,40,80",
                 "--quiet", "--report-dir", str(tmp_path / "r"), "--json", str(tmp_path / "r.json")])
    turnpike = json.loads((tmp_path / "r.json").read_text())["cases"][0]["schemes"]["ddr"]["turnpike"]
    assert code == 0 and turnpike["horizons"] == [5, 10, 20, 40, 80] and len(turnpike["costs"]) == 5


@pytest.mark.parametrize("bad", ["5,x", "0,10", ","])
def test_bad_horizons_are_refused(tmp_path, capsys, bad):
    code = main(["check", str(CASES / "rlc_circuit.py"), "--horizons", bad, "--report-dir", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "--horizons" in err and "; " in err


def test_folder_run_skips_non_cases_and_ends_with_one_line(tmp_path, capsys):
    folder = tmp_path / "cases"
    folder.mkdir()
    shutil.copy(CASES / "rlc_circuit.py", folder)
    shutil.copy(CASES / "paper_example_1.py", folder)
    (folder / "helpers.py").write_text("import math\nSCALE = math.pi\n")
    (folder / "test_rlc.py").write_text("def test_nothing():\n    pass\n")
    reports = tmp_path / "reports"
    code = main(["check", str(folder), "--report-dir", str(reports), "--json", str(tmp_path / "r.json"), *FAST])
    out = capsys.readouterr().out.strip().splitlines()
    assert code == 0
    assert "helpers.py: skipped" in "\n".join(out) and "test_rlc.py: skipped" in "\n".join(out)
    assert re.fullmatch(r"phverify: 2 cases: 2 as expected; 2 files skipped \(no `system`\); exit 0 \(\d+\.\d s\)",
                        out[-1]), out[-1]
    document = json.loads((tmp_path / "r.json").read_text())
    assert document["exit_code"] == 0 and document["phverify_version"] == phverify.__version__
    assert sorted(Path(s["file"]).name for s in document["skipped"]) == ["helpers.py", "test_rlc.py"]
    for case in document["cases"]:
        assert case["sha256"] == hashlib.sha256((folder / f"{case['name']}.py").read_bytes()).hexdigest()
    index = (reports / "index.md").read_text()
    rows = [line for line in index.splitlines() if line.startswith("| `")]
    assert len(rows) == 2
    for name in ("paper_example_1", "rlc_circuit"):
        assert f"[{name}.md]({name}.md)" in index and (reports / f"{name}.md").is_file()
    assert "helpers.py" in index


def test_json_exit_code_is_the_worst(tmp_path):
    folder = tmp_path / "cases"
    folder.mkdir()
    shutil.copy(CASES / "rlc_circuit.py", folder)
    (folder / "bad.py").write_text("import phverify\nsystem = 3\n")
    code = main(["check", str(folder), "--report-dir", str(tmp_path / "r"), "--json", str(tmp_path / "r.json"), *FAST])
    document = json.loads((tmp_path / "r.json").read_text())
    assert code == document["exit_code"] == 2
    assert {c["name"]: c["exit_code"] for c in document["cases"]} == {"bad": 2, "rlc_circuit": 0}


def test_requested_scheme_that_cannot_analyse_is_exit_two(tmp_path, capsys):
    code = main(["check", str(CASES / "paper_example_2.py"), "--scheme", "midpoint", "--report-dir", str(tmp_path),
                 *FAST])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert "requested scheme midpoint cannot analyse" in err and "constant J and R" in err
    assert "drop --scheme midpoint" in err
    assert not (tmp_path / "paper_example_2.md").exists()


def test_default_scheme_list_still_reports_unsupported_as_not_analysed(tmp_path):
    assert main(["check", str(CASES / "paper_example_2.py"), "--report-dir", str(tmp_path), *FAST]) == 0


def _turnpike(statuses):
    """The statuses of the failed solves among ``statuses`` (as a turnpike sweep reports them)."""
    return [s for s in statuses if s != "Solve_Succeeded"]


@pytest.mark.parametrize("status, words", [
    ("Infeasible_Problem_Detected", "unreachable"),
    ("Maximum_WallTime_Exceeded", "raise --timeout"),
    ("Maximum_CpuTime_Exceeded", "raise --timeout"),
    ("Maximum_Iterations_Exceeded", "iteration limit"),
    ("Restoration_Failed", "numerically"),
    ("linear_qp: Diverging_Iterates", "beyond 1e20"),
])
def test_solver_advice_matches_the_ipopt_status(status, words):
    advice = solver_advice(_turnpike(["Solve_Succeeded", status]))
    assert words in advice and status in advice
    assert solver_advice(_turnpike(["Solve_Succeeded"])) is None


def test_timeout_advice_on_the_command_line(tmp_path, capsys):
    code = main(["check", str(CASES / "paper_example_1.py"), "--scheme", "ddr", "--checks", "turnpike",
                 "--horizons", "5,10,20,40,80", "--timeout", "1e-9", "--quiet", "--report-dir", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 3 and len(err) == 1          # analysed, no verdict: inconclusive, not bad input
    assert err[0].startswith("phverify: inconclusive:")
    assert "raise --timeout" in err[0] and "Maximum_WallTime_Exceeded" in err[0]
    assert "Solver advice: the solves hit the --timeout" in (tmp_path / "paper_example_1.md").read_text()


def test_theory_expectation_keeps_exit_zero_and_case_expect_overrides(tmp_path, capsys):
    source = (CASES / "paper_example_1.py").read_text()
    plain = tmp_path / "no_expect.py"
    plain.write_text(source.replace('expect = {"midpoint": {"strict_dissipativity": "failed", "turnpike": "failed"}}',
                                    "expect = {}"))
    checks = ["--checks", "structure,energy,manifold,dissipativity", "--quiet", "--report-dir", str(tmp_path / "r")]
    assert main(["check", str(plain), *checks]) == 0
    assert "strict_dissipativity=failed (expected: Proposition 4" in capsys.readouterr().out
    strict = tmp_path / "says_holds.py"
    strict.write_text(plain.read_text().replace("expect = {}",
                                                'expect = {"midpoint": {"strict_dissipativity": "holds"}}'))
    assert main(["check", str(strict), *checks]) == 1
    assert "contradiction: midpoint strict_dissipativity: expected holds, found failed" in capsys.readouterr().out


def test_version_is_answered_without_loading_sympy_or_casadi():
    """``--version`` needs no sympy or CasADi (what makes it take seconds); measured by what is
    imported, not by a clock."""
    import subprocess
    import sys
    code = ("import sys\nfrom phverify.cli import main\ntry:\n    main(['--version'])\nexcept SystemExit:\n    pass\n"
            "print('sympy' in sys.modules, 'casadi' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "False False"


def test_a_check_leaves_no_hypothesis_folder_in_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    shutil.copy(CASES / "rlc_circuit.py", tmp_path)
    assert main(["check", "rlc_circuit.py", "--checks", "structure,energy,manifold,dissipativity", "--quiet",
                 "--scheme", "ddr"]) == 0
    assert not (tmp_path / ".hypothesis").exists()     # (where Hypothesis writes depends on what ran before)


def test_step_accepts_an_exact_rational(tmp_path):
    out = tmp_path / "r.json"
    assert main(["check", str(CASES / "rlc_circuit.py"), "--step", "1/2", "--json", str(out), "--report-dir",
                 str(tmp_path), *FAST]) == 0
    assert json.loads(out.read_text())["cases"][0]["step"] == "1/2"


def test_a_bad_path_is_refused_before_casadi_is_loaded(tmp_path):
    """Refusals answer fast because they come before the heavy imports (measured by what is
    imported, not by a clock)."""
    import subprocess
    import sys
    code = (f"import sys\nfrom phverify.cli import main\ncode = main(['check', {str(tmp_path / 'missing.py')!r}])\n"
            "print(code, 'casadi' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "2 False" and "does not exist" in out.stderr
