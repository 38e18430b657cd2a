"""The missions shipped with the package: their names and texts (``nsb examples``)."""

from __future__ import annotations

from importlib import resources

from ..errors import MissionError


def example_names() -> list[str]:
    """Names of the missions shipped with the package (``nsb examples``)."""
    files = resources.files(__package__).joinpath("examples")
    return sorted(f.name.removesuffix(".yaml") for f in files.iterdir() if f.name.endswith(".yaml"))


def example_text(name: str) -> str:
    """The YAML text of a shipped mission."""
    if not isinstance(name, str):
        raise MissionError(f"expected the name of a shipped mission (see example_names()), got "
                           f"{type(name).__name__}")
    if name not in example_names():
        import difflib

        hint = difflib.get_close_matches(name, example_names(), n=1)
        raise MissionError(f"no shipped mission {name!r}" + (f"; did you mean {hint[0]!r}?" if hint else "")
                           + f" (available: {', '.join(example_names())})")
    return resources.files(__package__).joinpath("examples", f"{name}.yaml").read_text(encoding="utf-8")
