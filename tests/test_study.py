"""phverify study: step parsing, the JSON contract, M_h -> M_0 as h -> 0, the exact scheme's costs
under step halving, and identical results sequentially and with --jobs 2."""
import json

import numpy as np
import pytest
import sympy as sp

from phverify.cli import main
from phverify.errors import DeclarationError
from phverify.study import horizon, parse_steps, run_study

CASE = "cases/paper_example_1.py"
KEYS = {"scheme", "step", "T", "N", "params", "cost", "weighted_sum", "weighted_sum_M0", "c",
        "strict_dissipativity", "manifold"}


def test_parse_steps_exact():
    assert parse_steps("1, 1/2,0.1") == [("1", 1), ("1/2", sp.Rational(1, 2)), ("0.1", sp.Rational(1, 10))]
    for bad in ("0", "-1", "x", ""):
        with pytest.raises(DeclarationError):
            parse_steps(bad)
    assert horizon("10", sp.Rational(1, 10)) == 100 and horizon("1", sp.Rational(2, 3)) == 2


@pytest.fixture(scope="module")
def study():
    return run_study(CASE, "1,1/2,1/10,1/100", "10,20,40")["study"]


def test_rows_and_contract(study):
    rows = study["rows"]
    assert len(rows) == 3 * 4 * 3
    assert all(KEYS <= set(r) for r in rows)
    assert all(r["success"] for r in rows)
    assert {r["step"] for r in rows} == {"1", "1/2", "1/10", "1/100"}
    status = {r["scheme"]: set() for r in rows}
    for r in rows:
        status[r["scheme"]].add(r["strict_dissipativity"])
    assert status == {"ddr": {"proved"}, "midpoint": {"failed"}, "exact": {"passed"}}   # never "proved" for exact
    one = [r for r in rows if r["scheme"] == "ddr" and r["step"] == "1"][0]
    assert one["manifold"] == ["p1 - p2 + q = 0"]                                         # the paper's M at h = 1
    assert one["strict_dissipativity_detail"]["c2"] == "12/25"


def test_manifold_tends_to_M0(study):
    """Example 1: M_h = {h^-1 (p1 - p2) + q = 0} for DDR and midpoint tends to M_0 = {p1 = p2}; the exact
    scheme's M_h is M_0 at every h."""
    for scheme in ("ddr", "midpoint"):
        angles = [next(r["angle_to_M0_deg"] for r in study["rows"] if r["scheme"] == scheme and r["step"] == s)
                  for s in ("1", "1/2", "1/10", "1/100")]
        assert all(a > b for a, b in zip(angles, angles[1:])) and angles[-1] < 0.5
        # hand-derived: angle between normals (1,-1,h) and (1,-1,0) is atan(h / sqrt 2)
        for a, h in zip(angles, (1, 0.5, 0.1, 0.01)):
            assert a == pytest.approx(np.degrees(np.arctan(h / np.sqrt(2))), rel=1e-9)
    assert all(r["angle_to_M0_deg"] < 1e-8 for r in study["rows"] if r["scheme"] == "exact")


def test_exact_costs_do_not_increase_when_the_step_is_halved(study):
    """Inputs held on [kh, (k+1)h] are also held on the halves, so the exact scheme's optimal cost at
    h/2 is at most that at h (same T)."""
    for T in ("10", "20", "40"):
        costs = {r["step"]: r["cost"] for r in study["rows"] if r["scheme"] == "exact" and r["T"] == T}
        assert costs["1/2"] <= costs["1"] * (1 + 1e-9)
        assert costs["1/100"] <= costs["1/10"] * (1 + 1e-9)   # 1/100 refines 1/10


def test_sequential_equals_jobs_2(tmp_path, capsys):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    args = [CASE, "--steps", "1,1/2,1/10,1/100", "--times", "10,20"]
    assert main(["study", *args, "--json", str(a), "--report-dir", str(tmp_path / "ra")]) == 0
    assert main(["study", *args, "--json", str(b), "--report-dir", str(tmp_path / "rb"), "--jobs", "2"]) == 0
    assert a.read_text() == b.read_text()
    assert (tmp_path / "ra" / "paper_example_1_study.md").read_text() == \
        (tmp_path / "rb" / "paper_example_1_study.md").read_text()
    doc = json.loads(a.read_text())
    assert doc["study"]["case"] == "paper_example_1" and len(doc["study"]["rows"]) == 3 * 4 * 2
    text = (tmp_path / "ra" / "paper_example_1_study.md").read_text()
    assert "**midpoint**: not strictly dissipative" in text and "**ddr**: strictly dissipative" in text


def test_scheme_subset_and_bad_scheme(tmp_path, capsys):
    out = tmp_path / "s.json"
    assert main(["study", CASE, "--steps", "1", "--times", "10", "--schemes", "exact",
                 "--json", str(out), "--report-dir", str(tmp_path)]) == 0
    assert {r["scheme"] for r in json.loads(out.read_text())["study"]["rows"]} == {"exact"}
    assert main(["study", CASE, "--steps", "1", "--schemes", "euler", "--report-dir", str(tmp_path)]) == 2
    assert main(["study", CASE, "--steps", "1/0", "--report-dir", str(tmp_path)]) == 2


def test_nonlinear_case_is_refused(tmp_path, capsys):
    assert main(["study", "cases/paper_example_2.py", "--steps", "1", "--report-dir", str(tmp_path)]) == 2
    assert "handles linear cases" in capsys.readouterr().err
