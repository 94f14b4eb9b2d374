"""CasADi's warnings are caught during a check and summarised once; other stderr output passes."""
import io
import sys

import casadi as ca

from phverify.run.solver_messages import caught, summary


def test_casadi_warnings_are_kept_and_other_lines_pass_through(monkeypatch):
    real = io.StringIO()
    monkeypatch.setattr(sys, "stderr", real)
    x = ca.SX.sym("x")
    solver = ca.nlpsol("s", "ipopt", {"x": x, "f": x**2, "g": ca.vertcat(x, x - 1)},
                       {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes"})
    with caught() as warnings:
        solver(lbg=0, ubg=0)           # 2 equality constraints, 1 variable: CasADi warns
        solver(lbg=0, ubg=0)
        print("  … progress line", file=sys.stderr)
    assert "CasADi" not in real.getvalue() and "progress line" in real.getvalue()
    (text, count), = warnings.items()
    assert "overconstrained" in text and count == 2
    assert summary(warnings).startswith("CasADi warned during this check") and "(2x)" in summary(warnings)
    assert summary(warnings.__class__()) is None
