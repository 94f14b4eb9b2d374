"""The Python entry point of the pipeline: :func:`check` runs a case as
``phverify check`` does (without writing reports) and returns its typed result."""
from __future__ import annotations

from pathlib import Path

from phverify.core.errors import DeclarationError


def check(path_or_case, *, schemes=None, checks=None, step=None, seed: int = 0, horizons=None,
          timeout: float | None = None, figure_dir=None, gradient: str | None = None, exact_horizons: bool = False,
          engine: str | None = None, cross_check: bool = False):
    """Verify one case and return its :class:`~phverify.run.pipeline.CaseResult`.

    ``path_or_case``: a case file path (str or Path) or a :class:`~phverify.Case` from
    :func:`~phverify.load_case`. ``schemes``: names from ``phverify.schemes.SCHEMES``
    (default: all; a scheme named here that cannot analyse the case raises
    :class:`~phverify.UnsupportedError`, while by default it is reported as not analysed).
    ``checks``: groups ``structure, energy, manifold, dissipativity, turnpike`` (default:
    all). ``step`` overrides the case's step h, ``horizons`` its horizons, ``timeout``
    limits each OCP solve (seconds), ``gradient`` (mean, coordinate or gonzalez) the DDR's discrete
    gradient for a general H, ``exact_horizons=True`` forbids the turnpike to add horizons when
    its growth fit needs more span. ``engine`` ("ipopt" or "fatrop") chooses the DT-OCPs' NLP
    solver and ``cross_check=True`` re-solves each best start with the other one. ``seed``
    fixes all randomness. ``figure_dir``, when given, is where the turnpike sweep may write its files (default: none).

    The result has ``.exit_code`` (0/1/2/3 as on the command line), ``.ok``,
    ``.finding(scheme, property)`` -> :class:`~phverify.Finding` (``.status``,
    ``.evidence``, ``.details``, ``.expected_by``), ``.contradictions`` and
    ``.expectation(scheme, finding)``. Bad input raises a
    :class:`~phverify.PHVerifyError` whose message names the problem and the fix.
    """
    from phverify.run.case import Case, load_case
    from phverify.run.options import Options
    from phverify.run.pipeline import analyse_case

    if isinstance(path_or_case, Case):
        case = path_or_case
    elif isinstance(path_or_case, (str, Path)):
        case = load_case(path_or_case)
    else:
        raise DeclarationError(f"check() got a {type(path_or_case).__name__}, not a case file path or a Case",
                               "pass a path to a case file or phverify.load_case(path)")
    options = Options.build(schemes=schemes, checks=checks, step=step, seed=seed, figure_dir=figure_dir,
                            timeout=timeout, horizons=horizons, gradient=gradient, exact_horizons=exact_horizons,
                            engine=engine, cross_check=cross_check,
                            requested="schemes=" if schemes is not None else None)
    return analyse_case(case, options)
