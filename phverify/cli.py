"""Command line: ``phverify check PATH...``, ``phverify new NAME`` and ``phverify bench``.

Exit codes: 0 every finding matches the case's expectations, 1 some finding
contradicts them, 2 a case could not be analysed (one-line message on stderr).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .errors import PHVerifyError
from .properties import GROUPS
from .schemes import SCHEMES


def build_parser() -> argparse.ArgumentParser:
    from . import __version__
    parser = argparse.ArgumentParser(prog="phverify", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"phverify {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    check = sub.add_parser("check", help="verify case files or folders of them")
    check.add_argument("paths", nargs="+", metavar="PATH")
    check.add_argument("--report-dir", default="reports", help="where reports go (default: reports)")
    check.add_argument("--json", metavar="FILE", help="write the machine-readable result to FILE")
    check.add_argument("--step", type=float, help="override the case's step size h")
    check.add_argument("--scheme", action="append", choices=sorted(SCHEMES), help="restrict schemes (repeatable)")
    check.add_argument("--seed", type=int, default=0, help="fixes all randomness (default 0)")
    check.add_argument("--checks", help=f"comma-separated subset of {','.join(GROUPS)}")
    check.add_argument("--horizons", metavar="N1,N2,...", help="override the case's horizons, e.g. 10,20,40,80")
    check.add_argument("--timeout", type=float, help="seconds per OCP solve (a solve that hits it is inconclusive)")
    check.add_argument("--gradient", choices=("mean", "coordinate"),
                       help="the DDR's discrete gradient for a general H (default: the case's, else mean)")
    _executor_flags(check, "the cases")
    check.add_argument("--quiet", action="store_true", help="no progress lines")
    check.add_argument("--debug", action="store_true", help="show tracebacks")
    new = sub.add_parser("new", help="write a commented template case file NAME.py that passes `phverify check`")
    new.add_argument("name", metavar="NAME", help="file to write (NAME or NAME.py)")
    new.add_argument("--force", action="store_true", help="overwrite an existing file")
    bench = sub.add_parser("bench", help="run the benchmarks and print their timings")
    bench.add_argument("--sizes", default="10,20,40", help="state dimensions of the chain benchmark")
    bench.add_argument("--quick", action="store_true",
                       help="only the issue-12 rows at their smaller sizes (under a minute)")
    study = sub.add_parser("study", help="a step-size study of one case (schemes ddr, midpoint, exact)")
    study.add_argument("case", metavar="CASE")
    study.add_argument("--steps", required=True, metavar="H1,H2,...", help="step sizes, exact as written, e.g. 1,1/2,1/10")
    study.add_argument("--times", default="10,20,40", metavar="T1,T2,...",
                       help="physical horizons T (N = round(T/h)); default 10,20,40")
    study.add_argument("--schemes", metavar="S1,S2", help="comma-separated subset of ddr,midpoint,exact (default all)")
    study.add_argument("--json", metavar="FILE", help="write the study document to FILE")
    study.add_argument("--report-dir", default="reports", help="where the Markdown study report goes (default: reports)")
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


def executor_of(args):
    from .executor import ExecutorSpec
    return ExecutorSpec(jobs=args.jobs, dask=args.dask)


def run_study_command(args) -> int:
    from .report import json_report, study_report
    from .report.io import write_atomic
    from .study import parse_schemes, run_study
    began = time.perf_counter()
    document = run_study(args.case, args.steps, args.times, parse_schemes(args.schemes), params=args.param,
                         executor=executor_of(args))
    name = document["study"]["case"]
    report_dir = Path(args.report_dir)
    report = report_dir / f"{name}_study.md"
    report.parent.mkdir(parents=True, exist_ok=True)
    drawn = study_report.draw(document, report_dir / f"{name}_study", report_dir)
    write_atomic(report, study_report.render_markdown(document, drawn))
    if args.json:
        write_atomic(args.json, json_report.dumps(document))
    rows = document["study"]["rows"]
    unsolved = sum(1 for r in rows if r["solver_status"] != "skipped" and not r["success"])
    print(f"{name}: study of {len(rows)} rows in {time.perf_counter() - began:.1f} s"
          f"{f'; {unsolved} solves did not succeed' if unsolved else ''}; report {report}")
    return 2 if unsolved else 0


def parse_checks(text: str | None) -> tuple:
    if not text:
        return GROUPS
    chosen = tuple(c.strip() for c in text.split(",") if c.strip())
    unknown = [c for c in chosen if c not in GROUPS]
    if unknown or not chosen:
        raise PHVerifyError(f"--checks names unknown check {unknown[0] if unknown else '(none)'!r}",
                            f"use a comma-separated subset of {','.join(GROUPS)}")
    return chosen


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command == "bench":
            from .bench import run_benchmarks
            return run_benchmarks(args)
        if args.command == "new":
            from .templates import write_template
            path = write_template(args.name, force=args.force)
            print(f"wrote {path}; run: phverify check {path}")
            return 0
        if args.command == "study":
            return run_study_command(args)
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
        print("phverify: interrupted; reports written so far are complete, none is half-written", file=sys.stderr)
        return 130


def run_check(args) -> int:
    from .pipeline import Options, analyse_case, solver_advice
    from .api import parse_horizons
    from .case import discover, load_case
    from .report import json_report, markdown
    from .report.io import write_atomic

    began = time.perf_counter()
    checks = parse_checks(args.checks)
    horizons = parse_horizons(args.horizons) if args.horizons is not None else None
    paths, skipped = discover(args.paths)
    folder_run = any(Path(p).is_dir() for p in args.paths)
    schemes = tuple(dict.fromkeys(args.scheme)) if args.scheme else tuple(SCHEMES)
    progress = None if args.quiet or not sys.stderr.isatty() else (
        lambda line: print(f"  … {line}", file=sys.stderr, flush=True))
    report_dir = Path(args.report_dir)
    documents, rows, worst = [], [], 0
    for path in skipped:
        print(f"{path.name}: skipped (defines no `system`, so it is not a case)")
    for path in paths:
        start = time.perf_counter()
        try:
            case = load_case(path)
            options = Options(schemes=schemes, checks=checks, step=args.step, seed=args.seed,
                              figure_dir=str(report_dir / path.stem), timeout=args.timeout, progress=progress,
                              horizons=horizons, requested="--scheme" if args.scheme else None,
                              gradient=args.gradient)
            result = analyse_case(case, options)
            from .report import figures
            drawn = figures.draw(result, report_dir / result.name, report_dir)
            text = markdown.render(result, args.seed, figures=drawn)
            document = json_report.case_json(result)
            write_atomic(report_dir / f"{result.name}.md", text)   # last: a failure above writes nothing
        except Exception as err:   # refusals (PHVerifyError) and phverify bugs alike: one line, exit 2
            if args.debug:
                raise
            if not isinstance(err, PHVerifyError):
                err = internal_error(err)
            line = error_line(err, path)
            print(line, file=sys.stderr)
            documents.append(json_report.error_json(path.stem, line.removeprefix("phverify: error: "), path))
            rows.append({"name": path.stem, "exit_code": 2, "error": line.removeprefix("phverify: error: ")})
            worst = max(worst, 2)
            continue
        documents.append(document)
        rows.append({"name": result.name, "exit_code": result.exit_code, "result": result})
        worst = max(worst, result.exit_code)
        print(summary_line(result, time.perf_counter() - start))
        for c in result.contradictions:
            if c.found != "inconclusive":
                print(f"  contradiction: {c.scheme} {c.prop}: expected {c.expected}, found {c.found}")
        if result.unanalysed:
            first = result.unanalysed[0]
            finding = result.finding(first.scheme, first.prop)
            others = f" (and {len(result.unanalysed) - 1} more)" if len(result.unanalysed) > 1 else ""
            advice = solver_advice(finding) if finding.name == "turnpike" else None
            evidence = " ".join(finding.evidence.split())
            if advice:   # replace the finding's generic hint by advice that matches the IPOPT status
                evidence = evidence.split("; raise --timeout")[0]
            print(f"phverify: error: {result.name}: {first.scheme} {first.prop} is inconclusive{others}: "
                  f"{evidence}; {advice + '; ' if advice else ''}details in {report_dir / (result.name + '.md')}",
                  file=sys.stderr)
    if folder_run:
        write_atomic(report_dir / "index.md", markdown.render_index(rows, skipped, report_dir))
    if args.json:
        write_atomic(args.json, json_report.dumps(json_report.run_json(documents, worst, skipped)))
    if folder_run or len(paths) > 1:
        print(final_line(rows, skipped, worst, time.perf_counter() - began))
    return worst


def final_line(rows, skipped, worst: int, seconds: float) -> str:
    """One line that ends a folder run: how many cases, how they ended, what was skipped."""
    counts = {code: sum(1 for r in rows if r["exit_code"] == code) for code in (0, 1, 2)}
    words = {0: "as expected", 1: "contradicting expectations", 2: "not analysed"}
    parts = [f"{counts[c]} {words[c]}" for c in (0, 1, 2) if counts[c]]
    skip = f"; {len(skipped)} file{'s' if len(skipped) != 1 else ''} skipped (no `system`)" if skipped else ""
    return (f"phverify: {len(rows)} case{'s' if len(rows) != 1 else ''}: {', '.join(parts) or 'none'}{skip}; "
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
    e = result.expectation(scheme, finding)
    return finding.status.value + (f" (expected: {e.by})" if e.source == "theory" else "")


if __name__ == "__main__":
    sys.exit(main())
