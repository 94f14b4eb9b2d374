"""Trustworthy under bad input: every malformed case in tests/malformed/ is refused with
exit code 2 and exactly one line on stderr that names the problem and the fix, without a
traceback, without writing a report and without touching an earlier report of that case.
"""
import shutil
from pathlib import Path

import pytest

from phverify.cli import main
from phverify.core.errors import PHVerifyError

HERE = Path(__file__).resolve().parents[1]
MALFORMED = HERE / "malformed"
CASES = HERE.parent / "cases"
FAST = ["--checks", "structure,energy"]

# file -> fragment the one-line message must contain (it names the problem)
EXPECTED = {
    # pH structure
    "j_not_skew.py": "J is not skew-symmetric: J[0,1] + J[1,0] = 2",
    "j_nearly_skew.py": "J is not skew-symmetric: J[0,1] + J[1,0] = 1/1000",
    "j_nonzero_diagonal.py": "J is not skew-symmetric: J[0,0] = 1, expected 0",
    "r_not_symmetric.py": "R is not symmetric: R[0,1] - R[1,0] = 1",
    "r_indefinite.py": "R is not positive semidefinite",
    "r_indefinite_state.py": "R(x) is not positive semidefinite at x = (-",
    "q_singular.py": "Q is not positive definite: leading principal minor 2 = 0 (Q is singular)",
    "q_indefinite.py": "Q is not positive definite: leading principal minor 2 = -1 (Q is indefinite",
    "q_state_dependent.py": "Q depends on the state: Q[0,0] = x1**2 + 1",
    "b_state_dependent.py": "B depends on the state: B[0,0] = x1",
    "b_dependent_columns.py": "B has 2 columns but rank 1: its columns are linearly dependent",
    "h_not_smooth.py": "contains a non-smooth function",
    "q_and_h.py": "give exactly one of Q=",
    "r_sqrt_not_factor.py": "R_sqrt is not a factor of R",
    # shapes, symbols, params
    "shape_mismatch.py": "R has 3 rows, expected 2 (one per state)",
    "free_symbol.py": "J[0,1] = k contains the symbol k, which is neither a state nor a param",
    "param_without_value.py": "param k has no value",
    # the case file itself
    "no_system.py": "no_system.py defines no `system`",
    "system_wrong_type.py": "`system` is a dict, not a phverify.PHSystem",
    "problem_wrong_type.py": "`problem` is a tuple, not a phverify.TransitionProblem",
    "syntax_error.py": "syntax_error.py:11: syntax error",
    "raises.py": "the case file raised ZeroDivisionError: division by zero",
    "raises_multiline.py": "the case file raised ValueError: first line second line",
    "calls_exit.py": "the case file called sys.exit(3)",
    "step_zero.py": "step h = 0 must be a positive number",
    "expect_unknown_scheme.py": "expect names the unknown scheme 'leapfrog'",
    # the transition problem
    "x0_wrong_length.py": "problem.x0 has 3 entries, the system has 2 states",
    "xN_wrong_length.py": "problem.xN has 1 entry, the system has 2 states",
    "horizon_nonpositive.py": "horizon 0 is not a positive integer",
    "horizon_noninteger.py": "horizon 10.5 is not a positive integer",
    "u_max_zero.py": "u_max = 0 must be a positive number",
    "u_max_infinite.py": "u_max = inf is not a finite bound",
    "x0_nan.py": "x0[0] = nan is not a finite number",
    # expressions undefined where the problem evaluates them
    "j_undefined_at_x0.py": "J[0,1] = 1/x1 is undefined at x0 = (0, 1)",
    "r_undefined_at_xN.py": "R[0,0] = x1**(-2) is undefined at xN = (0, 2)",
    "r_sqrt_undefined_at_x0.py": "R_sqrt[0,0] = sqrt(x1) is not real at x0 = (-1, 1)",
    # the typical typos of a new user
    "typo_j_one_row.py": "J is one row of 4 entries, expected 2 rows of 2",
    "typo_j_extra_brackets.py": "J has one pair of brackets too many",
    "typo_j_trailing_bracket.py": "typo_j_trailing_bracket.py:9: syntax error: closing parenthesis ']'",
    "typo_state_undeclared.py": "contains the symbol x3, which is neither a state nor a param",
    "typo_state_missing.py": "J/R/Q are 3x3 but states declares 2 states",
    "typo_b_scalar.py": "B = 1 is a number, expected a 2xm matrix",
    "typo_states_strings.py": "states contains 'x1', which is not a sympy symbol",
    "x0_string.py": "x0 = '1, 2' is not a sequence of numbers",
    "u_max_negative.py": "u_max = -10 must be a positive number",
}

# for the typos the fix hint itself must say what to do
FIX = {
    "typo_j_one_row.py": "split it into rows: J=[[a, b], [c, d]]",
    "typo_j_extra_brackets.py": "remove the outer brackets",
    "typo_j_trailing_bracket.py": "fix the Python syntax",
    "typo_state_undeclared.py": "add x3 to states or give its value with params=",
    "typo_state_missing.py": "add the missing state to states",
    "typo_b_scalar.py": "B=[[a], [b]]",
    "typo_states_strings.py": "sympy.symbols(",
    "x0_string.py": "x0=(1.0, 2.0, ...)",
    "u_max_negative.py": "give u_max > 0",
    "free_symbol.py": "params={k: value}",
    "param_without_value.py": "params={k: 1}",
    "j_undefined_at_x0.py": "move x0 away",
}


def assert_one_line_refusal(err: str, fragment: str) -> str:
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got {lines!r}"
    line = lines[0]
    assert line.startswith("phverify: error: ")
    assert fragment in line, line
    problem, sep, fix = line.partition("; ")
    assert sep and fix.strip(), f"no fix hint after '; ' in {line!r}"
    return line


def test_corpus_is_indexed():
    files = {p.name for p in MALFORMED.glob("*.py")}
    assert files == set(EXPECTED), (files ^ set(EXPECTED))
    assert len(files) >= 22
    assert set(FIX) <= set(EXPECTED)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_malformed_case_is_refused(name, tmp_path, capsys):
    reports = tmp_path / "reports"
    reports.mkdir()
    stem = Path(name).stem
    earlier = reports / f"{stem}.md"
    earlier_bytes = f"# {stem}\n\nan earlier report, written by a previous good run\n".encode()
    earlier.write_bytes(earlier_bytes)
    code = main(["check", str(MALFORMED / name), "--report-dir", str(reports), *FAST])
    captured = capsys.readouterr()
    assert code == 2
    line = assert_one_line_refusal(captured.err, EXPECTED[name])
    if name in FIX:
        assert FIX[name] in line.partition("; ")[2], line
    assert earlier.read_bytes() == earlier_bytes
    assert sorted(p.name for p in reports.iterdir()) == [f"{stem}.md"]   # nothing else written
    assert "Traceback" not in captured.out


def test_missing_path_is_refused(tmp_path, capsys):
    code = main(["check", str(tmp_path / "no_such_case.py"), "--report-dir", str(tmp_path / "r"), *FAST])
    assert code == 2
    assert_one_line_refusal(capsys.readouterr().err, "no_such_case.py does not exist")
    assert not (tmp_path / "r").exists()


def test_folder_without_cases_is_refused(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "notes.txt").write_text("not a case")
    code = main(["check", str(empty), "--report-dir", str(tmp_path / "r"), *FAST])
    assert code == 2
    assert_one_line_refusal(capsys.readouterr().err, "holds no case files (*.py)")
    assert not (tmp_path / "r").exists()


def test_good_case_still_reported_beside_a_bad_one(tmp_path, capsys):
    folder = tmp_path / "cases"
    folder.mkdir()
    shutil.copy(CASES / "rlc_circuit.py", folder / "rlc_circuit.py")
    shutil.copy(MALFORMED / "typo_b_scalar.py", folder / "typo_b_scalar.py")
    reports = tmp_path / "reports"
    code = main(["check", str(folder), "--report-dir", str(reports), "--quiet", *FAST])
    captured = capsys.readouterr()
    assert code == 2
    assert_one_line_refusal(captured.err, "typo_b_scalar.py: B = 1 is a number")
    assert (reports / "rlc_circuit.md").stat().st_size > 0
    assert not (reports / "typo_b_scalar.md").exists()
    assert "rlc_circuit: exit 0" in captured.out


def test_unexpected_exception_is_one_line_exit_two(tmp_path, capsys, monkeypatch):
    import phverify.run.pipeline

    def broken(case, options):
        raise RuntimeError("boom\nsecond line")

    monkeypatch.setattr(phverify.run.pipeline, "analyse_case", broken)
    code = main(["check", str(CASES / "rlc_circuit.py"), "--report-dir", str(tmp_path), *FAST])
    assert code == 2
    line = assert_one_line_refusal(capsys.readouterr().err, "internal error RuntimeError: boom second line")
    assert "--debug" in line
    assert not (tmp_path / "rlc_circuit.md").exists()


def test_debug_lets_the_exception_through(tmp_path):
    with pytest.raises(PHVerifyError, match="J is not skew-symmetric"):
        main(["check", str(MALFORMED / "j_not_skew.py"), "--report-dir", str(tmp_path), "--debug", *FAST])
    with pytest.raises(PHVerifyError, match="does not exist"):
        main(["check", str(tmp_path / "missing.py"), "--report-dir", str(tmp_path), "--debug"])


def test_crash_while_writing_the_report_keeps_the_earlier_one(tmp_path, capsys, monkeypatch):
    import phverify.report.markdown

    def broken(*args, **kwargs):
        raise KeyError("figure")

    monkeypatch.setattr(phverify.report.markdown, "render", broken)
    earlier = tmp_path / "rlc_circuit.md"
    earlier.write_bytes(b"earlier report\n")
    code = main(["check", str(CASES / "rlc_circuit.py"), "--report-dir", str(tmp_path), "--quiet", *FAST])
    assert code == 2
    assert_one_line_refusal(capsys.readouterr().err, "rlc_circuit.py: internal error KeyError")
    assert earlier.read_bytes() == b"earlier report\n"
