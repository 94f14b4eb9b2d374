"""Long runs (issue 5): --timeout per solve, Ctrl-C leaves earlier reports intact."""
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from phverify.cli import main

CASES = Path(__file__).resolve().parents[2] / "cases"


def test_timeout_makes_the_turnpike_inconclusive(tmp_path, capsys):
    out = tmp_path / "rep"
    code = main(["check", str(CASES / "paper_example_1.py"), "--scheme", "ddr", "--checks", "turnpike",
                 "--timeout", "1e-9", "--quiet", "--report-dir", str(out), "--json", str(out / "r.json")])
    tp = json.loads((out / "r.json").read_text())["cases"][0]["schemes"]["ddr"]["turnpike"]
    assert tp["status"] == "inconclusive"
    assert "did not solve" in tp["evidence"] and "WallTime" in tp["evidence"]
    assert "raise --timeout" in tp["evidence"]       # the advice matches the failure
    # a solver that gave up: analysed, but no verdict (docs/design.md, "Expectations and exit codes")
    assert code == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "turnpike is inconclusive" in err[0]


def test_interrupt_leaves_the_previous_report_untouched(tmp_path, monkeypatch, capsys):
    out = tmp_path / "rep"
    out.mkdir()
    previous = out / "paper_example_1.md"
    previous.write_text("earlier report\n")

    def interrupted(ctx):
        raise KeyboardInterrupt

    import dataclasses

    import phverify.properties as properties
    monkeypatch.setattr(properties, "REGISTRY", tuple(dataclasses.replace(s, check=interrupted) if s.name == "turnpike"
                                                      else s for s in properties.REGISTRY))
    code = main(["check", str(CASES / "paper_example_1.py"), "--quiet", "--report-dir", str(out)])
    assert code == 130
    assert previous.read_text() == "earlier report\n"
    assert sorted(p.name for p in out.iterdir()) == ["paper_example_1.md"]   # no temporary files left
    assert "interrupted" in capsys.readouterr().err


LONG_SOLVES = """
import phverify
from pathlib import Path
system = phverify.load_case(Path({example!r})).system
problem = phverify.TransitionProblem(x0=(2, 1), xN=(1, 1), u_max=50, horizons=(4000, 8000, 16000))
"""


@pytest.mark.slow
def test_ctrl_c_during_an_ipopt_solve_stops_the_run(tmp_path):
    """CasADi swallows KeyboardInterrupt inside IPOPT; phverify must still stop (exit 130). What is
    measured is that the sweep was interrupted (exit 130, no report: the N = 16000 sweep would have
    written one), not how fast: a wall-clock limit would fail on a loaded machine. The latency is
    a benchmark's business."""
    case = tmp_path / "long_solves.py"
    case.write_text(LONG_SOLVES.format(example=str(CASES / "paper_example_2.py")))
    out = tmp_path / "rep"
    proc = subprocess.Popen([sys.executable, "-m", "phverify", "check", str(case), "--checks", "turnpike",
                             "--report-dir", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(10)         # loading and discretising take ~2 s; the N = 4000 sweep takes far longer
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=600)      # a guard against a hang, not a speed requirement
    assert proc.returncode == 130, err
    assert "interrupted" in err
    assert not (out / "long_solves.md").exists()
