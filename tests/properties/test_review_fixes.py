"""Regression tests for defects found in review: a real counterexample against a sampled c stays a
failure; M = R^n is vacuous for a general H too; the horizon extension reaches the fit's window;
the registry's spec_of is not shadowed by the spec module."""
import threading
import types

import pytest
import sympy as sp

import phverify
import phverify.properties.strict_dissipativity as sd
from phverify.core.findings import Status
from phverify.properties import assumption_8
from phverify.properties.spec import SchemeContext
from phverify.properties.turnpike import _can_decide, planned_horizons


def _example_2_context():
    case = phverify.load_case("cases/paper_example_2.py")
    model = phverify.discretize(case.system, "ddr", case.step)
    box = phverify.core.region.Box.around([case.problem.x0, case.problem.xN], model.n)
    return SchemeContext(model, case.problem, box, 0)


def test_nothing_dissipated_off_m_against_a_sampled_c_is_a_failure_not_inconclusive(monkeypatch):
    ctx = _example_2_context()
    true = assumption_8.manifold_constant(ctx)
    sampled = true.__class__(true.c, False, true.region, "sampled", None, true.c)
    monkeypatch.setattr(sd, "manifold_constant", lambda ctx, region=None: sampled)
    violation = {"x0": [1.0, 0.5], "u": [0.0], "slack": -1.0}
    monkeypatch.setattr(sd, "sampled_search", lambda ctx, c: {"counterexample": dict(violation)})
    monkeypatch.setattr(sd, "_dissipation_and_distance", lambda ctx, ce: (0.0, 0.9))   # d = 0 at dist 0.9
    finding = sd._ddr(ctx)
    assert finding.status is Status.FAILED and finding.details["counterexample"]["x0"] == [1.0, 0.5]


@pytest.mark.slow
def test_a_lossless_general_hamiltonian_is_vacuous(tmp_path):
    x, p = sp.symbols("x p")
    system = phverify.PHSystem(states=(x, p), J=[[0, 1], [-1, 0]], R=[[0, 0], [0, 0]], H=x**2 / 2 + x**4 / 4 + p**2 / 2,
                               B=[[0], [1]])
    case = tmp_path / "lossless_duffing.py"
    case.write_text("import sympy as sp, phverify\nx, p = sp.symbols('x p')\n"
                    "system = phverify.PHSystem(states=(x, p), J=[[0, 1], [-1, 0]], R=[[0, 0], [0, 0]],\n"
                    "    H=x**2/2 + x**4/4 + p**2/2, B=[[0], [1]])\n")
    assert system.R == sp.zeros(2, 2)
    result = phverify.check(case, schemes=["ddr"], checks=["structure", "energy", "manifold", "dissipativity"])
    finding = result.finding("ddr", "strict_dissipativity")
    assert finding.status is Status.VACUOUS and finding.details["c"] == 0.0
    assert result.finding("ddr", "assumption_8").details["c"] == 0.0     # F = 0: c = 0, not 0/0


@pytest.mark.parametrize("given, added", [((2, 32), (64, 128)), ((10, 20), (40, 80, 160)), ((10, 20, 40, 80, 160), ())])
def test_extension_stops_only_where_the_growth_fit_can_decide(given, added):
    from phverify.examples import mass_spring_damper_chain
    model = phverify.discretize(mass_spring_damper_chain(2), "ddr", 1)      # far below the QP's memory budget
    ctx = types.SimpleNamespace(problem=types.SimpleNamespace(horizons=given), extend_horizons=True, model=model)
    horizons, extra = planned_horizons(ctx, needs_fit=True)
    assert tuple(extra) == added and _can_decide(list(horizons))


def test_spec_of_is_the_registry_lookup_even_after_the_spec_module_is_imported():
    import phverify.properties as properties
    import phverify.properties.spec  # noqa: F401
    assert properties.spec_of("assumption_1").name == "assumption_8"


def test_caught_leaves_stderr_alone_in_a_worker_thread_and_counts_an_unterminated_warning(capsys):
    import sys

    from phverify.run.solver_messages import caught
    seen = []

    def worker():
        before = sys.stderr
        with caught() as warnings:
            seen.append((sys.stderr is before, len(warnings)))

    thread = threading.Thread(target=worker)
    thread.start()
    thread.join()
    assert seen == [(True, 0)]
    with caught() as warnings:
        sys.stderr.write('CasADi - 2026-01-01 00:00:00 WARNING("lonely") [x.cpp:1]')
    assert warnings == {"lonely": 1} and "lonely" not in capsys.readouterr().err
