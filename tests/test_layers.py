"""The package's layering: no import cycle, and no import from a lower layer up to a higher one.

Every import in ``src/nsbcontrol`` counts — at module level or inside a function — except those
under ``if TYPE_CHECKING:``, which annotations need and which never run. The layers are listed
bottom first; a module may import its own layer and the layers below it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "nsbcontrol"

#: Bottom first. A name is a top-level module or package of ``nsbcontrol``.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("version", "errors", "numbering"),
    ("files", "yamlfile", "heap", "startup", "_validate", "_jit"),
    ("registry",),
    ("spec", "linalg", "_kernels"),
    ("trajectories", "formations"),
    ("obstacles",),
    ("robots",),
    ("tasks",),
    ("compose",),
    ("schemes",),
    ("mission",),
    ("robotio",),
    ("run",),
    ("control",),
    ("export",),
    ("viz",),
    ("sim",),
    ("studies", "learning"),
    ("robots_file",),
    ("io",),
    ("live",),
    ("paper",),
    ("cli",),
    ("__init__", "__main__"),
)


def module_name(path: Path, root: Path) -> str:
    """``nsbcontrol.a.b`` of a file under ``root`` (the package folder)."""
    rel = path.relative_to(root.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def imports_of(path: Path, root: Path, modules: set[str]) -> set[str]:
    """The project modules that the file at ``path`` imports (outside ``if TYPE_CHECKING:``)."""
    name = module_name(path, root)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == root.name:
                    found.add(_known(alias.name, modules))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] == root.name:
                for alias in node.names:     # `from pkg import submodule` imports the submodule
                    sub = f"{target}.{alias.name}"
                    found.add(sub if sub in modules else _known(target, modules))
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(path.read_text(encoding="utf-8"), str(path)))
    # importing a.b.c runs the package a.b's __init__ first: that is an import too (the project's
    # root package aside, which every import runs and which sits on top)
    for target in list(found):
        parts = target.split(".")
        for k in range(2, len(parts)):
            parent = ".".join(parts[:k])
            if parent in modules and not name.startswith(parent + ".") and name != parent:
                found.add(parent)
    found.discard(name)
    return found


def _known(target: str, modules: set[str]) -> str:
    while target not in modules and "." in target:
        target = target.rpartition(".")[0]
    return target


def import_graph(root: Path = SRC) -> dict[str, set[str]]:
    """Module → the project modules it imports."""
    files = sorted(root.rglob("*.py"))
    modules = {module_name(f, root) for f in files}
    return {module_name(f, root): imports_of(f, root, modules) for f in files}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return out


def layer_of(module: str, layers: tuple[tuple[str, ...], ...] = LAYERS) -> int:
    """The layer of ``nsbcontrol.<top>[...]``: that of its top-level module or package."""
    parts = module.split(".")
    top = parts[1] if len(parts) > 1 else "__init__"
    for k, names in enumerate(layers):
        if top in names:
            return k
    raise KeyError(f"{module} is in no layer: add {top!r} to LAYERS")


def upward(graph: dict[str, set[str]],
           layers: tuple[tuple[str, ...], ...] = LAYERS) -> list[tuple[str, str]]:
    """The imports from a module to one of a higher layer."""
    return sorted((a, b) for a, targets in graph.items() for b in targets
                  if layer_of(b, layers) > layer_of(a, layers))


GRAPH = import_graph()


def test_every_module_is_in_a_layer() -> None:
    for module in GRAPH:
        layer_of(module)


def test_no_import_cycle() -> None:
    assert cycles(GRAPH) == []


def test_no_upward_import() -> None:
    assert upward(GRAPH) == []


@pytest.mark.parametrize(("graph", "expected"), [
    ({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}, [["a", "b", "c"]]),
    ({"a": {"b"}, "b": set()}, []),
    ({"a": {"b"}, "b": {"a"}, "c": {"d"}, "d": {"c"}}, [["a", "b"], ["c", "d"]]),
])
def test_the_cycle_finder_finds_exactly_the_cycles(graph: dict[str, set[str]], expected: list[list[str]]) -> None:
    assert cycles(graph) == expected


def test_the_import_reader_resolves_relative_imports_and_skips_type_checking(tmp_path: Path) -> None:
    root = tmp_path / "nsbcontrol"
    (root / "sub").mkdir(parents=True)
    (root / "__init__.py").write_text("")
    (root / "low.py").write_text("")
    (root / "high.py").write_text("")
    (root / "sub" / "__init__.py").write_text("from . import mod\n")
    (root / "sub" / "mod.py").write_text(
        "from typing import TYPE_CHECKING\n"
        "from .. import low\n"
        "if TYPE_CHECKING:\n    from ..high import X\n"
        "def f():\n    from nsbcontrol.sub import mod\n    import nsbcontrol.high\n")
    (root / "sub" / "deep").mkdir()
    (root / "sub" / "deep" / "__init__.py").write_text("")
    (root / "sub" / "deep" / "leaf.py").write_text("")
    (root / "high.py").write_text("from .sub.deep import leaf\n")
    graph = import_graph(root)
    assert graph["nsbcontrol.sub.mod"] == {"nsbcontrol.low", "nsbcontrol.high"}
    # a submodule's import runs its packages' __init__ (the root's aside)
    assert graph["nsbcontrol.high"] == {"nsbcontrol.sub.deep.leaf", "nsbcontrol.sub.deep", "nsbcontrol.sub"}
    layers = (("low",), ("sub",), ("high",), ("__init__",))
    assert upward(graph, layers) == [("nsbcontrol.sub.mod", "nsbcontrol.high")]
    # high runs sub's __init__, which imports mod, which imports high (inside a function)
    assert cycles(graph) == [["nsbcontrol.high", "nsbcontrol.sub", "nsbcontrol.sub.mod"]]


def test_the_package_loads_its_public_names_when_asked_and_the_command_line_only_what_it_uses() -> None:
    """``import nsbcontrol`` gives every public name (the same objects as their modules'), keeps
    ``nsbcontrol.compose`` the function once the library has imported the submodule of that
    name, and refuses an unknown one; ``nsb``'s start-up imports neither the studies nor the
    own-loop controller nor the world, which ``nsb validate`` never uses."""
    import subprocess
    import sys

    probe = (
        "import sys, nsbcontrol\n"
        "import nsbcontrol.cli\n"
        "late = [m for m in ('nsbcontrol.studies', 'nsbcontrol.control.own_loop', 'nsbcontrol.sim.world')\n"
        "        if m in sys.modules]\n"
        "import nsbcontrol.compose as module_name_taken\n"
        "from nsbcontrol.compose import compose as f\n"
        "from nsbcontrol.studies import study\n"
        "from nsbcontrol.mission import load_mission\n"
        "from nsbcontrol import tasks\n"
        "import nsbcontrol.tasks as t2\n"
        "ok = (nsbcontrol.compose is f and nsbcontrol.study is study and nsbcontrol.load_mission is load_mission\n"
        "      and tasks is t2 and set(nsbcontrol.__all__) <= set(dir(nsbcontrol))\n"
        "      and all(getattr(nsbcontrol, n) is not None for n in nsbcontrol.__all__))\n"
        "try:\n"
        "    nsbcontrol.no_such_name\n"
        "    refused = False\n"
        "except AttributeError as e:\n"
        "    refused = 'no_such_name' in str(e)\n"
        "print(late, ok, refused)\n")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split("\n")[0] == "[] True True"
