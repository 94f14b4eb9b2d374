"""``phverify new NAME``: a commented template case file that passes ``phverify check``
as written (tests/test_cli_extras.py runs it)."""
from __future__ import annotations

from importlib import resources
from pathlib import Path

from phverify.core.errors import CaseError

EXPECT = '{"midpoint": {"turnpike": "failed"}}'


def template_text(path: Path) -> str:
    text = resources.files(__package__).joinpath("case.py.txt").read_text(encoding="utf-8")
    title = path.stem.replace("_", " ")
    for key, value in (("title", title), ("filename", path.name), ("stem", path.stem), ("expect", EXPECT)):
        text = text.replace("{" + key + "}", value)
    return text


def write_template(name: str, force: bool = False) -> Path:
    """Write the template to NAME (``.py`` added when missing); refuse to overwrite an
    existing file unless ``force``."""
    path = Path(name)
    if path.suffix != ".py":
        path = path.with_name(path.name + ".py")
    if not path.stem.isidentifier():
        raise CaseError(f"{path.name!r} is not a usable case file name",
                        "use letters, digits and underscores, e.g. phverify new my_system")
    if path.exists() and not force:
        raise CaseError(f"{path} already exists", "choose another NAME or pass --force to overwrite it")
    if path.is_dir():
        raise CaseError(f"{path} is a folder", "choose a file name")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(template_text(path), encoding="utf-8")
    return path
