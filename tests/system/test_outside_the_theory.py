"""Newcomer-style systems outside the paper's setting, or with horizons the tool must repair:
each run exits 0 or 3 as the README's decision table says, with the statuses the theory gives
(docs/design.md, "Expectations and exit codes")."""
import json
import textwrap
from pathlib import Path

import pytest

from phverify.cli import main

CASES = Path(__file__).resolve().parents[2] / "cases"


def _run(tmp_path, name, source, *extra):
    case = tmp_path / f"{name}.py"
    case.write_text(textwrap.dedent(source))
    code = main(["check", str(case), "--report-dir", str(tmp_path / "rep"), "--json", str(tmp_path / "r.json"),
                 "--quiet", *extra])
    document = json.loads((tmp_path / "r.json").read_text())["cases"][0]
    return code, document, (tmp_path / "rep" / f"{name}.md").read_text()


def _status(document, scheme, prop):
    return document["schemes"][scheme][prop]["status"]


MOTOR = """
    import sympy as sp, phverify
    x1, x2 = sp.symbols("x1 x2")
    system = phverify.PHSystem(states=(x1, x2), J=[[0, 1], [-1, 0]], R=[[1, 0], [0, 2]], Q=[[1, 0], [0, 1]],
                               B=[[1, 0], [0, 1]])
    problem = phverify.TransitionProblem(x0=(1, 1), xN=(0.5, -0.5), u_max=20, horizons=(5, 10, 20, 40, 80))
"""

LC_TANK = """
    import sympy as sp, phverify
    q, p = sp.symbols("q p")
    system = phverify.PHSystem(states=(q, p), J=[[0, 1], [-1, 0]], R=[[0, 0], [0, 0]], Q=[[1, 0], [0, 1]],
                               B=[[1], [0]])
    problem = phverify.TransitionProblem(x0=(1, 0), xN=(0, 1), u_max=20, horizons=(5, 10, 20, 40, 80))
"""


@pytest.mark.slow
def test_damping_on_every_state_is_outside_assumption_8_not_a_contradiction(tmp_path):
    """R > 0: F(x) = 0 only at 0, so M = {0}, s = 0 (hand-derived: DF = R^(1/2) Q J_-^(-1) is invertible)."""
    code, doc, report = _run(tmp_path, "motor", MOTOR)
    assert code == 0
    a8 = doc["schemes"]["ddr"]["assumption_8"]
    assert a8["status"] == "not-applicable" and a8["s"] == 0 and "0 < s < n" in a8["evidence"]
    assert doc["contradictions"] == []
    sd = doc["schemes"]["ddr"]["strict_dissipativity"]
    assert sd["status"] == "proved" and "Theorem 9 does not apply" in sd["evidence"]
    assert "Theorem 9 (DDR strictly dissipative w.r.t. M): proved" not in report
    assert "Definition 2 (strict dissipativity), checked directly" in report
    assert doc["schemes"]["ddr"]["turnpike"]["observation"]        # Theorem 15 does not apply: not counted


@pytest.mark.slow
def test_a_lossless_system_is_vacuous_not_proved(tmp_path):
    """R = 0: F = 0, M = R^n, c = 0 and dist = 0 everywhere, so strict dissipativity and the turnpike are empty."""
    code, doc, _ = _run(tmp_path, "lc", LC_TANK)
    assert code == 0
    for scheme in ("ddr", "midpoint"):
        assert _status(doc, scheme, "assumption_8") == "not-applicable"
        assert _status(doc, scheme, "strict_dissipativity") == "vacuous"
    assert _status(doc, "ddr", "turnpike") == "vacuous"
    assert all(s == 0 for s in doc["schemes"]["ddr"]["turnpike"]["sum_dist2"])


@pytest.mark.slow
def test_a_linear_case_without_expect_reports_the_midpoint_turnpike_as_an_observation(tmp_path):
    source = f"""
        import phverify
        from pathlib import Path
        _case = phverify.load_case(Path({str(CASES / "paper_example_1.py")!r}))
        system, problem = _case.system, _case.problem
    """
    code, doc, _ = _run(tmp_path, "no_expect", source)
    assert code == 0
    tp = doc["schemes"]["midpoint"]["turnpike"]
    assert tp["status"] == "failed" and tp["expected_source"] == "observation" and "depends on u" in tp["observation"]
    ddr = doc["schemes"]["ddr"]["turnpike"]
    assert ddr["status"] == "passed" and "observation" not in ddr


@pytest.mark.slow
def test_a_horizon_too_short_to_reach_the_target_is_dropped_not_fatal(tmp_path, capsys):
    """N = 1 cannot reach x_N from x_0 whatever the input (one input, three states: the rank
    certificate modulo a prime decides before any solve); N = 20 ... 160 decide the verdict."""
    source = f"""
        import phverify
        from pathlib import Path
        system = phverify.load_case(Path({str(CASES / "paper_example_1.py")!r})).system
        problem = phverify.TransitionProblem(x0=(1, 1, 1), xN=(-1.2, -0.7, -1), u_max=5, horizons=(1, 20, 40, 80, 160))
    """
    code, doc, report = _run(tmp_path, "short", source)
    assert code == 0
    tp = doc["schemes"]["ddr"]["turnpike"]
    assert tp["status"] == "passed" and tp["horizons"] == [20, 40, 80, 160] and "1" in tp["unreachable"]
    assert "N = 1 was left out of the verdict" in report
    assert "modulo the prime" in tp["unreachable"]["1"] and "with any input" in tp["unreachable"]["1"]
    # no solver was built for N = 1 (it made CasADi warn "NLP is overconstrained" when one was), and
    # nothing of CasADi's reaches stderr raw
    assert "CasADi - " not in capsys.readouterr().err
    assert "overconstrained" not in report


@pytest.mark.slow
def test_too_few_horizons_are_extended_or_left_inconclusive_with_exact_horizons(tmp_path):
    """The midpoint's growth fit needs three horizons over 16x: 10, 20 get 40 ... 160 added; with
    --exact-horizons they stay and the verdict is inconclusive (exit 0: an observation) with the advice."""
    extended = _run(tmp_path, "ex1", (CASES / "paper_example_1.py").read_text(), "--horizons", "10,20")[1]
    tp = extended["schemes"]["midpoint"]["turnpike"]
    assert tp["horizons"] == [10, 20, 40, 80, 160] and tp["status"] == "failed"
    assert tp["evidence"].startswith("horizons extended to N = 40, 80, 160")
    exact = _run(tmp_path, "ex1", (CASES / "paper_example_1.py").read_text(), "--horizons", "10,20",
                 "--exact-horizons")[1]
    tp = exact["schemes"]["midpoint"]["turnpike"]
    assert tp["horizons"] == [10, 20] and tp["status"] == "inconclusive" and "give e.g. horizons=" in tp["evidence"]


def test_exit_codes_are_distinct_on_the_cli_the_json_and_the_api(tmp_path):
    import phverify
    inconclusive = ["--scheme", "ddr", "--checks", "turnpike", "--horizons", "5,10,20,40,80", "--timeout", "1e-9"]
    code, doc, report = _run(tmp_path, "timeout", (CASES / "paper_example_1.py").read_text(), *inconclusive)
    assert code == doc["exit_code"] == 3
    # no solve succeeded: the table shows no cost of an infeasible iterate, and no warning about it
    assert "— (no start succeeded)" in report and "which the energy balance forbids" not in report
    result = phverify.check(tmp_path / "timeout.py", schemes=["ddr"], checks=["turnpike"],
                            horizons=(5, 10, 20, 40, 80), timeout=1e-9)
    assert result.exit_code == 3 and not result.ok
    bad = tmp_path / "bad.py"
    bad.write_text("import phverify\nsystem = 3\n")
    assert main(["check", str(bad), "--report-dir", str(tmp_path / "rep"), "--quiet"]) == 2


def test_the_run_exit_code_is_the_most_severe_present():
    from phverify.run.pipeline import worst_exit
    assert worst_exit([0, 3, 1]) == 1 and worst_exit([3, 0]) == 3 and worst_exit([1, 2, 3]) == 2
    assert worst_exit([]) == 0


def test_a_target_outside_the_reachable_subspace_says_no_bound_helps(tmp_path, capsys):
    """J = 0, R = diag(1, 1, 0), B = e1: the third state is conserved (x3+ = x3, hand-derived), so
    x_N with x3 = 2 != x3(0) = 1 is out of reach whatever the input; Assumption 8 holds (s = 1), so
    Theorem 15 would apply and the missing verdict counts (exit 3). The advice must not be
    'raise u_max'."""
    source = """
        import sympy as sp, phverify
        x1, x2, x3 = sp.symbols("x1 x2 x3")
        system = phverify.PHSystem(states=(x1, x2, x3), J=sp.zeros(3, 3), R=sp.diag(1, 1, 0), Q=sp.eye(3),
                                   B=[[1], [0], [0]])
        problem = phverify.TransitionProblem(x0=(1, 1, 1), xN=(0, 0, 2), u_max=10, horizons=(5, 10, 20, 40, 80))
    """
    code, doc, _ = _run(tmp_path, "uncontrollable", source, "--scheme", "ddr")
    assert doc["schemes"]["ddr"]["assumption_8"]["s"] == 1
    assert code == 3
    tp = doc["schemes"]["ddr"]["turnpike"]
    assert tp["status"] == "inconclusive" and "outside the reachable subspace" in tp["evidence"]
    assert "no input bound helps" in tp["evidence"] and "raise u_max" not in tp["evidence"]
    assert "no input bound helps" in capsys.readouterr().err


@pytest.mark.slow
def test_a_scheme_that_cannot_reach_the_target_leaves_the_other_schemes_findings(tmp_path):
    """Example 1 with |u| <= 1.7: an LP shows x_N in reach of the DDR at every horizon and of the
    midpoint rule at none (its input enters through J_-^(-1) B). The DDR still decides; the
    midpoint's turnpike has no verdict, as an observation (Theorem 15 does not apply to it)."""
    source = f"""
        import phverify
        from pathlib import Path
        system = phverify.load_case(Path({str(CASES / "paper_example_1.py")!r})).system
        problem = phverify.TransitionProblem(x0=(1, 1, 1), xN=(-1.2, -0.7, -1), u_max=1.7,
                                             horizons=(10, 20, 40, 80, 160))
    """
    code, doc, _ = _run(tmp_path, "tight", source)
    assert code == 0
    assert doc["schemes"]["ddr"]["turnpike"]["status"] == "passed"
    assert doc["schemes"]["ddr"]["strict_dissipativity"]["status"] == "proved"
    mid = doc["schemes"]["midpoint"]["turnpike"]
    assert mid["status"] == "inconclusive" and "no horizon can reach x_N" in mid["evidence"]
    assert set(mid["unreachable"]) == {"10", "20", "40", "80", "160"} and mid["expected_source"] == "observation"


@pytest.mark.slow
def test_a_general_hamiltonian_with_three_short_horizons_gets_them_extended(tmp_path):
    """The Duffing oscillator (non-quadratic H: Theorem 15 is not proved for it, so the growth fit
    decides) with horizons 10, 20, 40: doublings 80, 160 are added and the finding decides."""
    code, doc, _ = _run(tmp_path, "duffing", (CASES / "duffing_oscillator.py").read_text(), "--horizons", "10,20,40")
    assert code == 0
    tp = doc["schemes"]["ddr"]["turnpike"]
    assert tp["horizons"] == [10, 20, 40, 80, 160] and tp["status"] in ("passed", "failed")
    assert tp["evidence"].startswith("horizons extended to N = 80, 160")
