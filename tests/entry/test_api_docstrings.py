"""Every public name of the API (``phverify.__all__``) is documented: functions and classes have
a docstring, and so has every public method and property a class defines itself."""
import inspect

import pytest

import phverify

PUBLIC = [name for name in phverify.__all__ if name != "__version__"]


def _undocumented_members(cls) -> list[str]:
    missing = []
    for name, member in vars(cls).items():
        if name.startswith("_"):
            continue
        target = member.fget if isinstance(member, property) else member
        if isinstance(target, (staticmethod, classmethod)):
            target = target.__func__
        if inspect.isfunction(target) and not inspect.getdoc(target):
            missing.append(f"{cls.__name__}.{name}")
    return missing


@pytest.mark.parametrize("name", PUBLIC)
def test_public_name_has_a_docstring(name):
    obj = getattr(phverify, name)
    assert inspect.getdoc(obj), f"phverify.{name} has no docstring"
    if inspect.isclass(obj) and not issubclass(obj, BaseException):
        assert _undocumented_members(obj) == []
