"""Same case, same seed -> identical results (issue 5), except the marked run section."""
import json
import re
from pathlib import Path

import numpy as np
import pytest

import phverify
from phverify.cli import main
from phverify.numeric.compile import CompiledModel
from phverify.numeric.geometry import derive_manifold
from phverify.ocp.starts import manifold_bridge, rest_point
from phverify.ocp.transcription import TransitionOCP

CASES = Path(__file__).resolve().parents[2] / "cases"


def _run(tmp_path, name):
    out = tmp_path / name
    code = main(["check", str(CASES / "paper_example_1.py"), "--seed", "7", "--quiet",
                 "--report-dir", str(out), "--json", str(out / "r.json")])
    doc = json.loads((out / "r.json").read_text())
    for case in doc["cases"]:
        case.pop("run")
    markdown = (out / "paper_example_1.md").read_text()
    markdown = markdown.split("## Run (the only section that varies between identical runs)")[0]
    figures = {p.name: p.read_bytes() for p in (out / "paper_example_1").glob("*.png")}
    return code, doc, markdown, figures


@pytest.mark.slow
def test_two_runs_with_the_same_seed_agree(tmp_path):
    a, b = _run(tmp_path, "a"), _run(tmp_path, "b")
    assert a[0] == b[0] == 0
    assert a[1] == b[1]
    assert a[2] == b[2]
    assert a[3].keys() == b[3].keys() and a[3]  # figures exist
    assert a[3] == b[3]


def test_unreachable_target_is_inconclusive_with_the_reason(tmp_path, capsys):
    case = tmp_path / "unreachable.py"
    case.write_text(
        "import sympy as sp, phverify\n"
        "p1, p2, q = sp.symbols('p1 p2 q')\n"
        "system = phverify.PHSystem(states=(p1, p2, q), J=[[0, 0, 1], [0, 0, -1], [-1, 1, 0]],\n"
        "    R=[[1, -1, 0], [-1, 1, 0], [0, 0, 0]], Q=sp.eye(3), B=[[1], [0], [0]])\n"
        "problem = phverify.TransitionProblem(x0=(1, 1, 1), xN=(-100, -70, -100), u_max=0.5, horizons=(5, 10))\n")
    code = main(["check", str(case), "--report-dir", str(tmp_path / "rep"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 3                 # analysed (every other finding stands); the turnpike has no verdict
    assert len(err) == 1 and "cannot be reached" in err[0] and "raise u_max" in err[0]
    report = (tmp_path / "rep" / "unreachable.md").read_text()
    assert "no horizon can reach x_N" in report and "strict_dissipativity" in report


def test_small_step_trajectory_approaches_the_continuous_time_turnpike():
    """Example 2 with h = 1/10 and N = 100 (T = 10): the DDR manifold {2 x1 + h x2 = 0} is close
    to the continuous-time {x1 = 0}, and the optimal x1 goes from 2 to near 0, stays, and ends at 1."""
    case = phverify.load_case(CASES / "paper_example_2_small_step.py")
    model = phverify.discretize(case.system, "ddr", case.step)
    M = derive_manifold(model)
    ocp = TransitionOCP(CompiledModel(model), case.problem, 100)
    sol = ocp.solve(manifold_bridge(ocp.N, ocp.x0, ocp.xN, ocp.m, rest_point(ocp.x0, M.project)))
    assert sol.success
    middle = sol.x[10:90, 0]
    assert np.all(np.abs(middle) < 0.1)          # x1 near 0 (on M_h: x1 = -h x2 / 2 ~ -0.05)
    assert sol.x[0, 0] == 2 and abs(sol.x[-1, 0] - 1) < 1e-9
    assert re.fullmatch(r"20\*x1 \+ x2", M.equation_strings()[0])


def _folder_run(tmp_path, name, *flags):
    out = tmp_path / name
    code = main(["check", str(tmp_path / "cases"), "--quiet", "--report-dir", str(out), "--json", str(out / "r.json"),
                 *flags])
    doc = json.loads((out / "r.json").read_text())
    doc.pop("run", None)
    for case in doc["cases"]:
        case.pop("run")
    texts = {p.name: p.read_text().split("## Run (the only section")[0] for p in out.glob("*.md")}
    figures = {p.relative_to(out).as_posix(): p.read_bytes() for p in out.rglob("*.png")}
    return code, doc, texts, figures


@pytest.mark.slow
def test_check_with_two_jobs_equals_sequential(tmp_path):
    """Issue 10: `phverify check cases/ --jobs 2` gives the same JSON, Markdown (outside the run
    section), index and figures as a sequential run; duffing_oscillator has a curved M whose nearest
    points come from IPOPT, the part most sensitive to a process's state."""
    (tmp_path / "cases").mkdir()
    for name in ("paper_example_1.py", "duffing_oscillator.py"):
        (tmp_path / "cases" / name).write_text((CASES / name).read_text())
    sequential, parallel = _folder_run(tmp_path, "seq"), _folder_run(tmp_path, "par", "--jobs", "2")
    assert sequential[0] == parallel[0] == 0
    assert [c["name"] for c in sequential[1]["cases"]] == ["duffing_oscillator", "paper_example_1"]
    assert sequential[1] == parallel[1]
    assert sequential[2] == parallel[2] and "index.md" in sequential[2]
    assert sequential[3] == parallel[3] and sequential[3]


def test_a_worker_in_another_directory_reads_and_writes_where_the_client_is(tmp_path, monkeypatch):
    """A Dask worker may run in another working directory: relative case paths and report folders are
    resolved against the client's directory (CheckSettings.cwd), and the case is reported as written."""
    from phverify.cli import CheckSettings, check_case_file
    client = Path.cwd()
    from phverify.run.options import Options
    settings = CheckSettings(Options.build(schemes=("ddr",), checks=("structure", "energy")),
                             report_dir="rep_rel", cwd=str(tmp_path), progress_lines=False, debug=True)
    (tmp_path / "cases").mkdir()
    (tmp_path / "cases" / "paper_example_1.py").write_text((CASES / "paper_example_1.py").read_text())
    elsewhere = tmp_path / "worker"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    outcome = check_case_file(Path("cases/paper_example_1.py"), settings)
    assert outcome.exit_code == 0 and outcome.document["file"] == "cases/paper_example_1.py"
    assert (tmp_path / "rep_rel" / "paper_example_1.md").exists() and not (elsewhere / "rep_rel").exists()
    assert client != elsewhere
