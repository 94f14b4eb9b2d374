"""The closed-loop MPC check (phverify.properties.closed_loop, `phverify mpc`): the steady target
decided exactly against a steady state built here from a chosen input, the end-to-end verdicts on
the paper's Example 1 with the JSON contract, and one-line refusals of bad MPC input (exit 2,
nothing written)."""
import json
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from phverify import MPCProblem, discretize
from phverify.cli import main
from phverify.core.errors import DeclarationError
from phverify.core.region import Box
from phverify.properties.closed_loop import steady_target
from phverify.properties.spec import SchemeContext
from phverify.strategies import linear_ph_systems

ROOT = Path(__file__).resolve().parents[2]
CASES = ROOT / "cases"


@given(linear_ph_systems(n=st.integers(1, 3), m=st.integers(1, 2)), st.sampled_from(["ddr", "midpoint"]),
       st.lists(st.integers(-3, 3), min_size=2, max_size=2))
@settings(deadline=None, max_examples=15)
def test_a_steady_state_built_from_an_input_is_recognised_with_its_input(system, scheme, entries):
    model = discretize(system, scheme, 1)
    L, n, m = model.linear, model.n, model.m
    I_A = sp.eye(n) - L.A
    assume(I_A.det() != 0 and L.Bd.rank() == m)
    u_s = sp.Matrix([sp.Rational(v, 2) for v in entries[:m]])
    x_s = I_A.inv() * L.Bd * u_s                            # x_s = A x_s + Bd u_s, exactly
    mpc = MPCProblem(x0=(0,) * n, target=tuple(x_s), u_max=10)     # exact rationals stay exact
    ctx = SchemeContext(model, None, Box.around([], n), 0, mpc=mpc)
    target = steady_target(ctx, mpc)
    np.testing.assert_allclose(target.u, [float(v) for v in u_s], atol=1e-9)
    z = sp.Matrix.vstack(x_s, u_s)
    assert target.zero_cost == ((z.T * L.W * z)[0] == 0)
    off = tuple(v + 1 for v in x_s)                          # x_s + (1, ..., 1) is steady only if ...
    residual = I_A * sp.Matrix(off)
    if L.Bd.row_join(residual).rank() > L.Bd.rank():       # ... (I - A)(x_s + 1) lies in ran Bd
        with pytest.raises(DeclarationError, match="is not a steady state"):
            steady_target(ctx, MPCProblem(x0=(0,) * n, target=off, u_max=10))


@pytest.mark.slow
def test_example_1_mpc_report_json_and_verdicts(tmp_path):
    report_dir, out = tmp_path / "reports", tmp_path / "mpc.json"
    assert main(["mpc", str(CASES / "paper_example_1.py"), "--report-dir", str(report_dir), "--json", str(out),
                 "--horizons", "5,20", "--steps", "30", "--quiet"]) == 0
    assert (report_dir / "paper_example_1_mpc.md").is_file() and not (report_dir / "paper_example_1.md").exists()
    case = json.loads(out.read_text())["cases"][0]
    for scheme in ("ddr", "midpoint"):
        mpc = case["schemes"][scheme]["mpc"]
        assert mpc["horizons"] == [5, 20] and mpc["terminal"] == "none" and mpc["steps"] == 30
        for key in ("feasible", "closed_loop_costs", "open_loop_cost", "excess", "final_dist", "settled_dist",
                    "target_error", "trajectories", "rule", "status"):
            assert key in mpc, key
        assert all(mpc["feasible"]) and min(mpc["excess"]) >= -1e-6
        assert len(mpc["trajectories"]["20"]["x"]) == 31 and len(mpc["trajectories"]["20"]["u"]) == 30
        assert max(mpc["energy_identity_residuals"]) < 1e-10
    assert "observation" in case["schemes"]["midpoint"]["mpc"]          # Theorem 9 does not apply there
    assert "observation" not in case["schemes"]["ddr"]["mpc"]
    assert "turnpike" not in case["schemes"]["ddr"]                       # mpc runs no turnpike sweep


def _case(tmp_path, mpc_line: str, problem: str = "problem = phverify.TransitionProblem(x0=(1, 0), "
          "xN=(0, 0), u_max=5)") -> Path:
    path = tmp_path / "small.py"
    path.write_text("import phverify\n"
                    "system = phverify.PHSystem.from_matrices([[0, 1], [-1, 0]], [[0, 0], [0, 1]], [[1, 0], [0, 1]],"
                    " [[0], [1]])\n" + problem + "\n" + mpc_line + "\n")
    return path


@pytest.mark.parametrize(("mpc_line", "extra", "message"), [
    ("mpc = phverify.MPCProblem(x0=(1, 0), target=(1, 1))", [], "is not a steady state"),
    ("mpc = phverify.MPCProblem(x0=(1, 0), target=(0, 0), x_max=0.5)", [], "outside the state bound"),
    ("mpc = phverify.MPCProblem(x0=(1, 0), horizons=(0,))", [], "horizon 0 is not a positive integer"),
    ("mpc = phverify.MPCProblem(x0=(1, 0), steps=0)", [], "steps = 0 is not a positive integer"),
    ("mpc = phverify.MPCProblem(x0=(1, 0, 0))", [], "MPCProblem.x0 has 3 entries"),
    ("mpc = phverify.MPCProblem(x0=(1, 0), terminal='soft')", [], "is not a terminal condition"),
    ("mpc = phverify.MPCProblem(x0=(1, 0))", ["--steps", "0"], "steps = 0 is not a positive integer"),
    ("mpc = phverify.MPCProblem(x0=(1, 0))", ["--horizons", "0,5"], "--horizons"),
    ("", [], "declares no `mpc`"),
])
def test_bad_mpc_input_is_refused_in_one_line_and_writes_nothing(tmp_path, capsys, mpc_line, extra, message):
    path = _case(tmp_path, mpc_line)
    report_dir = tmp_path / "reports"
    code = main(["mpc", str(path), "--report-dir", str(report_dir), "--quiet", *extra])
    err = capsys.readouterr().err.strip()
    assert code == 2 and message in err and len(err.splitlines()) == 1, err
    assert not report_dir.exists() or not any(report_dir.glob("*.md"))


def test_an_mpc_loop_without_any_input_bound_is_refused(tmp_path, capsys):
    path = _case(tmp_path, "mpc = phverify.MPCProblem(x0=(1, 0))", problem="")
    assert main(["mpc", str(path), "--report-dir", str(tmp_path / "r"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "no input bound" in err and "u_max" in err
