"""Schemes of one's own (phverify.schemes.plugins): the worked theta-method example loaded by path,
as module:object and as an entry point, its energy balance proved exactly (the identity in its
docstring), theta = 1/2 giving the midpoint rule's maps, and one-line refusals of schemes that break
the protocol."""
import sys
from pathlib import Path

import pytest
import sympy as sp

from phverify import discretize, load_case
from phverify.cli import main
from phverify.properties.energy_balance import quadratic_residual_matrix
from phverify.schemes import AVAILABLE
from phverify.schemes import plugins as plugin_module

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "theta_scheme.py"
CASE = ROOT / "cases" / "paper_example_1.py"


@pytest.fixture
def theta_module(monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLE.parent))
    import theta_scheme
    yield theta_scheme
    sys.modules.pop("theta_scheme", None)


def _forget(name):
    AVAILABLE.pop(name, None)
    for spec in [s for s, n in plugin_module._LOADED.items() if n == name]:
        del plugin_module._LOADED[spec]


def test_the_theta_method_by_path_proves_its_energy_balance():
    name = plugin_module.load_scheme(str(EXAMPLE))
    try:
        model = discretize(load_case(CASE).system, name, 1)
        assert quadratic_residual_matrix(model).is_zero_matrix
        assert model.scheme == name == "theta_2_3"
    finally:
        _forget(name)


def test_theta_one_half_is_the_midpoint_rule(theta_module):
    half = theta_module.ThetaMethod(sp.Rational(1, 2))
    AVAILABLE[half.NAME] = half
    try:
        system = load_case(CASE).system
        ours, midpoint = discretize(system, half.NAME, 1).linear, discretize(system, "midpoint", 1).linear
        for field in ("A", "Bd", "Cy", "Dy", "W"):
            assert getattr(ours, field) == getattr(midpoint, field), field
    finally:
        _forget(half.NAME)


def test_module_object_and_entry_point_paths(theta_module, monkeypatch, tmp_path, capsys):
    name = plugin_module.load_scheme("theta_scheme:SCHEME")
    _forget(name)

    class EntryPoint:
        name = "theta"

        def load(self):
            return theta_module.ThetaMethod(sp.Rational(3, 4))

    monkeypatch.setattr(plugin_module, "entry_points", lambda group: [EntryPoint()] if group == "phverify.schemes"
                        else [])
    assert plugin_module.is_plugin("theta")
    try:
        assert main(["check", str(CASE), "--scheme", "theta", "--checks", "structure,energy", "--quiet",
                     "--report-dir", str(tmp_path)]) == 0
        assert "theta_3_4: invertibility=proved energy_balance=proved" in capsys.readouterr().out
    finally:
        _forget("theta_3_4")


@pytest.mark.parametrize(("source", "message"), [
    ("NAME = 3\ndef supports(s): return None\ndef discretize(s, h, g): return None\n", "has no NAME"),
    ("NAME = 'bad'\ndef supports(s): return None\n", "has no callable discretize"),
    ("NAME = 'bad_model'\ndef supports(s): return None\ndef discretize(s, h, g): return [1]\n",
     "discretize returned list, not a DiscreteModel"),
    ("raise RuntimeError('broken')\n", "raised RuntimeError: broken"),
])
def test_a_scheme_that_breaks_the_protocol_is_refused_in_one_line(tmp_path, capsys, source, message):
    path = tmp_path / "my_scheme.py"
    path.write_text(source)
    try:
        code = main(["check", str(CASE), "--scheme", str(path), "--checks", "structure,energy", "--quiet",
                     "--report-dir", str(tmp_path / "r")])
        err = capsys.readouterr().err.strip()
        assert code == 2 and message in err and len(err.splitlines()) == 1, err
        assert not (tmp_path / "r" / "paper_example_1.md").exists()
    finally:
        _forget("bad_model")


def test_a_missing_scheme_file_is_refused(capsys, tmp_path):
    assert main(["check", str(CASE), "--scheme", str(tmp_path / "nope.py"), "--quiet",
                 "--report-dir", str(tmp_path)]) == 2
    assert "does not exist" in capsys.readouterr().err
