"""The registry of tunable numbers: sample counts, tolerances, start counts and solver
options, read from the modules that use them (UPPER_CASE module constants), so that one
call lists every knob and the JSON's ``run`` section records the values a result was
computed with. Change a value where it is defined; this module only collects them."""
from __future__ import annotations

import importlib

MODULES = ("phverify.properties.invertibility", "phverify.properties.energy_balance",
           "phverify.properties.manifold", "phverify.properties.assumption_8",
           "phverify.properties.strict_dissipativity", "phverify.properties.steady_state",
           "phverify.properties.turnpike", "phverify.ocp.transcription", "phverify.ocp.starts",
           "phverify.numeric.geometry",
           "phverify.certify.constant", "phverify.certify.positivity", "phverify.numeric.gradients",
           "phverify.numeric.implicit",
           "phverify.run.validation", "phverify.ocp.linear_qp", "phverify.ocp.interior_point",
           "phverify.ocp.step_qp", "phverify.core.discrete")


def tunables() -> dict:
    """{"module.NAME": value} for every number, tuple of numbers or options dict in MODULES."""
    out = {}
    for name in MODULES:
        try:
            module = importlib.import_module(name)
        except ImportError:
            continue
        short = name.removeprefix("phverify.")
        for key, value in vars(module).items():
            if key.isupper() and not key.startswith("_") and _plain(value):
                out[f"{short}.{key}"] = value
    return out


def _plain(value) -> bool:
    if isinstance(value, bool):
        return False
    if isinstance(value, (int, float)):
        return True
    if isinstance(value, dict):   # solver options; not message tables
        return bool(value) and all(isinstance(k, str) and (isinstance(v, (int, float)) or isinstance(v, str)
                                                           and len(v) <= 8) for k, v in value.items())
    return False
