"""The machine-readable result (docs/design.md, "JSON")."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from phverify.properties.turnpike import advice_for, sweep_of
from phverify.run.pipeline import CaseResult


def case_json(result: CaseResult) -> dict:
    """One case: every scheme maps property names to findings; an unsupported scheme has
    every selected property ``skipped`` with the reason; model facts sit under ``models``."""
    from phverify.properties import REGISTRY
    schemes, models = {}, {}
    for scheme, sr in result.schemes.items():
        if sr.unsupported:
            schemes[scheme] = _with_aliases({p.name: {"status": "skipped", "evidence": sr.unsupported}
                                             for p in REGISTRY if p.group in result.checks})
            models[scheme] = {"supported": False, "reason": sr.unsupported}
            continue
        schemes[scheme] = _with_aliases({f.name: _finding_json(result, scheme, f) for f in sr.findings})
        assert sr.model is not None, "analyse_scheme leaves the model None only when the scheme is unsupported"
        models[scheme] = {"supported": True, "dissipation_factor": sr.model.factor_description,
                          **({"rounded": sr.model.rounded,
                              "exact_under_rounding": list(sr.model.exact_under_rounding)} if sr.model.rounded else {})}
    return {
        "name": result.name,
        "file": str(result.case.path),
        "sha256": result.sha256,
        "exit_code": result.exit_code,
        "step": str(result.step),
        "region": result.region.to_json() if result.region else None,
        "structure": {f.name: f.to_json() for f in result.structure},
        "schemes": schemes,
        "models": models,
        "contradictions": [vars(c) for c in result.contradictions],
        "ocp_engine": {"engine": result.engine, "cross_check": result.cross_check},
        **({"comparison": [row.to_json() for row in result.comparison]} if result.comparison is not None else {}),
        # the only part that varies between identical runs: wall-clock times
        "run": {"tunables": _tunables(),
                "scheme_seconds": {s: round(sr.seconds, 3) for s, sr in result.schemes.items()},
                "solve_seconds": {s: sweep.solve_seconds for s, sr in result.schemes.items()
                                  for sweep in map(sweep_of, sr.findings) if sweep is not None}},
    }


def _with_aliases(by_name: dict) -> dict:
    """Each property under its name and, for one release, under its former names too
    (``assumption_1`` for ``assumption_8``), placed where the former name stood."""
    from phverify.properties import BY_NAME
    out = {}
    for name, value in by_name.items():
        for alias in BY_NAME[name].aliases:
            out[alias] = value
        out[name] = value
    return out


def _finding_json(result: CaseResult, scheme: str, finding) -> dict:
    """The finding plus what it was measured against: ``expected`` (holds / failed / ...)
    and ``expected_source`` (case, theory, default); ``expected_by`` names the paper's result."""
    out = finding.to_json()
    e = result.expectation(scheme, finding)
    out["expected"] = e.expected
    out["expected_source"] = e.source
    advice = advice_for(finding)
    if advice:
        out["solver_advice"] = advice
    return out


def _tunables() -> dict:
    from phverify.run.tunables import tunables
    return tunables()


def error_json(name: str, message: str, path=None, source=None) -> dict:
    """A case that could not be analysed; ``path`` as the user wrote it, ``source`` where the file is
    read (they differ on a Dask worker in another directory)."""
    out = {"name": name, "exit_code": 2, "error": message, "schemes": {}}
    if path is not None:
        from phverify.run.case import sha256_hex
        out["file"] = str(path)
        try:
            out["sha256"] = sha256_hex(Path(source if source is not None else path).read_bytes())
        except OSError:
            out["sha256"] = None
    return out


def run_json(documents: list, exit_code: int, skipped=()) -> dict:
    """The top level of ``--json``: the run's exit code, the phverify version, the cases
    and the files a folder run skipped (no ``system``)."""
    from phverify.core.version import __version__
    return {"phverify_version": __version__, "exit_code": exit_code, "cases": documents,
            "skipped": [{"file": str(p), "reason": "defines no `system`"} for p in skipped]}


def _default(obj):
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return str(obj)


def dumps(document: dict) -> str:
    return json.dumps(document, indent=2, default=_default, sort_keys=False) + "\n"
