"""No report, message, docstring or README cites the paper's results under the old
numbering (by kind) instead of the paper's own one-counter numbering (docs/design.md)."""
import re
from pathlib import Path

import pytest

from phverify.cli import main

ROOT = Path(__file__).resolve().parents[2]
OLD = re.compile(r"\b(Assumption 1|Theorem 2|Theorem 3|Proposition 2|Lemma 1|Lemmas 1 and 3|Prop\. 4)\b(?![\d.]\d)")
SOURCES = sorted((ROOT / "phverify").rglob("*.py")) + sorted((ROOT / "phverify").rglob("*.txt")) + \
    sorted((ROOT / "cases").glob("*.py")) + [ROOT / "README.md"]


def _hits(text):
    return [m.group(0) for m in OLD.finditer(text)]


def test_the_pattern_finds_old_names_only():
    assert _hits("by Theorem 2 and Prop. 4; Assumption 1 holds; Lemmas 1 and 3") == \
        ["Theorem 2", "Prop. 4", "Assumption 1", "Lemmas 1 and 3"]
    assert _hits("Assumption 14, Theorem 15, Proposition 11, Lemma 3, Theorem 9, Proposition 4, assumption_1") == []


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_sources_use_the_papers_numbering(path):
    assert _hits(path.read_text(encoding="utf-8")) == []


@pytest.mark.slow
def test_a_generated_report_uses_the_papers_numbering(tmp_path, capsys):
    main(["new", str(tmp_path / "numbering")])
    main(["check", str(tmp_path / "numbering.py"), "--horizons", "5,10,20,40,80", "--quiet",
          "--report-dir", str(tmp_path / "r"), "--json", str(tmp_path / "r.json")])
    output = capsys.readouterr()
    for text in ((tmp_path / "r" / "numbering.md").read_text(), (tmp_path / "r.json").read_text(),
                 output.out, output.err):
        assert _hits(text) == []
    assert "Theorem 15" in (tmp_path / "r" / "numbering.md").read_text()
