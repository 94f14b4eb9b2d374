"""pytest plugin (entry point ``pytest11``): ``pytest --phverify cases/`` collects case
files as test items, one per case x scheme x property:

    cases/paper_example_1.py::ddr::turnpike
    cases/paper_example_1.py::midpoint::strict_dissipativity

so ``-k turnpike`` or ``-k "ddr and not turnpike"`` select as usual. An item passes when
its finding matches the case's expectation (README, "Expectations"): ``holds`` by
default, the case's ``expect`` entry, or a failure that the paper predicts
(``expected_by``, e.g. Proposition 4 for the midpoint rule), which is reported as
xfail with that reason. A failing item shows the finding's evidence and its
counterexample. A case file that cannot be loaded is a collection error. Each case is
analysed once (for the schemes and property groups of its selected items) and shared
by its items; with pytest-xdist use ``--dist loadfile`` so that one worker does it.

Without ``--phverify`` the plugin does nothing, and it imports nothing heavy (sympy,
CasADi) unless asked. Default paths for a bare ``--phverify`` come from the ini option
``phverify_paths``; put ``addopts = --phverify`` in the ini file to always run them.
"""
from __future__ import annotations

from pathlib import Path

import pytest


def pytest_addoption(parser):
    group = parser.getgroup("phverify", "phverify case files as tests")
    group.addoption("--phverify", action="append", nargs="?", const="", default=None, metavar="PATH",
                    help="collect phverify case files (a file or a folder; repeatable); without PATH the ini "
                         "option phverify_paths")
    group.addoption("--phverify-only", action="store_true", default=False,
                    help="run only the phverify items (deselect the project's other tests)")
    group.addoption("--phverify-checks", default=None, metavar="LIST",
                    help="restrict to property groups structure,energy,manifold,dissipativity,turnpike")
    group.addoption("--phverify-scheme", action="append", default=None, metavar="SCHEME",
                    help="restrict the schemes (repeatable), e.g. ddr")
    group.addoption("--phverify-step", type=float, default=None, metavar="H", help="override the cases' step h")
    group.addoption("--phverify-horizons", default=None, metavar="N1,N2,...", help="override the cases' horizons")
    group.addoption("--phverify-seed", type=int, default=0, metavar="N", help="seed of all randomness (default 0)")
    group.addoption("--phverify-timeout", type=float, default=None, metavar="SECONDS", help="seconds per OCP solve")
    parser.addini("phverify_paths", "case files or folders collected by a bare --phverify", type="linelist",
                  default=[])


def _requested(config) -> list[str]:
    values = config.getoption("phverify", None)
    if values is None:
        return []
    paths = [v for v in values if v]
    if len(paths) < len(values) or not paths:   # a bare --phverify: the ini paths
        paths += [str(Path(config.rootpath) / p) for p in config.getini("phverify_paths")]
    if not paths:
        raise pytest.UsageError("--phverify needs a PATH (a case file or folder) or the ini option phverify_paths")
    return paths


def pytest_configure(config):
    config.addinivalue_line("markers", "phverify: a phverify case x scheme x property item")


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(session, config, items):
    """Add the case items before -k / -m deselect."""
    paths = _requested(config)
    if not paths:
        return
    from phverify.core.errors import PHVerifyError
    from phverify.run.case import discover
    try:
        cases, _ = discover([Path(p) for p in paths])
    except PHVerifyError as err:
        raise pytest.UsageError(f"--phverify: {err}") from None
    if config.getoption("phverify_only") and items:
        config.hook.pytest_deselected(items=list(items))
        items[:] = []
    seen = set()
    for path in cases:
        path = path.resolve()
        if path in seen:
            continue
        seen.add(path)
        # genitems collects the nodes and reports a case that cannot be loaded as a collection error
        items.extend(session.genitems(CaseFile.from_parent(session, path=path)))


class PhverifyMismatch(AssertionError):
    """A finding that does not match the case's expectation."""


class CaseFile(pytest.File):
    """One case file: its scheme nodes, each holding one item per property."""

    def collect(self):
        from phverify.core.errors import PHVerifyError
        from phverify.run.case import load_case
        from phverify.run.pipeline import default_region
        from phverify.run.validation import validate
        from phverify.schemes import AVAILABLE, SCHEMES
        try:
            self.case = load_case(self.path)
            validate(self.case.system, default_region(self.case), self.config.getoption("phverify_seed"))
        except PHVerifyError as err:
            from phverify.cli import error_line
            raise self.CollectError(error_line(err, self.path).replace("phverify: error: ", "phverify: ", 1)) from None
        options = self.config.getoption
        schemes = options("phverify_scheme") or list(SCHEMES)
        unknown = [s for s in schemes if s not in AVAILABLE]
        if unknown:
            raise self.CollectError(f"--phverify-scheme {unknown[0]!r} is unknown; use one of {', '.join(AVAILABLE)}")
        groups = _groups(options("phverify_checks"))
        self.analysis = None
        yield StructureItem.from_parent(self, name="structure")
        for scheme in dict.fromkeys(schemes):
            yield SchemeNode.from_parent(self, name=scheme, groups=groups)

    def result(self):
        """The case's analysis, run once for the schemes and groups of its selected items."""
        if self.analysis is None:
            from phverify.core.errors import PHVerifyError
            from phverify.run.options import Options
            from phverify.run.pipeline import analyse_case
            mine = [i for i in self.session.items if getattr(i, "case_file", None) is self]
            schemes = tuple(dict.fromkeys(i.scheme for i in mine if i.scheme))
            from phverify.properties import BY_NAME, GROUPS, groups_needed
            groups = groups_needed(i.prop for i in mine if i.prop in BY_NAME)
            opt = self.config.getoption
            horizons = opt("phverify_horizons")
            try:
                self.analysis = analyse_case(self.case, Options.build(
                    schemes=schemes, checks=tuple(g for g in GROUPS if g in groups or g == "structure"),
                    step=opt("phverify_step"), seed=opt("phverify_seed"), timeout=opt("phverify_timeout"),
                    horizons=horizons or None, requested="--phverify-scheme" if opt("phverify_scheme") else None,
                    flags={"schemes": "--phverify-scheme", "checks": "--phverify-checks",
                           "horizons": "--phverify-horizons"}))
            except PHVerifyError as err:
                self.analysis = err
        if isinstance(self.analysis, Exception):
            raise PhverifyMismatch(f"phverify could not analyse {self.path.name}: {self.analysis}")
        return self.analysis


def _groups(text):
    from phverify.core.errors import DeclarationError
    from phverify.properties import DEFAULT_GROUPS, GROUPS
    from phverify.run.options import choose
    if not text:
        return DEFAULT_GROUPS
    try:
        return choose(text, GROUPS, "group", "--phverify-checks", f"use a subset of {','.join(GROUPS)}")
    except DeclarationError as err:
        raise pytest.UsageError(str(err)) from None


class SchemeNode(pytest.Collector):
    def __init__(self, *, groups, **kwargs):
        super().__init__(**kwargs)
        self.groups = groups

    def collect(self):
        from phverify.properties import REGISTRY
        for prop in REGISTRY:
            if prop.group in self.groups:
                yield PropertyItem.from_parent(self, name=prop.name, scheme=self.name, prop=prop.name)


class _CaseItem(pytest.Item):
    scheme: str | None = None
    prop: str | None = None

    @property
    def case_file(self) -> CaseFile:
        node = self.parent
        while not isinstance(node, CaseFile):
            assert node is not None, "every phverify item is collected under its CaseFile"
            node = node.parent
        return node

    def reportinfo(self):
        return self.case_file.path, 0, f"{self.case_file.path.name}::{self.nodeid.split('::', 1)[1]}"

    def repr_failure(self, excinfo, style=None):
        if isinstance(excinfo.value, PhverifyMismatch):
            return str(excinfo.value)
        return super().repr_failure(excinfo, style)


class StructureItem(_CaseItem):
    """The pH structure validation (J skew, R PSD, Q PD, ...), always run."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_marker("phverify")

    def runtest(self):
        result = self.case_file.result()
        bad = [f for f in result.structure if not f.status.holds and f.status.value != "skipped"]
        if bad:
            raise PhverifyMismatch("\n".join(f"{f.name}: {f.status.value}: {f.evidence}" for f in bad))


class PropertyItem(_CaseItem):
    def __init__(self, *, scheme, prop, **kwargs):
        super().__init__(**kwargs)
        self.scheme, self.prop = scheme, prop
        self.add_marker("phverify")

    def runtest(self):
        from phverify.testing import verdict
        result = self.case_file.result()
        outcome, message = verdict(result, self.scheme, self.prop)
        if outcome == "skip":
            # reported at the case file (the item's location), not at this line of the plugin
            raise pytest.skip.Exception(f"{self.case_file.path}: {message}", _use_item_location=True)
        if outcome == "xfail":
            pytest.xfail(message)
        if outcome == "fail":
            raise PhverifyMismatch(message)
