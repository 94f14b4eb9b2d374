"""Long runs (issue 5): --timeout per solve, Ctrl-C leaves earlier reports intact."""
import json
from pathlib import Path

import phverify.properties.turnpike as turnpike
from phverify.cli import main

CASES = Path(__file__).resolve().parent.parent / "cases"


def test_timeout_makes_the_turnpike_inconclusive(tmp_path, capsys):
    out = tmp_path / "rep"
    code = main(["check", str(CASES / "paper_example_1.py"), "--scheme", "ddr", "--checks", "turnpike",
                 "--timeout", "1e-9", "--quiet", "--report-dir", str(out), "--json", str(out / "r.json")])
    tp = json.loads((out / "r.json").read_text())["cases"][0]["schemes"]["ddr"]["turnpike"]
    assert tp["status"] == "inconclusive"
    assert "did not converge" in tp["evidence"] and "WallTime" in tp["evidence"]
    assert code == 2   # a solver that gave up: the case could not be analysed (DESIGN.md exit codes)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "turnpike is inconclusive" in err[0]


def test_interrupt_leaves_the_previous_report_untouched(tmp_path, monkeypatch, capsys):
    out = tmp_path / "rep"
    out.mkdir()
    previous = out / "paper_example_1.md"
    previous.write_text("earlier report\n")

    def interrupted(ctx):
        raise KeyboardInterrupt

    monkeypatch.setattr(turnpike, "check", interrupted)
    code = main(["check", str(CASES / "paper_example_1.py"), "--quiet", "--report-dir", str(out)])
    assert code == 130
    assert previous.read_text() == "earlier report\n"
    assert sorted(p.name for p in out.iterdir()) == ["paper_example_1.md"]   # no temporary files left
    assert "interrupted" in capsys.readouterr().err
