"""Optional display names of states and inputs: validated at declaration, used as labels."""
import pytest
import sympy as sp

import phverify

X1, X2, K = sp.symbols("x1 x2 k")


def _system(**names):
    return phverify.PHSystem(states=(X1, X2), J=[[0, 1], [-1, 0]], R=[[0, 0], [0, 1]], Q=[[K, 0], [0, 1]],
                             B=[[1], [0]], params={K: 2}, **names)


def test_names_are_the_labels_and_survive_a_param_change():
    system = _system(state_names=("q_C", "phi_L"), input_names=("V",))
    assert system.state_labels == ("q_C", "phi_L") and system.input_labels == ("V",)
    assert system.with_params({"k": 3}).state_labels == ("q_C", "phi_L")
    plain = _system()
    assert plain.state_labels == ("x1", "x2") and plain.input_labels == ("u_1",)


@pytest.mark.parametrize("names, error", [
    ({"state_names": ("q_C",)}, phverify.DimensionError),
    ({"input_names": ("V", "tau")}, phverify.DimensionError),
    ({"state_names": "q_C phi_L"}, phverify.DeclarationError),
    ({"state_names": ("q_C", 2)}, phverify.DeclarationError),
])
def test_bad_names_are_refused_in_one_line(names, error):
    with pytest.raises(error) as info:
        _system(**names)
    assert "\n" not in str(info.value) and ("names" in str(info.value))
