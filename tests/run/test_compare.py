"""The scheme comparison (phverify.run.compare, `phverify compare`): principal angles against
hand-computed ones, and the comparison of the paper's Example 1 end to end (every available
scheme gets a row; each cell is the status of that scheme's finding)."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from phverify.cli import main
from phverify.run.compare import principal_angle

CASES = Path(__file__).resolve().parents[2] / "cases"


def test_principal_angles_of_hand_computed_subspaces():
    # ker [0 0 1] = the x-y plane; ker [1 0 0] = the y-z plane: they meet in the y axis, at 90 degrees
    assert principal_angle([[0, 0, 1]], [[1, 0, 0]], 3) == pytest.approx(math.pi / 2)
    # the x axis (ker of [0 1 0; 0 0 1]) inside the x-y plane: angle 0
    assert principal_angle([[0, 1, 0], [0, 0, 1]], [[0, 0, 1]], 3) == pytest.approx(0.0, abs=1e-15)
    # the lines spanned by (1, 0) and (1, 1) in the plane: 45 degrees
    assert principal_angle([[0, 1]], [[1, -1]], 2) == pytest.approx(math.pi / 4)
    # a 30-degree tilt of a line in R^2
    t = math.pi / 6
    assert principal_angle([[-math.sin(t), math.cos(t)]], [[0, 1]], 2) == pytest.approx(t)
    assert principal_angle(None, [[0, 1]], 2) is None
    assert principal_angle(np.zeros((0, 2)), [[0, 1]], 2) == pytest.approx(0.0)   # a line lies inside R^2
    assert principal_angle(np.eye(2), [[0, 1]], 2) == pytest.approx(math.pi / 2)     # {0} vs a line: by convention


@pytest.mark.slow
def test_compare_example_1_has_one_row_per_available_scheme(tmp_path):
    from phverify.schemes import AVAILABLE
    out = tmp_path / "c.json"
    assert main(["compare", str(CASES / "paper_example_1.py"), "--report-dir", str(tmp_path), "--json", str(out),
                 "--quiet"]) == 0
    assert (tmp_path / "paper_example_1_compare.md").is_file()
    case = json.loads(out.read_text())["cases"][0]
    rows = {row["scheme"]: row for row in case["comparison"]}
    assert set(rows) == set(AVAILABLE)
    for scheme, row in rows.items():
        assert row["analysed"]
        finding = case["schemes"][scheme]["strict_dissipativity"]
        assert row["strict_dissipativity"].split(" ")[0] == finding["status"]
    assert rows["ddr"]["strict_dissipativity"] == "proved"
    assert rows["euler"]["energy_balance"].startswith("failed")
    exact = rows["ddr"]["exact_cost"]
    assert exact is not None and all(row["exact_cost"] == exact for row in rows.values())


def test_a_failed_longest_horizon_gives_no_cost_the_longest_solved_one_does():
    """The cost column is the best optimum of the longest horizon that was solved: an unsuccessful
    solve's objective (e.g. IPOPT's last iterate after Infeasible_Problem_Detected) is no cost."""
    from types import SimpleNamespace

    from phverify.core.findings import Finding, Status
    from phverify.properties.turnpike import HorizonResult, TurnpikeSweep
    from phverify.run.case import load_case
    from phverify.run.compare import comparison

    def horizon(N, success, cost):
        return HorizonResult(N, SimpleNamespace(best=SimpleNamespace(success=success, cost=cost)))

    case = load_case(CASES / "paper_example_1.py")
    sweep = TurnpikeSweep([horizon(10, True, 1.5), horizon(20, True, 1.25), horizon(40, False, 9e4)],
                          None, None, None, None)
    finding = Finding("turnpike", Status.INCONCLUSIVE, "the last horizon failed", payload=sweep)
    scheme = SimpleNamespace(unsupported=None, model=SimpleNamespace(linear=None, step=1), findings=[finding])
    result = SimpleNamespace(case=case, schemes={"ddr": scheme})
    asked = []
    row, = comparison(result, lambda N: (asked.append(N), (None, None))[1])
    assert (row.horizon, row.cost, asked) == (20, 1.25, [20])
    sweep.results[:] = [horizon(40, False, 9e4)]
    row, = comparison(result, lambda N: (None, None))
    assert row.cost is None and row.horizon == 40
