"""Loading case files: Python files that define ``system`` and optionally ``problem``,
``step`` and ``expect`` (DESIGN.md, "Case files")."""
from __future__ import annotations

import runpy
from dataclasses import dataclass, field
from pathlib import Path

from .errors import CaseError, PHVerifyError
from .model import PHSystem, TransitionProblem
from .schemes import SCHEMES, exact_step

EXPECTABLE = ("energy_balance", "invertibility", "manifold", "assumption_1", "strict_dissipativity",
              "steady_state", "turnpike")
OUTCOMES = ("holds", "failed", "inconclusive", "skipped")


@dataclass
class Case:
    path: Path
    system: PHSystem
    problem: TransitionProblem | None = None
    step: object = 1
    expect: dict = field(default_factory=dict)
    claims: dict = field(default_factory=dict)   # the paper's stated values per scheme, shown beside ours

    @property
    def name(self) -> str:
        return self.path.stem

    def expected(self, scheme: str, prop: str) -> str:
        return self.expect.get(scheme, {}).get(prop, "holds")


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
        raise CaseError(f"{path.name}:{err.lineno}: syntax error: {err.msg}", "fix the Python syntax of the case file") \
            from None
    except Exception as err:  # the case file's own code failed
        raise CaseError(f"{path.name}: the case file raised {type(err).__name__}: {err}",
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
            problem.check_dimension(system.n)
        except PHVerifyError as err:
            raise type(err)(f"{path.name}: {err.problem}", err.fix) from None
    step = namespace.get("step", 1)
    try:
        exact_step(step)
    except PHVerifyError as err:
        raise type(err)(f"{path.name}: {err.problem}", err.fix) from None
    expect = _expectations(path, namespace.get("expect", {}))
    claims = namespace.get("claims", {})
    if not isinstance(claims, dict):
        raise CaseError(f"{path.name}: `claims` is not a dict", 'write claims = {"ddr": {"kernel_dim": 1}}')
    return Case(path, system, problem, step, expect, claims)


def _expectations(path: Path, expect) -> dict:
    if not isinstance(expect, dict):
        raise CaseError(f"{path.name}: `expect` is not a dict", 'write expect = {"midpoint": {"turnpike": "failed"}}')
    for scheme, props in expect.items():
        if scheme not in SCHEMES:
            raise CaseError(f"{path.name}: expect names the unknown scheme {scheme!r}", f"use {', '.join(SCHEMES)}")
        if not isinstance(props, dict):
            raise CaseError(f"{path.name}: expect[{scheme!r}] is not a dict", 'write {"turnpike": "failed"}')
        for prop, outcome in props.items():
            if prop not in EXPECTABLE:
                raise CaseError(f"{path.name}: expect names the unknown property {prop!r}",
                                f"use one of {', '.join(EXPECTABLE)}")
            if outcome not in OUTCOMES:
                raise CaseError(f"{path.name}: expect[{scheme!r}][{prop!r}] = {outcome!r} is not an outcome",
                                f"use one of {', '.join(OUTCOMES)}")
    return expect


def find_cases(paths) -> list[Path]:
    """Expand folders into their *.py case files (sorted); refuse missing paths."""
    found = []
    for p in map(Path, paths):
        if p.is_dir():
            files = sorted(f for f in p.glob("*.py") if not f.name.startswith("_"))
            if not files:
                raise CaseError(f"folder {p} holds no case files (*.py)", "point phverify at a case file or a folder of them")
            found.extend(files)
        elif p.is_file():
            found.append(p)
        else:
            raise CaseError(f"{p} does not exist", "check the path (a .py case file or a folder of them)")
    return found
