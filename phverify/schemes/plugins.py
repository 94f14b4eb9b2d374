"""Schemes of one's own (README, "Schemes of your own"). A scheme is any object or module with

    NAME: str                                     the name reports and JSON use
    supports(system) -> str | None                None when it can discretise the system, else why not
    discretize(system, h, gradient) -> DiscreteModel   (phverify.schemes.linear.linear_model builds one
                                                  from exact matrices)

given as ``path/to/scheme.py`` (the module itself), ``package.module:object``, or registered by an
installed package under the entry-point group ``phverify.schemes`` (the entry point's name is the
name to ask for). :func:`load_scheme` checks the protocol, refusing a violation in one line, and
registers the scheme in ``phverify.schemes.AVAILABLE`` for this process.
"""
from __future__ import annotations

import importlib
import importlib.util
from importlib.metadata import entry_points
from pathlib import Path

from phverify.core.errors import DeclarationError
from phverify.schemes import AVAILABLE

ENTRY_POINT_GROUP = "phverify.schemes"
_LOADED: dict[str, str] = {}     # spec -> the name it registered (loading a spec twice is a no-op)


def is_plugin(spec: str) -> bool:
    """Whether ``spec`` names a scheme of one's own: a .py path, module:object or an entry point."""
    return spec.endswith(".py") or ":" in spec or any(ep.name == spec for ep in entry_points(group=ENTRY_POINT_GROUP))


def load_scheme(spec: str) -> str:
    """The registered name of the scheme ``spec`` (a built-in name, a .py file, module:object or an
    entry point's name), loading and checking it first when it is not registered yet."""
    if spec in AVAILABLE:
        return spec
    if _LOADED.get(spec) in AVAILABLE:
        return _LOADED[spec]
    if spec.endswith(".py"):
        scheme = _from_file(Path(spec))
    elif ":" in spec:
        scheme = _from_object(spec)
    else:
        scheme = _from_entry_point(spec)
    check_protocol(scheme, spec)
    known = AVAILABLE.get(scheme.NAME)
    if known is not None and known is not scheme:
        raise DeclarationError(f"scheme {spec} calls itself {scheme.NAME!r}, a name already taken",
                               "give the scheme another NAME")
    AVAILABLE[scheme.NAME] = scheme
    _LOADED[spec] = scheme.NAME
    return scheme.NAME


def _from_file(path: Path):
    if not path.is_file():
        raise DeclarationError(f"scheme file {path} does not exist", "give the path of a .py file defining NAME, "
                               "supports and discretize")
    spec = importlib.util.spec_from_file_location(f"phverify_scheme_{path.stem}", path)
    assert spec is not None and spec.loader is not None, "a .py path always has a loader"
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except Exception as err:   # the user's file failed to run
        raise DeclarationError(f"scheme file {path} raised {type(err).__name__}: {err}",
                               "fix the file so that it imports with plain python") from None
    return module


def _from_object(spec: str):
    module_name, _, attribute = spec.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as err:
        raise DeclarationError(f"scheme {spec}: cannot import {module_name} ({err})",
                               "install the package or put it on PYTHONPATH") from None
    if not hasattr(module, attribute):
        raise DeclarationError(f"scheme {spec}: {module_name} has no {attribute!r}", "name an object it defines")
    return getattr(module, attribute)


def _from_entry_point(name: str):
    found = [ep for ep in entry_points(group=ENTRY_POINT_GROUP) if ep.name == name]
    if not found:
        raise DeclarationError(f"unknown scheme {name!r}", f"use one of {', '.join(AVAILABLE)}, a path/to/scheme.py, "
                               f"module:object, or an installed '{ENTRY_POINT_GROUP}' entry point")
    return found[0].load()


def check_protocol(scheme, spec: str) -> None:
    """Refuse, in one line, a scheme without a string NAME or callable supports and discretize."""
    name = getattr(scheme, "NAME", None)
    if not isinstance(name, str) or not name.isidentifier():
        raise DeclarationError(f"scheme {spec} has no NAME (a string that is a Python identifier)",
                               "define NAME = 'my_scheme'")
    for attribute in ("supports", "discretize"):
        if not callable(getattr(scheme, attribute, None)):
            raise DeclarationError(f"scheme {spec} has no callable {attribute}",
                                   "define supports(system) -> str | None and discretize(system, h, gradient)")
