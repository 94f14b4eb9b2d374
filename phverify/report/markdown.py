"""The Markdown report of one case, and the index of a folder run.

Section order (tests/test_report_structure.py keeps it): title and the case file's
docstring; Summary (exit code, one row per property, one column per scheme); Turnpike
across schemes and horizons (one row per horizon and scheme: cost, sum dist^2, bound C,
IPOPT status; the comparison figure beneath); Model; Structure validation; one section
per scheme (derived maps, then each finding with its evidence, formulas, notes and the
figures that support it); Contradictions (when any); Run (the only section that varies
between identical runs: seed, versions, the case file's SHA-256, timings).

Results are cited under the paper's own numbering (docs/design.md, "Numbering"). Long exact
rationals in prose get their decimal value beside them. LaTeX is written for GitHub's
math renderer.
"""
from __future__ import annotations

import math
import platform
import re
from fractions import Fraction

import sympy as sp

from phverify.core.findings import Finding, vector_text
from phverify.properties.turnpike import advice_for, sweep_of
from phverify.run.pipeline import CaseResult

STATUS_MARK = {"proved": "proved", "passed": "passed", "failed": "**failed**", "inconclusive": "*inconclusive*",
               "skipped": "skipped", "error": "**error**", "not-applicable": "*not applicable*",
               "vacuous": "*vacuous*"}

RUN_HEADING = "## Run (the only section that varies between identical runs)"
TURNPIKE_HEADING = "## Turnpike across schemes and horizons"
TURNPIKE_COLUMNS = ("N", "scheme", "optimal cost", "sum dist^2", "bound C (Theorem 15)", "IPOPT status")
INDEX_COLUMNS = ("case", "exit", "schemes", "findings", "report")


def result_name(prop: str, scheme: str | None = None) -> str:
    """The paper's result that property ``prop`` checks for ``scheme`` (from the registry)."""
    from phverify.properties import BY_NAME
    return BY_NAME[prop].result(scheme) if prop in BY_NAME else prop


# ---------------------------------------------------------------- rationals ---------

_RATIONAL = re.compile(r"(?<![\w.\\/{])(-?\d+)/(\d+)(?![\w/.]|\s*\(≈)")


def with_decimals(text: str) -> str:
    """Put the decimal value beside every long exact rational p/q in prose (numerator or
    denominator of five or more digits): '776161/1000000 (≈ 0.776161)'."""
    def repl(m):
        p, q = m.group(1), m.group(2)
        if max(len(p.lstrip("-")), len(q)) < 5 or int(q) == 0:
            return m.group(0)
        return f"{p}/{q} (≈ {float(Fraction(int(p), int(q))):.6g})"
    return _RATIONAL.sub(repl, text)


def _prose(text: str) -> str:
    """Decimals beside rationals outside $...$ math."""
    parts = re.split(r"(\$[^$]*\$)", text)
    return "".join(p if p.startswith("$") else with_decimals(p) for p in parts)


# ---------------------------------------------------------------- the report ---------

def render(result: CaseResult, seed: int, timings: bool = True, figures=()) -> str:
    """The report. ``figures`` is what :func:`phverify.report.figures.draw` returned:
    a dict {(scheme, property) or "comparison": [(caption, path), ...]} (a plain list of
    (caption, path) is shown under the turnpike comparison)."""
    placed = figures if isinstance(figures, dict) else {"comparison": list(figures)}
    case = result.case
    lines = [f"# phverify report: `{result.name}`", ""]
    text = case.text
    doc = text.split('"""')[1].strip() if text.lstrip().startswith('"""') else ""
    if doc:
        lines += [f"> {line}" if line else ">" for line in doc.splitlines()] + [""]
    lines += _summary(result)
    lines += _scheme_comparison(result)
    lines += _turnpike_comparison(result, placed.get("comparison", []))
    lines += _mpc_comparison(result, placed.get("mpc", []), timings)
    lines += _model(result)
    lines += ["## Structure validation", ""]
    lines += [f"- **{f.name}**: {STATUS_MARK[f.status.value]} — {_prose(f.evidence)}" for f in result.structure] + [""]
    for scheme, sr in result.schemes.items():
        lines += [f"## Scheme: {scheme}", ""]
        if sr.unsupported:
            lines += [f"Not analysed: {sr.unsupported}.", ""]
            continue
        assert sr.model is not None, "analyse_scheme leaves the model None only when the scheme is unsupported"
        lines += [f"Dissipation factor: {sr.model.factor_description}.", "", "### Derived discrete-time model", ""]
        for label, latex in sr.model.equations:
            lines += ["$$", f"{label} = {latex}" if latex else label, "$$", ""]
        for finding in sr.findings:
            lines += _finding(result, scheme, finding, placed.get((scheme, finding.name), []))
    if result.contradictions:
        lines += ["## Contradictions with the case's expectations", "",
                  "| scheme | property | expected | found |", "|---|---|---|---|"]
        lines += [f"| {c.scheme} | {c.prop} | {c.expected} | {c.found} |" for c in result.contradictions] + [""]
    lines += _run_section(result, seed, timings)
    return "\n".join(lines) + "\n"


def _cell(result: CaseResult, scheme: str, finding: Finding) -> str:
    e = result.expectation(scheme, finding)
    text = STATUS_MARK[finding.status.value]
    return text + (f" ({e.describe()})" if e.describe() else "")


def _summary(result: CaseResult) -> list[str]:
    names = []
    for sr in result.schemes.values():
        for f in sr.findings:
            if f.name not in names:
                names.append(f.name)
    lines = ["## Summary", "", f"Exit code **{result.exit_code}**; step h = {result.step}"
             + (f" (≈ {float(result.step):.6g})" if not sp.Rational(result.step).is_integer else "") + ".", "",
             "| property | paper | " + " | ".join(result.schemes) + " |", "|---|---|" + "---|" * len(result.schemes)]
    for name in names:
        cells = []
        for scheme, sr in result.schemes.items():
            found = next((f for f in sr.findings if f.name == name), None)
            cells.append(_cell(result, scheme, found) if found else ("n/a" if sr.unsupported else "—"))
        lines.append(f"| {name} | {result_name(name)} | " + " | ".join(cells) + " |")
    if any(result.expectation(s, f).source == "theory" for s, f in result.findings()):
        lines += ["", "A failure marked *expected: <result>* is what that result of the paper predicts for the scheme; "
                  "it does not change the exit code (README, \"Expectations\")."]
    return lines + [""]


def _fmt(value, spec=".8g") -> str:
    if value is None:
        return "—"
    try:
        if isinstance(value, float) and not math.isfinite(value):
            return str(value)
        return format(value, spec)
    except (TypeError, ValueError):
        return str(value)


def _turnpike_comparison(result: CaseResult, figures) -> list[str]:
    """One row per horizon and scheme, from each scheme's turnpike finding."""
    found = {s: (f, sweep) for s, f in result.findings() if (sweep := sweep_of(f)) is not None and sweep.horizons}
    if not found:
        return []
    lines = [TURNPIKE_HEADING, "", "From each scheme's turnpike finding (Theorem 15 (sum turnpike)); the bound C is "
             "constructed for DDR only (it needs Theorem 9).", "",
             "| " + " | ".join(TURNPIKE_COLUMNS) + " |", "|" + "---|" * len(TURNPIKE_COLUMNS)]
    horizons = sorted({N for _, sweep in found.values() for N in sweep.horizons})
    for N in horizons:
        for scheme, (_, sweep) in found.items():
            if N not in sweep.horizons:
                continue
            r = sweep.results[sweep.horizons.index(N)]
            lines.append(f"| {N} | {scheme} | {_fmt(r.best.cost)} | {_fmt(r.sum_dist2, '.6g')} | "
                         f"{_fmt(sweep.C, '.6g')} | {r.best.status} |")
    lines.append("")
    lines += [f"- {scheme}: turnpike {_cell(result, scheme, f)}" for scheme, (f, _) in found.items()] + [""]
    lines += _figure_lines(figures)
    return lines


COMPARE_HEADING = "## Schemes compared"
COMPARE_COLUMNS = ("scheme", "energy balance", "dim M", "angle(M, M_0)", "strict dissipativity", "alpha(s) / s^2",
                   "turnpike", "cost at N", "exact (ZOH) cost", "mpc")


def _scheme_comparison(result: CaseResult) -> list[str]:
    """One row per scheme (phverify compare): each cell a finding's status or a computed number."""
    if result.comparison is None:
        return []
    lines = [COMPARE_HEADING, "", "Which discretisations keep the energy balance, a conservative manifold, strict "
             "dissipativity and the turnpike. M_0 = ker R^(1/2) Q (where the continuous-time system dissipates "
             "nothing); the angle is the largest principal angle in radians; the exact cost is the zero-order-hold "
             "scheme's optimum of the same transition at the same N (the sampled-data truth).", "",
             "| " + " | ".join(COMPARE_COLUMNS) + " |", "|" + "---|" * len(COMPARE_COLUMNS)]
    for row in result.comparison:
        if not row.analysed:
            lines.append(f"| {row.scheme} | not analysed: {row.reason} |" + " |" * (len(COMPARE_COLUMNS) - 2))
            continue
        cost = f"{_fmt(row.cost)} (N = {row.horizon})" if row.cost is not None else "—"
        exact = _fmt(row.exact_cost) if row.exact_cost is not None else (row.exact_note or "—")
        cells = [row.scheme, row.energy_balance, row.manifold_dimension, _fmt(row.angle_to_M0, ".4g"),
                 row.strict_dissipativity, row.dissipation_constant, row.turnpike, cost, exact, row.mpc]
        lines.append("| " + " | ".join("—" if c is None else str(c) for c in cells) + " |")
    return lines + [""]


MPC_HEADING = "## Closed-loop MPC across schemes and horizons"
MPC_LOOP = ("At closed-loop time k, from the state x_k, minimise $\\sum_{j<N} l(z_j, v_j)$ (the scheme's supply) "
            "subject to $z_{j+1} = f(z_j, v_j)$, $z_0 = x_k$, the input and state bounds and the terminal condition "
            "($z_N = x_s$ for `equality`, nothing for `none`); apply $u_k = v_0$ and step the same model, "
            "$x_{k+1} = f(x_k, u_k)$, for $k = 0, \\dots, K-1$. $J_{cl} = \\sum_k l(x_k, u_k)$; $V_K$ is the "
            "optimal open-loop transition $x_0 \\to x_K$ in the same $K$ steps; $e(N) = J_{cl} - V_K$.")


def _mpc_comparison(result: CaseResult, figures, timings: bool) -> list[str]:
    """One row per horizon and scheme, from each scheme's mpc finding (the closed-loop study)."""
    from phverify.properties.closed_loop import ClosedLoopStudy
    found = {s: f for s, f in result.findings() if isinstance(f.payload, ClosedLoopStudy) and f.payload.runs}
    if not found:
        return []
    columns = ["N", "scheme", "feasible", "J_cl", "V_K", "e(N)", "settled dist", "final dist", "error at x_K",
               "OCP solves"] + (["seconds"] if timings else [])
    first = next(iter(found.values())).payload
    lines = [MPC_HEADING, "", MPC_LOOP, "",
             f"K = {first.mpc.steps} steps from x_0 = {vector_text(first.mpc.x0)}, terminal `{first.mpc.terminal}`; "
             "settled dist = max dist(x_k, M) over k >= K/2; the error at x_K is measured against "
             f"{'x_s' if first.against == 'target' else 'the origin'}.", "",
             "| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    horizons = sorted({r.N for f in found.values() for r in f.payload.runs})
    for N in horizons:
        for scheme, f in found.items():
            study = f.payload
            for r, error in zip(study.runs, study.target_errors()):
                if r.N != N:
                    continue
                cells = [str(N), scheme, "yes" if r.run.feasible else f"no (after {r.run.steps} steps)",
                         _fmt(r.run.cost), _fmt(r.open_loop_cost), _fmt(r.excess, ".4g"), _fmt(r.settled, ".3g"),
                         _fmt(float(r.dist[-1]), ".3g"), _fmt(error, ".3g"), str(r.run.solves)]
                if timings:
                    cells.append(f"{r.run.solve_seconds:.2f}")
                lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    lines += [f"- {scheme}: mpc {_cell(result, scheme, f)}" + (f" — an observation: {f.observation}"
                                                                if f.observation else "")
              for scheme, f in found.items()] + [""]
    lines += _figure_lines(figures)
    return lines


def _figure_lines(figures) -> list[str]:
    """Each (caption, path) as the image with its caption beneath."""
    return [line for caption, path in figures for line in (f"![{caption}]({path})", "", f"*{caption}*", "")]


def _model(result: CaseResult) -> list[str]:
    s = result.case.system
    lines = ["## Model", "", f"System `{s.name}` with n = {s.n} states "
             f"$({', '.join(sp.latex(x) for x in s.states)})$ and m = {s.m} input(s); "
             + ("$\\dot x = (J(x) - R(x))Qx + Bu$, $H(x) = \\tfrac12 x^\\top Q x$." if s.is_quadratic else
                f"$\\dot x = (J(x) - R(x))\\nabla H(x) + Bu$, $H(x) = {sp.latex(s.H)}$ (not quadratic: the DDR of "
                "Definition 5 with a discrete gradient; Theorems 9 and 15 are proved for quadratic H only)."), ""]
    if s.params:
        lines += ["Parameters: " + ", ".join(f"${sp.latex(k)} = {sp.latex(v)}$" for k, v in s.params.items()), ""]
    for name in ("J", "R", "Q", "B"):
        M = getattr(s, name)
        if M is None:
            continue
        body = sp.latex(M) if M.rows <= 8 else f"\\text{{({M.rows}\\times{M.cols})}}"
        lines += ["$$", f"{name} = {body}", "$$", ""]
    if result.case.problem:
        p = result.case.problem
        bounds = p.describe_bounds().replace("<=", "\\le")
        lines += [f"Transition problem: $x_0 = {vector_text(p.x0)}$, $x_N = {vector_text(p.xN)}$, bounds: ${bounds}$"
                  f", horizons {list(p.horizons)}.", ""]
    assert result.region is not None, "analyse_case always sets the region"
    lines += [f"Sampled checks use the box V = {result.region.describe()}.", ""]
    return lines


def _finding(result: CaseResult, scheme: str, f: Finding, figures) -> list[str]:
    lines = [f"### {f.name} — {f.result or result_name(f.name, scheme)}: {_cell(result, scheme, f)}", "",
             _prose(f.evidence), ""]
    if f.expected_by and f.status.value == "failed":
        e = result.expectation(scheme, f)
        lines += [f"This failure is predicted by {f.expected_by}" + (
            "; it is not a contradiction." if e.source == "theory" else
            f"; the case's own `expect` ({e.expected}) decides whether it is a contradiction."), ""]
    advice = advice_for(f)
    if advice:
        lines += [f"Solver advice: {advice}.", ""]
    for label, latex in f.formulas:
        lines += ["$$", f"{label} = {latex}", "$$", ""]
    lines += [item for note in f.notes for item in (_prose(note), "")]
    lines += _figure_lines(list(f.figures) + list(figures))
    return lines


def _run_section(result: CaseResult, seed: int, timings: bool) -> list[str]:
    import casadi
    import hypothesis
    import numpy
    import scipy

    from phverify.core.version import __version__
    lines = [RUN_HEADING, "", f"- seed: {seed}",
             f"- case file: `{result.case.path.name}`, SHA-256 `{result.sha256}`"]
    if timings:
        casadi_version = casadi.__version__  # type: ignore[attr-defined]  # casadi's stubs omit __version__
        lines += [f"- phverify {__version__}, Python {platform.python_version()}, sympy {sp.__version__}, "
                  f"numpy {numpy.__version__}, scipy {scipy.__version__}, casadi {casadi_version}, "
                  f"hypothesis {hypothesis.__version__}"]
        lines += [f"- {scheme}: {sr.seconds:.2f} s" for scheme, sr in result.schemes.items()]
    return lines + [""]


# ---------------------------------------------------------------- the index ---------

def index_line(name: str, exit_code: int, result=None, error: str = "") -> str:
    """One row of ``reports/index.md``: the case, its exit code, per scheme the count of findings by
    status, and a link to its report (or the one-line reason it was not analysed)."""
    if result is None:
        error = error.replace("|", "\\|")
        return f"| `{name}` | {exit_code} | — | not analysed: {error} | — |"
    schemes, findings = [], []
    for scheme, sr in result.schemes.items():
        if sr.unsupported:
            schemes.append(f"{scheme} (n/a)")
            continue
        schemes.append(scheme)
        counts: dict[str, int] = {}
        for f in sr.findings:
            e = result.expectation(scheme, f)
            key = f.status.value + (" as expected" if e.expected != "holds" and f.status.value == e.expected else "")
            counts[key] = counts.get(key, 0) + 1
        findings.append(f"{scheme}: " + ", ".join(f"{v} {k}" for k, v in counts.items()))
    return (f"| `{name}` | {result.exit_code} | {', '.join(schemes)} | {'; '.join(findings)} | "
            f"[{name}.md]({name}.md) |")


def render_index(rows, skipped, report_dir) -> str:
    """``reports/index.md`` of a folder run: one row per case with its exit code, the
    status of every finding per scheme and a link to its report."""
    from phverify.core.version import __version__
    lines = ["# phverify reports", "", f"phverify {__version__}; one row per case of the run "
             "(exit 0: as expected, 1: contradicts the expectations, 2: not analysed, 3: analysed, "
             "no verdict).", "",
             "| " + " | ".join(INDEX_COLUMNS) + " |", "|" + "---|" * len(INDEX_COLUMNS)]
    for row in rows:
        lines.append(row["index_line"])
    if skipped:
        lines += ["", "Skipped (no `system`, so not a case): " + ", ".join(f"`{p.name}`" for p in skipped) + "."]
    return "\n".join(lines) + "\n"
