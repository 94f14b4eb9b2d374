"""Loading case files: Python files that define ``system`` and optionally ``problem``,
``step`` and ``expect`` (docs/design.md, "Case files")."""
from __future__ import annotations

import hashlib
import math
import runpy
from dataclasses import dataclass, field
from pathlib import Path

import sympy as sp

from phverify.core.errors import CaseError, DeclarationError, PHVerifyError
from phverify.core.model import MPCProblem, PHSystem, TransitionProblem
from phverify.core.qq import to_exact
from phverify.run.validation import check_free_symbols
from phverify.schemes import AVAILABLE, exact_step

OUTCOMES = ("holds", "failed", "inconclusive", "skipped", "not-applicable", "vacuous")


def sha256_hex(data: bytes) -> str:
    """The SHA-256 of a case file's bytes (reports and JSON name the exact file they came from)."""
    return hashlib.sha256(data).hexdigest()


@dataclass
class Case:
    path: Path
    system: PHSystem
    problem: TransitionProblem | None = None
    step: sp.Rational = sp.Integer(1)
    expect: dict = field(default_factory=dict)
    claims: dict = field(default_factory=dict)   # the paper's stated values per scheme, shown beside ours
    gradient: str = "mean"                        # the DDR's discrete gradient (Definition 5): mean or coordinate
    source: bytes | None = None                   # the file as loaded (a Dask worker may not see `path`)
    mpc: MPCProblem | None = None                 # the closed-loop MPC problem, bounds filled in from `problem`

    @property
    def name(self) -> str:
        """The case's name: the file name without ``.py``."""
        return self.path.stem

    def expected(self, scheme: str, prop: str) -> str:
        """The case's own expectation, ``holds`` when it states none (see also
        :func:`phverify.run.pipeline.expectation`, which adds the paper's predictions)."""
        return self.expect.get(scheme, {}).get(prop, "holds")

    def explicit(self, scheme: str, prop: str) -> str | None:
        """The outcome the case file's ``expect`` states for (scheme, prop), or None."""
        return self.expect.get(scheme, {}).get(prop)

    @property
    def sha256(self) -> str:
        """SHA-256 of the case file's bytes as loaded."""
        return sha256_hex(self.source if self.source is not None else self.path.read_bytes())

    @property
    def text(self) -> str:
        """The case file's text, as loaded."""
        return (self.source if self.source is not None else self.path.read_bytes()).decode("utf-8")


def load_case(path) -> Case:
    """Run the case file in a fresh namespace and collect its declarations."""
    path = Path(path)
    if not path.is_file():
        raise CaseError(f"case file {path} does not exist", "check the path (a .py case file or a folder of them)")
    try:
        namespace = runpy.run_path(str(path), run_name="__phverify_case__")
    except PHVerifyError as err:
        raise type(err)(f"{path.name}: {err.problem}", err.fix) from None
    except SyntaxError as err:
        raise CaseError(f"{path.name}:{err.lineno}: syntax error: {err.msg}",
                        "fix the Python syntax of the case file") \
            from None
    except SystemExit as err:  # sys.exit() in a case file must not end phverify
        raise CaseError(f"{path.name}: the case file called sys.exit({err.code!r})",
                        "remove the sys.exit call; a case file only defines names") from None
    except Exception as err:  # the case file's own code failed
        message = " ".join(str(err).split()) or "(no message)"
        raise CaseError(f"{path.name}: the case file raised {type(err).__name__}: {message}",
                        "fix the case file so that it runs with plain `python`") from None
    system = namespace.get("system")
    if system is None:
        raise CaseError(f"{path.name} defines no `system`", "add system = phverify.PHSystem(...)")
    if not isinstance(system, PHSystem):
        raise CaseError(f"{path.name}: `system` is a {type(system).__name__}, not a phverify.PHSystem",
                        "define system = phverify.PHSystem(states=..., J=..., R=..., B=..., Q=...)")
    problem = namespace.get("problem")
    if problem is not None and not isinstance(problem, TransitionProblem):
        raise CaseError(f"{path.name}: `problem` is a {type(problem).__name__}, not a phverify.TransitionProblem",
                        "define problem = phverify.TransitionProblem(x0=..., xN=..., u_max=..., horizons=...)")
    if problem is not None:
        try:
            problem.check_dimension(system.n, system.m)
            check_free_symbols(system)   # before evaluating at x0, xN: a stray symbol has no value there
            check_defined(system, problem)
        except PHVerifyError as err:
            raise type(err)(f"{path.name}: {err.problem}", err.fix) from None
    try:
        step = exact_step(namespace.get("step", 1))     # the case's h, as an exact rational from here on
    except PHVerifyError as err:
        raise type(err)(f"{path.name}: {err.problem}", err.fix) from None
    expect = _expectations(path, namespace.get("expect", {}))
    claims = namespace.get("claims", {})
    if not isinstance(claims, dict):
        raise CaseError(f"{path.name}: `claims` is not a dict", 'write claims = {"ddr": {"kernel_dim": 1}}')
    from phverify.schemes.gradients import GRADIENTS
    gradient = namespace.get("gradient", "mean")
    if gradient not in GRADIENTS:
        raise CaseError(f"{path.name}: gradient = {gradient!r} is not a discrete gradient",
                        f"write gradient = {GRADIENTS[0]!r} (or {GRADIENTS[1]!r})")
    return Case(path, system, problem, step, expect, claims, gradient, path.read_bytes(),
                _mpc_of(path, namespace.get("mpc"), system, problem))


def _mpc_of(path: Path, mpc, system: PHSystem, problem: TransitionProblem | None) -> MPCProblem | None:
    """The case's ``mpc`` (an MPCProblem), checked against the system's dimensions, with the
    TransitionProblem's bounds wherever its own are None."""
    if mpc is None:
        return None
    if not isinstance(mpc, MPCProblem):
        raise CaseError(f"{path.name}: `mpc` is a {type(mpc).__name__}, not a phverify.MPCProblem",
                        "define mpc = phverify.MPCProblem(x0=..., target=..., terminal='equality')")
    try:
        mpc.check_dimension(system.n, system.m)
        return mpc.with_bounds_of(problem)
    except PHVerifyError as err:
        raise type(err)(f"{path.name}: {err.problem}", err.fix) from None


def _expectations(path: Path, expect) -> dict:
    """The case's ``expect``, checked, with former property names (``assumption_1``) renamed."""
    from phverify.properties import ALIASES, BY_NAME
    if not isinstance(expect, dict):
        raise CaseError(f"{path.name}: `expect` is not a dict", 'write expect = {"midpoint": {"turnpike": "failed"}}')
    for scheme, props in expect.items():
        if scheme not in AVAILABLE:
            raise CaseError(f"{path.name}: expect names the unknown scheme {scheme!r}", f"use {', '.join(AVAILABLE)}")
        if not isinstance(props, dict):
            raise CaseError(f"{path.name}: expect[{scheme!r}] is not a dict", 'write {"turnpike": "failed"}')
        for prop, outcome in props.items():
            if prop not in BY_NAME and prop not in ALIASES:
                raise CaseError(f"{path.name}: expect names the unknown property {prop!r}",
                                f"use one of {', '.join(BY_NAME)}")
            if outcome not in OUTCOMES:
                raise CaseError(f"{path.name}: expect[{scheme!r}][{prop!r}] = {outcome!r} is not an outcome",
                                f"use one of {', '.join(OUTCOMES)}")
    return {scheme: {ALIASES.get(p, p): o for p, o in props.items()} for scheme, props in expect.items()}


def defines_system(path: Path) -> bool:
    """Whether the file assigns a module-level name ``system`` (read with ``ast``, never
    run): folder runs skip helper modules and test files that define no case. A file
    that cannot be parsed, or that uses ``from ... import *``, counts as a case, so its
    problem is reported instead of silently skipped."""
    import ast
    try:
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    except (SyntaxError, UnicodeDecodeError, ValueError):
        return True
    for node in tree.body:
        targets = []
        if isinstance(node, ast.Assign):
            targets = node.targets
        elif isinstance(node, (ast.AnnAssign, ast.AugAssign)):
            targets = [node.target]
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef)) and node.name == "system":
            return True
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            for alias in node.names:
                if alias.name == "*" or (alias.asname or alias.name.split(".")[0]) == "system":
                    return True
        elif isinstance(node, (ast.If, ast.Try, ast.With)):
            return True   # a conditional definition: let the loader decide
        for target in targets:
            for sub in ast.walk(target):
                if isinstance(sub, ast.Name) and sub.id == "system":
                    return True
    return False


def discover(paths) -> tuple[list[Path], list[Path]]:
    """(case files, skipped files): folders expand into their *.py files (sorted); a file
    in a folder that defines no ``system`` is skipped (a helper module, a test file); a
    file named explicitly is always a case. Missing paths and folders without any case
    file are refused."""
    found: list[Path] = []
    skipped: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            files = sorted(f for f in p.glob("*.py") if not f.name.startswith("_"))
            cases = [f for f in files if defines_system(f)]
            if not cases:
                what = "no case files (*.py)" if not files else \
                    f"no case files (*.py defining `system`; skipped {', '.join(f.name for f in files)})"
                raise CaseError(f"folder {p} holds {what}", "point phverify at a case file or a folder of them")
            found.extend(cases)
            skipped.extend(f for f in files if f not in cases)
        elif p.is_file():
            found.append(p)
        else:
            raise CaseError(f"{p} does not exist", "check the path (a .py case file or a folder of them)")
    return found, skipped


def check_defined(system: PHSystem, problem: TransitionProblem) -> None:
    """Refuse J, R, R_sqrt with an entry that is undefined (division by zero, nan) or not
    real at x0 or xN: every scheme evaluates them there, and a silent inf/nan would turn
    into a meaningless report."""
    for label, point in (("x0", problem.x0), ("xN", problem.xN)):
        values = {s: to_exact(v) for s, v in zip(system.states, point)}
        shown = ", ".join(f"{v:g}" for v in point)
        for name in ("J", "R", "R_sqrt"):
            M = getattr(system, name)
            if M is None or not M.free_symbols:         # constant (a linear system): defined everywhere
                continue
            for i in range(M.rows):
                for j in range(M.cols):
                    entry = M[i, j]
                    if not entry.free_symbols:
                        continue
                    value = entry.xreplace(values)
                    if value.free_symbols:   # a symbol that is not a state: validation names it
                        continue
                    problem_with = _undefined(value)
                    if problem_with:
                        raise DeclarationError(
                            f"{name}[{i},{j}] = {entry} is {problem_with} at {label} = ({shown})",
                            f"make {name} finite and real at x0 and xN, or move {label} away from that point")


def _undefined(value) -> str | None:
    """'undefined' / 'not real' for an exact value, None if it is a finite real number."""
    if value.has(sp.zoo, sp.nan, sp.oo, -sp.oo):
        return "undefined"
    try:
        number = complex(value.evalf(30))
    except (TypeError, ValueError, ZeroDivisionError):
        return "undefined"
    if not (math.isfinite(number.real) and math.isfinite(number.imag)):
        return "undefined"
    if abs(number.imag) > 1e-12 * max(1.0, abs(number.real)):
        return "not real"
    return None
