"""The Markdown report of one case: model, validation, each scheme's derived maps and
findings with their evidence, and (in one marked section at the end) the run's
seed, versions and timings. LaTeX is written for GitHub's math renderer."""
from __future__ import annotations

import platform

import sympy as sp

from ..analysis import CaseResult
from ..findings import Finding

STATUS_MARK = {"proved": "proved", "passed": "passed", "failed": "**failed**", "inconclusive": "*inconclusive*",
               "skipped": "skipped", "error": "**error**"}


def render(result: CaseResult, seed: int, timings: bool = True, figures=()) -> str:
    case = result.case
    lines = [f"# phverify report: `{result.name}`", ""]
    doc = (case.path.read_text(encoding="utf-8").split('"""')[1].strip()
           if case.path.read_text(encoding="utf-8").lstrip().startswith('"""') else "")
    if doc:
        lines += [f"> {line}" if line else ">" for line in doc.splitlines()] + [""]
    lines += _summary(result)
    lines += _model(result)
    lines += ["## Structure validation", ""]
    lines += [f"- **{f.name}**: {STATUS_MARK[f.status.value]} — {f.evidence}" for f in result.structure] + [""]
    for scheme, sr in result.schemes.items():
        lines += [f"## Scheme: {scheme}", ""]
        if sr.unsupported:
            lines += [f"Not analysed: {sr.unsupported}.", ""]
            continue
        lines += [f"Dissipation factor: {sr.model.factor_description}.", "", "### Derived discrete-time model", ""]
        for label, latex in sr.model.equations:
            lines += ["$$", f"{label} = {latex}" if latex else label, "$$", ""]
        for finding in sr.findings:
            lines += _finding(finding)
    if figures:
        lines += ["## Figures", ""]
        for caption, path in figures:
            lines += [f"![{caption}]({path})", "", f"*{caption}*", ""]
    if result.contradictions:
        lines += ["## Contradictions with the case's expectations", "",
                  "| scheme | property | expected | found |", "|---|---|---|---|"]
        lines += [f"| {c.scheme} | {c.prop} | {c.expected} | {c.found} |" for c in result.contradictions] + [""]
    lines += _run_section(result, seed, timings)
    return "\n".join(lines) + "\n"


def _summary(result: CaseResult) -> list[str]:
    names = []
    for sr in result.schemes.values():
        for f in sr.findings:
            if f.name not in names:
                names.append(f.name)
    lines = ["## Summary", "", f"Exit code **{result.exit_code}**; step h = {result.step}.", "",
             "| property | " + " | ".join(result.schemes) + " |", "|---|" + "---|" * len(result.schemes)]
    for name in names:
        cells = []
        for scheme, sr in result.schemes.items():
            found = next((f for f in sr.findings if f.name == name), None)
            cell = STATUS_MARK[found.status.value] if found else ("n/a" if sr.unsupported else "—")
            expected = result.case.expected(scheme, name)
            cells.append(cell + (f" (expected: {expected})" if expected != "holds" else ""))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines + [""]


def _model(result: CaseResult) -> list[str]:
    s = result.case.system
    lines = ["## Model", "", f"System `{s.name}` with n = {s.n} states "
             f"$({', '.join(sp.latex(x) for x in s.states)})$ and m = {s.m} input(s); "
             "$\\dot x = (J(x) - R(x))Qx + Bu$, $H(x) = \\tfrac12 x^\\top Q x$.", ""]
    if s.params:
        lines += ["Parameters: " + ", ".join(f"${sp.latex(k)} = {sp.latex(v)}$" for k, v in s.params.items()), ""]
    for name in ("J", "R", "Q", "B"):
        M = getattr(s, name)
        body = sp.latex(M) if M.rows <= 8 else f"\\text{{({M.rows}\\times{M.cols})}}"
        lines += ["$$", f"{name} = {body}", "$$", ""]
    if result.case.problem:
        p = result.case.problem
        bound = f"{p.u_max:g}" if p.u_max is not None else "\\infty"
        lines += [f"Transition problem: $x_0 = {list(p.x0)}$, $x_N = {list(p.xN)}$, "
                  f"$|u| \\le {bound}$" + (f", $|x_i| \\le {p.x_max:g}$" if p.x_max is not None else "")
                  + f", horizons {list(p.horizons)}.", ""]
    lines += [f"Sampled checks use the box V = {result.region.describe()}.", ""]
    return lines


def _finding(f: Finding) -> list[str]:
    lines = [f"### {f.name}: {STATUS_MARK[f.status.value]}", "", f.evidence, ""]
    for label, latex in f.formulas:
        lines += ["$$", f"{label} = {latex}", "$$", ""]
    lines += [note for note in f.notes for note in (note, "")]
    for caption, path in f.figures:
        lines += [f"![{caption}]({path})", "", f"*{caption}*", ""]
    return lines


def _run_section(result: CaseResult, seed: int, timings: bool) -> list[str]:
    import casadi
    import hypothesis
    import numpy
    import scipy

    from .. import __version__
    lines = ["## Run (the only section that varies between identical runs)", "",
             f"- seed: {seed}"]
    if timings:
        lines += [f"- phverify {__version__}, Python {platform.python_version()}, sympy {sp.__version__}, "
                  f"numpy {numpy.__version__}, scipy {scipy.__version__}, casadi {casadi.__version__}, "
                  f"hypothesis {hypothesis.__version__}"]
        lines += [f"- {scheme}: {sr.seconds:.2f} s" for scheme, sr in result.schemes.items()]
    return lines + [""]
