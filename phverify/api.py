"""The Python entry point of the pipeline: :func:`check` runs a case as
``phverify check`` does (without writing reports) and returns its typed result."""
from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from phverify.core.errors import DeclarationError


def _names(value, allowed, what: str, argument: str) -> tuple | None:
    if value is None:
        return None
    if isinstance(value, str):
        value = [v.strip() for v in value.split(",") if v.strip()]
    if not isinstance(value, Iterable):
        raise DeclarationError(f"{argument}={value!r} is not a list of {what}s", f"pass e.g. {argument}={list(allowed)[:1]}")
    chosen = tuple(dict.fromkeys(value))
    unknown = [v for v in chosen if v not in allowed]
    if unknown or not chosen:
        raise DeclarationError(f"{argument} names the unknown {what} {unknown[0] if unknown else '(none)'!r}",
                               f"pass a subset of {list(allowed)}")
    return chosen


def check(path_or_case, *, schemes=None, checks=None, step=None, seed: int = 0, horizons=None,
          timeout: float | None = None, figure_dir=None, gradient: str | None = None):
    """Verify one case and return its :class:`~phverify.run.pipeline.CaseResult`.

    ``path_or_case``: a case file path (str or Path) or a :class:`~phverify.Case` from
    :func:`~phverify.load_case`. ``schemes``: names from ``phverify.schemes.SCHEMES``
    (default: all; a scheme named here that cannot analyse the case raises
    :class:`~phverify.UnsupportedError`, while by default it is reported as not analysed).
    ``checks``: groups ``structure, energy, manifold, dissipativity, turnpike`` (default:
    all). ``step`` overrides the case's step h, ``horizons`` its horizons, ``timeout``
    limits each OCP solve (seconds), ``gradient`` (mean or coordinate) the DDR's discrete
    gradient for a general H. ``seed`` fixes all randomness. ``figure_dir``, when
    given, is where the turnpike sweep may write its files (default: none).

    The result has ``.exit_code`` (0/1/2 as on the command line), ``.ok``,
    ``.finding(scheme, property)`` -> :class:`~phverify.Finding` (``.status``,
    ``.evidence``, ``.details``, ``.expected_by``), ``.contradictions`` and
    ``.expectation(scheme, finding)``. Bad input raises a
    :class:`~phverify.PHVerifyError` whose message names the problem and the fix.
    """
    from phverify.run.pipeline import Options, analyse_case
    from phverify.run.case import Case, load_case
    from phverify.properties import GROUPS
    from phverify.schemes import SCHEMES

    if isinstance(path_or_case, Case):
        case = path_or_case
    elif isinstance(path_or_case, (str, Path)):
        case = load_case(path_or_case)
    else:
        raise DeclarationError(f"check() got a {type(path_or_case).__name__}, not a case file path or a Case",
                               "pass a path to a case file or phverify.load_case(path)")
    chosen = _names(schemes, SCHEMES, "scheme", "schemes")
    groups = _names(checks, GROUPS, "check", "checks")
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise DeclarationError(f"seed={seed!r} is not an integer", "pass seed=0 (or any int)")
    if horizons is not None:
        if isinstance(horizons, str):
            horizons = parse_horizons(horizons, "horizons=")
        horizons = tuple(horizons)
    options = Options(schemes=chosen or tuple(SCHEMES), checks=groups or GROUPS, step=step, seed=seed,
                      figure_dir=str(figure_dir) if figure_dir else None, timeout=timeout, horizons=horizons,
                      requested="schemes=" if chosen else None, gradient=gradient)
    return analyse_case(case, options)


def parse_horizons(text: str, flag: str = "--horizons") -> tuple:
    """``"10,20,40"`` -> (10, 20, 40); refuses anything but positive integers."""
    out = []
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        if not part.isdigit() or int(part) <= 0:
            raise DeclarationError(f"{flag} {text!r}: {part!r} is not a positive integer horizon",
                                   f"write {flag} 10,20,40 (positive integers, comma-separated)")
        out.append(int(part))
    if not out:
        raise DeclarationError(f"{flag} {text!r} names no horizon", f"write {flag} 10,20,40")
    return tuple(out)
