"""phverify.check(), phverify.testing and the lazy package namespace."""
import subprocess
import sys
from pathlib import Path

import pytest

import phverify
from phverify.testing import assert_expected, assert_holds

CASES = Path(__file__).resolve().parents[2] / "cases"
CHEAP = ["structure", "energy", "manifold", "dissipativity"]


def test_check_returns_typed_findings():
    result = phverify.check(CASES / "paper_example_1.py", checks=CHEAP, seed=3)
    assert isinstance(result, phverify.CaseResult)
    assert result.exit_code == 0 and result.ok
    energy = result.finding("ddr", "energy_balance")
    assert isinstance(energy, phverify.Finding) and energy.status is phverify.Status.PROVED
    sd = result.finding("midpoint", "strict_dissipativity")
    assert sd.status is phverify.Status.FAILED and sd.details["counterexample"]["N"] == 1
    assert result.finding("ddr", "turnpike") is None   # not requested
    assert len(result.sha256) == 64


def test_check_accepts_a_loaded_case_and_a_string_of_checks():
    case = phverify.load_case(CASES / "rlc_circuit.py")
    result = phverify.check(case, schemes=["ddr"], checks="structure,energy")
    assert list(result.schemes) == ["ddr"] and result.finding("ddr", "invertibility").status.holds


def test_check_refuses_bad_arguments_with_the_fix():
    with pytest.raises(phverify.DeclarationError, match="unknown scheme 'rk4'.*subset of"):
        phverify.check(CASES / "rlc_circuit.py", schemes=["rk4"])
    with pytest.raises(phverify.DeclarationError, match="unknown check"):
        phverify.check(CASES / "rlc_circuit.py", checks=["speed"])
    with pytest.raises(phverify.DeclarationError, match="not a case file path"):
        phverify.check(42)


def test_requested_unsupported_scheme_raises_with_an_api_fix():
    with pytest.raises(phverify.UnsupportedError) as err:
        phverify.check(CASES / "paper_example_2.py", schemes=["midpoint"], checks=["structure"])
    message = str(err.value)
    assert "constant J and R" in message and "schemes=" in message and "leave 'midpoint' out" in message


def test_assert_holds_passes_and_fails_with_evidence():
    finding = assert_holds(CASES / "paper_example_1.py", "ddr", "energy_balance")
    assert finding.status is phverify.Status.PROVED
    with pytest.raises(AssertionError) as err:
        assert_holds(CASES / "paper_example_1.py", "midpoint", "strict_dissipativity")
    text = str(err.value)
    assert "failed" in text and "evidence: Proposition 4" in text and "counterexample:" in text


def test_assert_expected_honours_the_theory():
    result = phverify.check(CASES / "paper_example_1.py", checks=["structure", "energy", "dissipativity"])
    assert assert_expected(result, "midpoint", "strict_dissipativity").status is phverify.Status.FAILED


def test_import_is_light():
    code = "import sys, phverify; assert 'sympy' not in sys.modules and 'casadi' not in sys.modules; " \
           "print(phverify.__version__, phverify.PHSystem.__name__)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == [phverify.__version__, "PHSystem"]


def test_public_names_resolve():
    for name in phverify.__all__:
        assert getattr(phverify, name) is not None
    with pytest.raises(AttributeError):
        _ = phverify.no_such_name
