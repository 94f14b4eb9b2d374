"""One options object for a run, normalised once: the command line, the Python API, the
pytest plugin, the study and the bench all build an :class:`Options` with :meth:`Options.build`,
which checks every value and says how to fix a bad one. Lists of names go through one
validator (:func:`choose`), horizons through :func:`positive_integers`, and the step is turned
into an exact positive rational here (:func:`phverify.core.discrete.exact_step`)."""
from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from fractions import Fraction

import sympy as sp

from phverify.core.discrete import exact_step
from phverify.core.errors import DeclarationError


def choose(value, allowed: Iterable[str], what: str, flag: str, how: str | None = None) -> tuple[str, ...] | None:
    """The names in ``value`` (a comma-separated string or an iterable; None: not given), each
    once, in the order given; an unknown name or an empty list is refused naming ``flag``."""
    if value is None:
        return None
    allowed = tuple(allowed)
    if isinstance(value, str):
        value = [v.strip() for v in value.split(",") if v.strip()]
    if not isinstance(value, Iterable):
        raise DeclarationError(f"{flag}={value!r} is not a list of {what}s", f"pass e.g. {flag}={list(allowed)[:1]}")
    chosen = tuple(dict.fromkeys(value))
    unknown = [v for v in chosen if v not in allowed]
    if unknown or not chosen:
        raise DeclarationError(f"{flag} names the unknown {what} {unknown[0] if unknown else '(none)'!r}",
                               how or f"pass a subset of {list(allowed)}")
    return chosen


def positive_integers(text, flag: str = "--horizons") -> tuple[int, ...]:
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


def _number(value):
    """A step given as text (``--step 1/2``) read exactly: ``"1/2"`` -> Fraction(1, 2), ``"0.1"`` ->
    Fraction(1, 10); anything else unchanged (refused later with its own message)."""
    if not isinstance(value, str):
        return value
    try:
        return Fraction(value.strip())
    except (ValueError, ZeroDivisionError):
        raise DeclarationError(f"--step {value!r} is not a number", "write e.g. --step 1/2 or --step 0.1") from None


def _engine(engine: str | None, timeout: float | None, flags: dict[str, str]) -> str | None:
    """The engine name, checked: one of ocp.transcription.ENGINES; fatrop has no wall-clock limit."""
    from phverify.ocp.transcription import ENGINES
    if engine is None:
        return None
    flag = flags.get("engine", "engine=")
    if engine not in ENGINES:
        raise DeclarationError(f"{flag} {engine!r} is not an engine", f"use one of {', '.join(ENGINES)}")
    if engine == "fatrop" and timeout:
        raise DeclarationError("the fatrop engine has no wall-clock limit, so a timeout cannot be honoured",
                               f"drop the timeout or use {flag} ipopt")
    return engine


@dataclass(frozen=True)
class Options:
    """What to run and how. ``step``, ``horizons`` and ``gradient`` override the case's when
    given; ``requested`` says how the schemes were chosen explicitly (``--scheme``,
    ``schemes=``), or None: an explicitly requested scheme that cannot analyse the case is
    refused, while by default it is reported as not analysed."""

    schemes: tuple[str, ...]
    checks: tuple[str, ...]
    step: sp.Rational | None = None
    seed: int = 0
    figure_dir: str | None = None
    timeout: float | None = None                    # seconds per OCP solve
    progress: Callable[[str], None] | None = None   # receives progress lines, or None
    horizons: tuple[int, ...] | None = None
    gradient: str | None = None
    requested: str | None = None
    exact_horizons: bool = False                    # never add horizons (the turnpike may otherwise extend them)
    engine: str | None = None                       # the DT-OCP's NLP engine (None: ocp.transcription.ENGINE)
    cross_check: bool = False                       # re-solve each best start with the other engine
    mpc: dict | None = None                         # overrides of the case's MPCProblem: horizons, steps, terminal
    compare: bool = False                           # add the scheme comparison (phverify compare)
    plugins: tuple[str, ...] = ()                   # schemes of one's own as given (loaded again in a worker)

    @classmethod
    def build(cls, *, schemes=None, checks=None, step=None, seed: int = 0, figure_dir=None,
              timeout: float | None = None, progress=None, horizons=None, gradient: str | None = None,
              requested: str | None = None, exact_horizons: bool = False, engine: str | None = None,
              cross_check: bool = False, mpc: dict | None = None, compare: bool = False,
              flags: dict[str, str] | None = None) -> Options:
        """Check and normalise every option once. ``schemes``/``checks``: names (None: all);
        ``horizons``: positive integers or their comma-separated text; ``step``: any exact or
        float number > 0, or its text (``"1/2"``, ``"0.1"``). ``flags`` names the options as the
        caller's user wrote them (e.g.
        ``{"checks": "--checks"}``) so that a refusal points at the right flag."""
        from phverify.properties import DEFAULT_GROUPS, GROUPS
        from phverify.schemes import AVAILABLE, SCHEMES
        from phverify.schemes.plugins import is_plugin, load_scheme
        flags = flags or {}
        if isinstance(schemes, str):
            schemes = [s.strip() for s in schemes.split(",") if s.strip()]
        plugins = tuple(s for s in schemes or () if s not in AVAILABLE and is_plugin(s))
        schemes = [load_scheme(s) if s in plugins else s for s in schemes] if schemes is not None else None
        chosen = choose(schemes, AVAILABLE, "scheme", flags.get("schemes", "schemes"))
        groups = choose(checks, GROUPS, "check", flags.get("checks", "checks"))
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise DeclarationError(f"seed={seed!r} is not an integer", "pass seed=0 (or any int)")
        if horizons is not None:
            horizons = (positive_integers(horizons, flags.get("horizons", "horizons="))
                        if isinstance(horizons, str) else tuple(horizons))
        return cls(schemes=chosen or tuple(SCHEMES), checks=groups or DEFAULT_GROUPS,
                   step=exact_step(_number(step)) if step is not None else None, seed=seed,
                   figure_dir=str(figure_dir) if figure_dir else None, timeout=timeout, progress=progress,
                   horizons=horizons, gradient=gradient, requested=requested, exact_horizons=exact_horizons,
                   engine=_engine(engine, timeout, flags), cross_check=bool(cross_check),
                   mpc=None if mpc is None else {k: v for k, v in mpc.items() if v is not None}, compare=compare,
                   plugins=plugins)
