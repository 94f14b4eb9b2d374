"""Golden checks of the report's structure (section order, table columns, where figures
sit), not of its numbers; figures regenerate byte-identically."""
import hashlib
import re

import pytest

from phverify.cli import main
from phverify.report.markdown import INDEX_COLUMNS, RUN_HEADING, TURNPIKE_COLUMNS, TURNPIKE_HEADING, with_decimals


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    main(["new", str(out / "two_states")])
    case = out / "two_states.py"
    reports = out / "reports"
    code = main(["check", str(case), "--horizons", "5,10,20,40,80", "--quiet", "--report-dir", str(reports)])
    assert code == 0
    return code, case, reports, (reports / "two_states.md").read_text()


def _headings(text, level):
    return [line[level + 1:] for line in text.splitlines() if line.startswith("#" * level + " ")]


def _section(text, heading):
    start = text.index(heading)
    rest = text[start + len(heading):]
    nxt = re.search(r"^#{1,3} ", rest, re.M)
    return rest[:nxt.start()] if nxt else rest


def _table_header(section_text):
    return next(line for line in section_text.splitlines() if line.startswith("| "))


@pytest.mark.slow
def test_section_order(report):
    _, _, _, text = report
    assert _headings(text, 2) == ["Summary", TURNPIKE_HEADING[3:], "Model", "Structure validation", "Scheme: ddr",
                                  "Scheme: midpoint", RUN_HEADING[3:]]
    for scheme in ("ddr", "midpoint"):
        body = text.split(f"## Scheme: {scheme}")[1].split("\n## ")[0]
        names = [h.split(" — ")[0] for h in _headings(body, 3)]
        assert names == ["Derived discrete-time model", "invertibility", "energy_balance", "manifold", "assumption_8",
                         "strict_dissipativity", "steady_state", "turnpike"]


def test_table_columns(report):
    _, _, _, text = report
    assert _table_header(_section(text, "## Summary")) == "| property | paper | ddr | midpoint |"
    turnpike = _section(text, TURNPIKE_HEADING)
    assert _table_header(turnpike) == "| " + " | ".join(TURNPIKE_COLUMNS) + " |"
    rows = [line for line in turnpike.splitlines() if re.match(r"\| \d+ \|", line)]
    assert [r.split(" | ")[1] for r in rows] == ["ddr", "midpoint"] * 5   # one row per horizon and scheme
    assert all(len(r.split("|")) == len(TURNPIKE_COLUMNS) + 2 for r in rows)


def test_findings_cite_the_paper_with_names(report):
    _, _, _, text = report
    assert "### assumption_8 — Assumption 8 (the manifold M)" in text
    assert "### turnpike — Definition 12, Theorem 15 (sum turnpike)" in text
    assert "### strict_dissipativity — Definition 2, Proposition 4 (midpoint strict dissipativity): **failed** " \
           "(expected: Proposition 4 (midpoint rule))" in text


def test_figures_sit_under_the_finding_they_support(report):
    _, _, reports, text = report
    for scheme in ("ddr", "midpoint"):
        body = text.split(f"## Scheme: {scheme}")[1].split("\n## ")[0]
        turnpike = body.split("### turnpike")[1]
        assert f"two_states/{scheme}_solution.png" in turnpike and f"two_states/{scheme}_phase_plane.png" in turnpike
        assert "![" not in body.split("### turnpike")[0]
    assert "two_states/sum_dist2.png" in _section(text, TURNPIKE_HEADING)
    for link in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text):
        assert (reports / link).is_file()


def test_run_section_has_the_case_hash(report):
    _, case, _, text = report
    run = text.split(RUN_HEADING)[1]
    assert f"SHA-256 `{hashlib.sha256(case.read_bytes()).hexdigest()}`" in run


@pytest.mark.slow
def test_figures_are_byte_identical_on_regeneration(report, tmp_path):
    _, case, reports, _ = report
    again = tmp_path / "again"
    main(["check", str(case), "--horizons", "5,10,20,40,80", "--quiet", "--report-dir", str(again)])
    first = {p.name: p.read_bytes() for p in (reports / "two_states").glob("*.png")}
    second = {p.name: p.read_bytes() for p in (again / "two_states").glob("*.png")}
    assert first and first == second
    assert all(b"tIME" not in data for data in first.values())   # no PNG timestamp chunk


def test_index_columns(tmp_path):
    folder = tmp_path / "cases"
    folder.mkdir()
    main(["new", str(folder / "one")])
    main(["check", str(folder), "--checks", "structure,energy", "--quiet", "--report-dir", str(tmp_path / "r")])
    index = (tmp_path / "r" / "index.md").read_text()
    assert _table_header(index) == "| " + " | ".join(INDEX_COLUMNS) + " |"
    assert "[one.md](one.md)" in index


def test_decimals_beside_long_rationals():
    assert with_decimals("c = 776161/1000000 here") == "c = 776161/1000000 (≈ 0.776161) here"
    assert with_decimals("h = 1/10, det = 5/2") == "h = 1/10, det = 5/2"             # short: unchanged
    assert with_decimals("x = 12345/7 (≈ 1763.57)") == "x = 12345/7 (≈ 1763.57)"     # already there
    assert with_decimals("v1.2/3 and path a/b12345/6") == "v1.2/3 and path a/b12345/6"
