"""The pytest plugin (``pytest --phverify PATH``), run through pytest's own pytester on
small cases in temporary folders."""
import pytest

import phverify.api  # noqa: F401

# imported before pytester's inline runs: they restore sys.modules afterwards, and numpy
# cannot be imported twice in one process
import phverify.properties.registry  # noqa: F401  (every property module, with what they import)
import phverify.pytest_plugin  # noqa: F401
import phverify.run.pipeline  # noqa: F401
import phverify.testing  # noqa: F401
from phverify.templates import template_text

pytest_plugins = ["pytester"]

# restricted to the cheap groups where the item semantics allow it
CHEAP = ["--phverify-checks", "structure,energy,manifold,dissipativity"]


def _case(expect: str | None = None, horizons=(10, 20, 40)) -> str:
    from pathlib import Path
    text = template_text(Path("small_case.py")).replace("horizons=(10, 20, 40, 80, 160)", f"horizons={tuple(horizons)}")
    if expect is not None:
        text = text.replace('expect = {"midpoint": {"turnpike": "failed"}}', f"expect = {expect}")
    return text


@pytest.fixture
def folder(pytester):
    cases = pytester.mkdir("cases")
    (cases / "small_case.py").write_text(_case())
    (cases / "helper.py").write_text("HELPER = 1\n")   # defines no system: not a case
    return cases


def _ids(result) -> list[str]:
    return [line.strip() for line in result.outlines if "::" in line and line.strip().startswith("cases/")]


def test_items_are_case_scheme_property(pytester, folder):
    result = pytester.runpytest("--phverify", str(folder), "--collect-only", "-q")
    ids = _ids(result)
    assert "cases/small_case.py::ddr::turnpike" in ids
    assert "cases/small_case.py::midpoint::strict_dissipativity" in ids
    assert "cases/small_case.py::structure" in ids
    assert not any("helper" in i for i in ids)
    from phverify.properties import DEFAULT_GROUPS, REGISTRY
    assert len(ids) == 1 + 2 * sum(1 for p in REGISTRY if p.group in DEFAULT_GROUPS)   # mpc only when asked for
    assert not any(i.endswith("::mpc") for i in ids)


def test_k_selects_by_property_and_scheme(pytester, folder):
    turnpike = _ids(pytester.runpytest("--phverify", str(folder), "--collect-only", "-q", "-k", "turnpike"))
    assert sorted(turnpike) == ["cases/small_case.py::ddr::turnpike", "cases/small_case.py::midpoint::turnpike"]
    ddr = _ids(pytester.runpytest("--phverify", str(folder), "--collect-only", "-q", "-k", "ddr and not turnpike"))
    assert ddr and all("::ddr::" in i and not i.endswith("turnpike") for i in ddr)
    assert "cases/small_case.py::ddr::energy_balance" in ddr


def test_theory_expected_failure_is_xfail_and_exit_zero(pytester, folder):
    from phverify.properties import REGISTRY
    result = pytester.runpytest("--phverify", str(folder), *CHEAP, "-rx")
    cheap = [p for p in REGISTRY if p.group not in ("turnpike", "mpc")]
    result.assert_outcomes(passed=1 + 2 * len(cheap) - 1, xfailed=1)
    assert result.ret == 0
    result.stdout.fnmatch_lines(["*XFAIL*midpoint::strict_dissipativity*Proposition 4*"])


def test_expect_overrides_and_failure_shows_evidence_and_counterexample(pytester):
    cases = pytester.mkdir("cases")
    (cases / "override.py").write_text(_case('{"midpoint": {"strict_dissipativity": "holds"}}'))
    result = pytester.runpytest("--phverify", str(cases), "--phverify-checks", "structure,energy,dissipativity",
                                "-k", "midpoint and strict")
    result.assert_outcomes(failed=1)
    assert result.ret == 1
    out = result.stdout.str()
    assert "override: midpoint strict_dissipativity: failed (expected holds, from the case)" in out
    assert "evidence: Proposition 4 counterexample" in out
    assert "counterexample: {" in out and '"x0"' in out and '"u"' in out and '"xN"' in out


def test_case_expect_failed_is_xfail(pytester):
    cases = pytester.mkdir("cases")
    (cases / "turn.py").write_text(_case(horizons=(5, 10, 20, 40, 80)))
    result = pytester.runpytest("--phverify", str(cases), "--phverify-scheme", "midpoint", "-k", "turnpike", "-rx")
    result.assert_outcomes(xfailed=1)
    result.stdout.fnmatch_lines(["*XFAIL*midpoint::turnpike*expected failed (case)*"])


def test_x_stops_at_first_failure(pytester):
    cases = pytester.mkdir("cases")
    (cases / "a_wrong.py").write_text(_case('{"ddr": {"energy_balance": "failed", "invertibility": "failed"}}'))
    result = pytester.runpytest("--phverify", str(cases), "--phverify-checks", "structure,energy", "-x")
    result.assert_outcomes(failed=1, passed=1)   # structure passes, then ddr::invertibility fails and -x stops
    assert result.ret == 1


def test_bad_case_is_a_collection_error(pytester):
    cases = pytester.mkdir("cases")
    (cases / "bad.py").write_text(_case().replace("J=[[0, 1],\n       [-1, 0]]", "J=[[0, 1],\n       [1, 0]]"))
    result = pytester.runpytest("--phverify", str(cases))
    assert result.ret == pytest.ExitCode.INTERRUPTED
    result.stdout.fnmatch_lines(["*phverify: bad.py*skew-symmetric*"])
    assert "Traceback" not in result.stdout.str()


def test_ini_paths_for_a_bare_flag(pytester, folder):
    pytester.makeini("[pytest]\nphverify_paths = cases\n")
    ids = _ids(pytester.runpytest("--phverify", "--collect-only", "-q", "-k", "ddr and energy"))
    assert ids == ["cases/small_case.py::ddr::energy_balance"]


@pytest.mark.slow
def test_no_effect_without_the_flag(pytester, folder):
    pytester.makepyfile(test_light="""
        import sys
        def test_light():
            assert "sympy" not in sys.modules and "casadi" not in sys.modules
    """)
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    result.assert_outcomes(passed=1)
    assert "small_case" not in result.stdout.str()


def test_phverify_only_drops_other_tests(pytester, folder):
    pytester.makepyfile(test_other="def test_other():\n    pass\n")
    ids = pytester.runpytest("--phverify", str(folder), "--phverify-only", "--collect-only", "-q").outlines
    assert not any("test_other" in line for line in ids)
    assert any("small_case.py::ddr::turnpike" in line for line in ids)


def test_a_skipped_item_is_reported_at_its_case_file(pytester):
    """A scheme that cannot analyse the case skips its items; the skip names the case file, not a
    line inside the plugin."""
    cases = pytester.mkdir("cases")
    (cases / "nonlinear.py").write_text(
        "import sympy as sp, phverify\n"
        "x1, x2 = sp.symbols('x1 x2')\n"
        "system = phverify.PHSystem(states=(x1, x2), J=[[0, 1], [-1, 0]], R=[[1 + x1**2, 0], [0, 0]],\n"
        "                           Q=[[1, 0], [0, 1]], B=[[1], [0]])\n")
    result = pytester.runpytest("--phverify", str(cases), "--phverify-checks", "structure,energy", "-rs")
    skips = [line for line in result.outlines if line.startswith("SKIPPED")]
    assert skips and all("nonlinear.py" in line and "phverify/" not in line.split(":")[0] for line in skips), skips
