"""Command line: ``phverify check PATH...``, ``phverify study CASE``, ``phverify new NAME`` and
``phverify bench``. ``check`` and ``study`` run their independent units (cases; (params, scheme,
step) of a study) through :mod:`phverify.run.executor`: ``--jobs N`` or ``--dask ADDRESS``.

Exit codes: 0 every finding matches the case's expectations, 1 some finding
contradicts them, 2 a case could not be analysed (one-line message on stderr), 3 a case was
analysed but a verdict could not be reached (inconclusive, with the advice).
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from phverify.core.errors import PHVerifyError
from phverify.core.version import __version__

if TYPE_CHECKING:
    from phverify.run.options import Options

DESCRIPTION = ("Verify strict dissipativity and the turnpike property of energy-optimal control of "
               "discrete-time port-Hamiltonian systems.")
EPILOG = ("exit codes: 0 every finding as expected, 1 a finding contradicts its expectation, 2 a case could "
          "not be analysed (bad input), 3 analysed but no verdict (inconclusive).")


def build_parser() -> argparse.ArgumentParser:
    from phverify.properties import GROUPS
    from phverify.schemes import AVAILABLE
    parser = argparse.ArgumentParser(prog="phverify", description=DESCRIPTION, epilog=EPILOG)
    parser.add_argument("--version", action="version", version=f"phverify {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    check = sub.add_parser("check", help="verify case files or folders of them")
    check.add_argument("paths", nargs="+", metavar="PATH")
    check.add_argument("--report-dir", default="reports", help="where reports go (default: reports)")
    check.add_argument("--json", metavar="FILE", help="write the machine-readable result to FILE")
    check.add_argument("--step", help="override the case's step size h, exact as written (e.g. 1/2 or 0.1)")
    check.add_argument("--scheme", action="append", metavar="SCHEME",
                       help=f"a scheme ({', '.join(AVAILABLE)}), a path/to/scheme.py or module:object "
                            "(repeatable; default: ddr and midpoint)")
    check.add_argument("--seed", type=int, default=0, help="fixes all randomness (default 0)")
    check.add_argument("--checks", help=f"comma-separated subset of {','.join(GROUPS)}")
    check.add_argument("--horizons", metavar="N1,N2,...", help="override the case's horizons, e.g. 10,20,40,80")
    check.add_argument("--exact-horizons", action="store_true",
                       help="solve exactly the given horizons (by default the turnpike's growth fit adds doublings "
                            "up to N = 1280 when the horizons are too few or span less than 16x)")
    check.add_argument("--timeout", type=float, help="seconds per OCP solve (a solve that hits it is inconclusive)")
    check.add_argument("--engine", choices=("ipopt", "fatrop"),
                       help="the NLP engine of the DT-OCPs: ipopt (default, the reference) or fatrop (structure-"
                            "exploiting; no --timeout); linear models use the structured QP either way")
    check.add_argument("--cross-check", action="store_true",
                       help="re-solve each horizon's best start with the other engine; a lower cost it finds is "
                            "kept and recorded as a disagreement (JSON: starts[].cross_check)")
    check.add_argument("--gradient", choices=("mean", "coordinate", "gonzalez"),
                       help="the DDR's discrete gradient for a general H (default: the case's, else mean)")
    _executor_flags(check, "the cases")
    check.add_argument("--quiet", action="store_true", help="no progress lines")
    check.add_argument("--debug", action="store_true", help="show tracebacks")
    new = sub.add_parser("new", help="write a commented template case file NAME.py that passes `phverify check`")
    new.add_argument("name", metavar="NAME", help="file to write (NAME or NAME.py)")
    new.add_argument("--force", action="store_true", help="overwrite an existing file")
    bench = sub.add_parser("bench", help="run the benchmarks and print their timings")
    bench.add_argument("--sizes", default="10,20,40", help="state dimensions of the chain benchmark")
    bench.add_argument("--only", metavar="ROW1,ROW2",
                       help="only these rows: linear_qp, chain, scale, reachability, constant, sampling, example_2, "
                            "cases, ocp, mpc, trust, interrupt")
    bench.add_argument("--quick", action="store_true",
                       help="only the issue-12 rows at their smaller sizes (under a minute)")
    mpc = sub.add_parser("mpc", help="closed-loop energy-optimal MPC of one case (its `mpc = MPCProblem(...)`)")
    mpc.add_argument("case", metavar="CASE")
    mpc.add_argument("--scheme", action="append", metavar="SCHEME",
                     help=f"a scheme ({', '.join(AVAILABLE)}) or a scheme of one's own (repeatable)")
    mpc.add_argument("--horizons", metavar="N1,N2,...", help="the MPC horizons N (default: the case's)")
    mpc.add_argument("--steps", type=int, metavar="K", help="closed-loop steps K (default: the case's)")
    mpc.add_argument("--terminal", choices=("equality", "none"), help="terminal condition (default: the case's)")
    mpc.add_argument("--report-dir", default="reports", help="where CASE_mpc.md goes (default: reports)")
    mpc.add_argument("--json", metavar="FILE", help="write the machine-readable result to FILE")
    mpc.add_argument("--seed", type=int, default=0, help="fixes all randomness (default 0)")
    mpc.add_argument("--engine", choices=("ipopt", "fatrop"), help="the NLP engine of a nonlinear model's OCPs")
    mpc.add_argument("--quiet", action="store_true", help="no progress lines")
    mpc.add_argument("--debug", action="store_true", help="show tracebacks")
    compare = sub.add_parser("compare", help="one case under every available scheme, side by side")
    compare.add_argument("case", metavar="CASE")
    compare.add_argument("--mpc", action="store_true", help="run the closed-loop MPC check too (the case's mpc)")
    compare.add_argument("--report-dir", default="reports", help="where CASE_compare.md goes (default: reports)")
    compare.add_argument("--json", metavar="FILE", help="write the machine-readable result to FILE")
    compare.add_argument("--seed", type=int, default=0, help="fixes all randomness (default 0)")
    compare.add_argument("--quiet", action="store_true", help="no progress lines")
    compare.add_argument("--debug", action="store_true", help="show tracebacks")
    study = sub.add_parser("study", help="a step-size study of one case (schemes ddr, midpoint, exact)")
    study.add_argument("case", metavar="CASE")
    study.add_argument("--steps", required=True, metavar="H1,H2,...",
                       help="step sizes, exact as written, e.g. 1,1/2,1/10")
    study.add_argument("--times", default="10,20,40", metavar="T1,T2,...",
                       help="physical horizons T (N = round(T/h)); default 10,20,40")
    study.add_argument("--schemes", metavar="S1,S2", help="comma-separated subset of ddr,midpoint,exact (default all)")
    study.add_argument("--json", metavar="FILE", help="write the study document to FILE")
    study.add_argument("--report-dir", default="reports",
                       help="where the Markdown study report goes (default: reports)")
    study.add_argument("--param", action="append", metavar="NAME=V1,V2",
                       help="sweep a case param (repeatable; grids are crossed with each other and with --steps)")
    _executor_flags(study, "the (params, scheme, step) units")
    study.add_argument("--debug", action="store_true", help="show tracebacks")
    return parser


def _executor_flags(parser, what: str) -> None:
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--jobs", type=int, default=1, metavar="N", help=f"run {what} in N local processes")
    group.add_argument("--dask", metavar="ADDRESS",
                       help=f"run {what} on a dask.distributed scheduler (pip install \"phverify[dask]\")")


def check_output_paths(args) -> None:
    """Refuse, before any work, output paths that cannot be written (a file where a folder must be,
    a folder where the JSON file must be, no permission): no partial report is left behind."""
    import os
    targets = [(Path(args.report_dir), "--report-dir", True)]
    if getattr(args, "json", None):
        targets.append((Path(args.json), "--json", False))
    for path, flag, is_dir in targets:
        if path.exists() and path.is_dir() != is_dir:
            kind = "a file" if is_dir else "a folder"
            raise PHVerifyError(f"{flag} {path} is {kind}", f"give {flag} a {'folder' if is_dir else 'file'} path")
        existing = path if path.exists() else next(p for p in path.parents if p.exists())
        if not existing.is_dir() and existing != path:
            raise PHVerifyError(f"{flag} {path}: {existing} is a file, not a folder", f"choose another {flag} path")
        if not os.access(existing if existing.is_dir() else existing.parent, os.W_OK):
            raise PHVerifyError(f"{flag} {path}: {existing} is not writable", f"choose a writable {flag} path")


def executor_of(args):
    from phverify.run.executor import ExecutorSpec
    return ExecutorSpec(jobs=args.jobs, dask=args.dask)


def run_study_command(args) -> int:
    from phverify.report import json_report, study_report
    from phverify.report.io import write_atomic
    from phverify.run.study import parse_schemes, run_study
    began = time.perf_counter()
    check_output_paths(args)
    document = run_study(args.case, args.steps, args.times, parse_schemes(args.schemes), params=args.param,
                         executor=executor_of(args))
    name = document["study"]["case"]
    rows = document["study"]["rows"]
    if rows and all(r["solver_status"] == "skipped" for r in rows):      # refused: no report is written
        from phverify.core.errors import UnsupportedError
        reason = rows[0]["strict_dissipativity_detail"].get("evidence", "").rstrip(".")
        raise UnsupportedError(f"{name}: nothing could be studied ({reason})", "fix the case as the reason says")
    report_dir = Path(args.report_dir)
    report = report_dir / f"{name}_study.md"
    report.parent.mkdir(parents=True, exist_ok=True)
    drawn = study_report.draw(document, report_dir / f"{name}_study", report_dir)
    write_atomic(report, study_report.render_markdown(document, drawn))
    if args.json:
        write_atomic(args.json, json_report.dumps(document))
    rows = document["study"]["rows"]
    unsolved = sum(1 for r in rows if r["solver_status"] not in ("skipped", "unreachable") and not r["success"])
    unreachable = sum(1 for r in rows if r["solver_status"] == "unreachable")
    unreachable_text = (f"; {unreachable} rows unreachable (x_N not reachable in N steps under the bounds)"
                        if unreachable else "")
    print(f"{name}: study of {len(rows)} row{'s' if len(rows) != 1 else ''} in {time.perf_counter() - began:.1f} s"
          f"{f'; {unsolved} solves did not succeed' if unsolved else ''}{unreachable_text}; report {report}")
    return 3 if unsolved else 0


def main(argv=None) -> int:
    if list(sys.argv[1:] if argv is None else argv) == ["--version"]:   # answered without loading sympy
        print(f"phverify {__version__}")
        raise SystemExit(0)                          # as argparse's --version does
    args = build_parser().parse_args(argv)
    from phverify.core import interrupts
    interrupts.EXIT_ON_INTERRUPT = True          # Ctrl-C during a solver build: exit 130 at once
    try:
        if args.command == "bench":
            from phverify.bench import run_benchmarks
            return run_benchmarks(args)
        if args.command == "new":
            from phverify.templates import write_template
            path = write_template(args.name, force=args.force)
            print(f"wrote {path}; run: phverify check {path}")
            return 0
        if args.command == "study":
            return run_study_command(args)
        if args.command == "mpc":
            return run_mpc(args)
        if args.command == "compare":
            return run_compare(args)
        return run_check(args)
    except PHVerifyError as err:
        if getattr(args, "debug", False):
            raise
        print(error_line(err), file=sys.stderr)
        return 2
    except Exception as err:  # a bug in phverify: still one line and exit 2, the traceback with --debug
        if getattr(args, "debug", False):
            raise
        print(error_line(internal_error(err)), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(interrupts.MESSAGE, file=sys.stderr)
        return 130


@dataclass(frozen=True)
class CheckSettings:
    """Everything one case's check needs from the command line (picklable: runs in a worker):
    the run's :class:`~phverify.run.options.Options` and where the files go."""

    options: Options
    report_dir: str
    cwd: str                      # the client's working directory: relative paths are read and written there
    progress_lines: bool
    debug: bool
    report_suffix: str = ""       # appended to the case's name in the report's file name (``_mpc``)


@dataclass
class CaseOutcome:
    """What checking one case file produced: its JSON document, its index row and the lines to print.
    The report and figures are already written (by whoever ran the case)."""

    name: str
    exit_code: int
    document: dict
    index_line: str
    stdout: list = field(default_factory=list)
    stderr: list = field(default_factory=list)


def check_case_file(path: Path, settings: CheckSettings) -> CaseOutcome:
    """Check one case file and write its report: the unit of ``phverify check`` (``--jobs``, ``--dask``)."""
    from phverify.report import figures, json_report, markdown, mpc_figures
    from phverify.report.io import write_atomic
    from phverify.run.case import load_case
    from phverify.run.executor import warm_imports
    from phverify.run.pipeline import analyse_case
    warm_imports()                   # the same process state for the first case of a process as for later ones
    start = time.perf_counter()
    report_dir = Path(settings.report_dir)
    report_dir, source = (report_dir if report_dir.is_absolute() else Path(settings.cwd) / report_dir,
                          path if Path(path).is_absolute() else Path(settings.cwd) / path)
    progress = (lambda line: print(f"  … {line}", file=sys.stderr, flush=True)) if settings.progress_lines else None
    try:
        case = dataclasses.replace(load_case(source), path=Path(path))   # reported as the user wrote it
        options = dataclasses.replace(settings.options, figure_dir=str(report_dir / path.stem), progress=progress)
        result = analyse_case(case, options)
        name = result.name + settings.report_suffix
        drawing = time.perf_counter()
        drawn = figures.draw(result, report_dir / name, report_dir)
        drawn["mpc"] = mpc_figures.draw(result, report_dir / name, report_dir)
        figure_seconds = time.perf_counter() - drawing
        text = markdown.render(result, options.seed, figures=drawn)
        document = json_report.case_json(result)
        document["run"]["figure_seconds"] = round(figure_seconds, 3)
        write_atomic(report_dir / f"{name}.md", text)   # last: a failure above writes nothing
    except Exception as err:   # refusals (PHVerifyError) and phverify bugs alike: one line, exit 2
        if settings.debug:
            raise
        if not isinstance(err, PHVerifyError):
            err = internal_error(err)
        line = error_line(err, path)
        reason = line.removeprefix("phverify: error: ")
        return CaseOutcome(path.stem, 2, json_report.error_json(path.stem, reason, path, source),
                           markdown.index_line(path.stem, 2, error=reason), stderr=[line])
    outcome = CaseOutcome(result.name, result.exit_code, document,
                          markdown.index_line(result.name, result.exit_code, result),
                          stdout=[summary_line(result, time.perf_counter() - start)])
    for c in result.contradictions:
        if c.found != "inconclusive":
            outcome.stdout.append(f"  contradiction: {c.scheme} {c.prop}: expected {c.expected}, found {c.found}")
    if result.unanalysed:
        outcome.stderr.append(_unanalysed_line(result, Path(settings.report_dir)))
    return outcome


def _unanalysed_line(result, report_dir: Path) -> str:
    from phverify.ocp.solution import ADVICE
    from phverify.properties.turnpike import advice_for
    first = result.unanalysed[0]
    finding = result.finding(first.scheme, first.prop)
    others = f" (and {len(result.unanalysed) - 1} more)" if len(result.unanalysed) > 1 else ""
    advice = advice_for(finding)
    evidence = " ".join(finding.evidence.split())
    if advice:   # replace the finding's generic hint by advice that matches the IPOPT status
        for kind in ADVICE.values():     # the evidence's short advice, whichever kind: said once, in full
            evidence = evidence.split("; " + kind.short)[0]
    return (f"phverify: inconclusive: {result.name}: {first.scheme} {first.prop} is inconclusive{others}: "
            f"{evidence}; {advice + '; ' if advice else ''}details in {report_dir / (result.name + '.md')}")


def run_check(args) -> int:
    from phverify.run.case import discover
    from phverify.run.options import Options

    began = time.perf_counter()
    check_output_paths(args)
    spec = executor_of(args)
    paths, skipped = discover(args.paths)        # bad paths and options are refused before the heavy imports
    folder_run = any(Path(p).is_dir() for p in args.paths)
    interactive = not args.quiet and sys.stderr.isatty()
    options = Options.build(
        schemes=args.scheme, checks=args.checks or None, step=args.step, seed=args.seed, timeout=args.timeout,
        horizons=args.horizons, gradient=args.gradient, requested="--scheme" if args.scheme else None,
        exact_horizons=args.exact_horizons, engine=args.engine, cross_check=args.cross_check,
        flags={"schemes": "--scheme", "checks": "--checks", "horizons": "--horizons", "engine": "--engine"})
    settings = CheckSettings(options, report_dir=args.report_dir, cwd=str(Path.cwd()),
                             progress_lines=interactive and spec.jobs == 1 and not spec.dask, debug=args.debug)
    from phverify.report import json_report, markdown
    from phverify.report.io import write_atomic
    from phverify.run.executor import run_unit_alone, run_units
    report_dir = Path(args.report_dir)
    for path in skipped:
        print(f"{path.name}: skipped (defines no `system`, so it is not a case)")
    if spec.jobs == 1 and not spec.dask:      # print each case's lines as soon as it is done
        outcomes = []
        for path in paths:
            outcomes.append(run_unit_alone(check_case_file, path, settings))
            _print_outcome(outcomes[-1])
    else:                                     # in parallel: print in case order once all are done
        outcomes = run_units(check_case_file, [(p, settings) for p in paths], spec, label="cases",
                             progress=interactive)
        for outcome in outcomes:
            _print_outcome(outcome)
    from phverify.run.pipeline import worst_exit
    worst = worst_exit(o.exit_code for o in outcomes)
    if folder_run:
        rows = [{"name": o.name, "exit_code": o.exit_code, "index_line": o.index_line} for o in outcomes]
        write_atomic(report_dir / "index.md", markdown.render_index(rows, skipped, report_dir))
    if args.json:
        write_atomic(args.json, json_report.dumps(json_report.run_json([o.document for o in outcomes], worst,
                                                                       skipped)))
    if folder_run or len(paths) > 1:
        print(final_line(outcomes, skipped, worst, time.perf_counter() - began))
    return worst


MPC_CHECKS = ("structure", "energy", "manifold", "dissipativity", "mpc")   # M, Assumption 8, Theorem 9: what predicts


def run_mpc(args) -> int:
    """``phverify mpc CASE``: the closed-loop MPC check of one case (with the checks that decide which
    result predicts it, no turnpike sweep), written to CASE_mpc.md beside the check's report."""
    from phverify.run.options import Options, positive_integers

    def options():
        overrides = {"horizons": positive_integers(args.horizons, "--horizons") if args.horizons else None,
                     "steps": args.steps, "terminal": args.terminal}
        return Options.build(schemes=args.scheme, checks=MPC_CHECKS, seed=args.seed, engine=args.engine,
                             requested="--scheme" if args.scheme else None, mpc=overrides,
                             flags={"schemes": "--scheme", "engine": "--engine"})
    return run_one_case(args, "mpc", options)


def run_compare(args) -> int:
    """``phverify compare CASE``: the case under every available scheme (those that cannot analyse it
    are listed with the reason), with the comparison table, written to CASE_compare.md."""
    from phverify.properties import DEFAULT_GROUPS
    from phverify.run.options import Options
    from phverify.schemes import AVAILABLE
    checks = DEFAULT_GROUPS + (("mpc",) if args.mpc else ())
    return run_one_case(args, "compare", lambda: Options.build(
        schemes=tuple(AVAILABLE), checks=checks, seed=args.seed, compare=True, mpc={} if args.mpc else None))


def run_one_case(args, command: str, options_of) -> int:
    """A command on exactly one case file (``mpc``, ``compare``): refuse bad paths first, build the
    options (``options_of()``), check the case, write CASE_<command>.md and, with --json, the JSON."""
    from phverify.report import json_report
    from phverify.report.io import write_atomic
    from phverify.run.case import discover
    check_output_paths(args)
    paths, _ = discover([args.case])
    if len(paths) != 1 or Path(args.case).is_dir():
        raise PHVerifyError(f"phverify {command} takes one case file, not {args.case}", "name one .py case file")
    interactive = not args.quiet and sys.stderr.isatty()
    settings = CheckSettings(options_of(), report_dir=args.report_dir, cwd=str(Path.cwd()),
                             progress_lines=interactive, debug=args.debug, report_suffix=f"_{command}")
    outcome = check_case_file(paths[0], settings)
    _print_outcome(outcome)
    if args.json:
        write_atomic(args.json, json_report.dumps(json_report.run_json([outcome.document], outcome.exit_code, [])))
    return outcome.exit_code


def _print_outcome(outcome: CaseOutcome) -> None:
    for line in outcome.stdout:
        print(line)
    for line in outcome.stderr:
        print(line, file=sys.stderr)


def final_line(outcomes, skipped, worst: int, seconds: float) -> str:
    """One line that ends a folder run: how many cases, how they ended, what was skipped."""
    counts = {code: sum(1 for o in outcomes if o.exit_code == code) for code in (0, 1, 2, 3)}
    words = {0: "as expected", 1: "contradicting expectations", 2: "not analysed", 3: "inconclusive"}
    parts = [f"{counts[c]} {words[c]}" for c in (0, 1, 3, 2) if counts[c]]
    skip = f"; {len(skipped)} file{'s' if len(skipped) != 1 else ''} skipped (no `system`)" if skipped else ""
    return (f"phverify: {len(outcomes)} case{'s' if len(outcomes) != 1 else ''}: {', '.join(parts) or 'none'}{skip}; "
            f"exit {worst} ({seconds:.1f} s)")


def internal_error(err: Exception) -> PHVerifyError:
    """An exception phverify did not anticipate: refused as 'cannot be analysed', not a traceback."""
    return PHVerifyError(f"internal error {type(err).__name__}: {err}",
                         "rerun with --debug for the traceback and report it as a phverify bug")


def error_line(err: Exception, path: Path | None = None) -> str:
    """``phverify: error: <case file>: <problem>; <fix>`` on exactly one line."""
    message = " ".join(str(err).split())
    if path is not None and not message.startswith(path.name):
        message = f"{path.name}: {message}"
    return f"phverify: error: {message}"


def summary_line(result, seconds: float) -> str:
    parts = []
    for scheme, sr in result.schemes.items():
        if sr.unsupported:
            parts.append(f"{scheme}: n/a")
            continue
        parts.append(f"{scheme}: " + " ".join(f"{f.name}={_status_word(result, scheme, f)}" for f in sr.findings))
    return f"{result.name}: exit {result.exit_code} ({seconds:.1f} s) | " + " | ".join(parts)


def _status_word(result, scheme, finding) -> str:
    """The status with why it is not counted against the case: ``(expected: <result>)`` from the
    theory, ``(expected: case)`` from the case's ``expect``, ``(observation)``."""
    e = result.expectation(scheme, finding)
    tag = {"theory": f" (expected: {e.by})", "case": " (expected: case)", "observation": " (observation)"}
    return finding.status.value + (tag.get(e.source, "") if not finding.status.holds else "")


if __name__ == "__main__":
    sys.exit(main())
