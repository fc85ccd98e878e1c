"""The house rules of ARCHITECTURE.md, read off the source with ``ast`` (nothing is imported).

What may import what, no import circle, no file over 700 lines, no function over 80 lines,
and the family names spelled only in the family registry.  Every import statement counts,
module-level or inside a function (a lazy import defers a dependency, it does not remove
it: a circle through one is still one concept in two places).  Imports under
``if TYPE_CHECKING:`` name a type and never run: they count for what a part may import,
not for circles.
"""

from __future__ import annotations

import ast
import re
import sys
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# folder -> the package it installs as (pyproject.toml's package-dir)
PACKAGES = {
    "gaitlib": "gaitlib",
    "generator": "gaitlib.generator",
    "library": "gaitlib.library",
    "models": "gaitlib.models",
    "server": "gaitlib.server",
    "web": "gaitlib.web",
}
MAX_FILE_LINES = 700
MAX_FUNCTION_LINES = 80
WEB_STACK = ("fastapi", "viser", "uvicorn", "starlette", "gaitlib.server")
# What each part may import of gaitlib (besides itself); the arrows of ARCHITECTURE.md.
MAY_IMPORT = {
    "gaitlib.models": set(),
    "gaitlib.library": set(),
    "gaitlib.web": set(),
    "gaitlib.generator": {"gaitlib.models", "gaitlib.library"},
    "gaitlib.server": {"gaitlib.models", "gaitlib.library", "gaitlib.generator", "gaitlib.web"},
    "gaitlib": {"gaitlib.models", "gaitlib.library", "gaitlib.generator", "gaitlib.server", "gaitlib.web"},
}
LIBRARY_THIRD_PARTY = {"numpy", "h5py"}
FAMILY_NAMES = {"flat", "stairs", "piles"}
FAMILY_HOMES = {"generator/families.py", "generator/terrain.py"}


def _python_files() -> list[Path]:
    return sorted(p for folder in PACKAGES for p in (ROOT / folder).rglob("*.py") if ".venv" not in p.parts)


def _js_files() -> list[Path]:
    return sorted(p for p in (ROOT / "web").rglob("*.js") if "vendor" not in p.relative_to(ROOT / "web").parts)


def _rel(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


def module_name(path: Path) -> str:
    """The dotted module a source file installs as: generator/build/plan.py -> gaitlib.generator.build.plan."""
    folder, *rest = path.relative_to(ROOT).with_suffix("").parts
    parts = [PACKAGES[folder], *rest]
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


@cache
def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(), filename=str(path))


@cache
def _modules() -> dict[str, Path]:
    return {module_name(p): p for p in _python_files()}


def imports(path: Path, typing: bool = True) -> list[tuple[str, int]]:
    """(module, line) of every import in ``path``, at module level or not; ``from a import b``
    names ``a.b`` when that is a gaitlib module, else ``a``; relative imports resolved.
    ``typing``: include the imports under ``if TYPE_CHECKING:``."""
    own = module_name(path)
    package = own if path.name == "__init__.py" else own.rpartition(".")[0]
    out = []
    for node in _import_nodes(_tree(path), typing):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        else:
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join(anchor + ([base] if base else []))
            for a in node.names:
                sub = f"{base}.{a.name}"
                out.append((sub if sub in _modules() else base, node.lineno))
    return out


def _type_checking(node: ast.AST) -> bool:
    t = node.test if isinstance(node, ast.If) else None
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _import_nodes(node: ast.AST, typing: bool):
    """The import statements under ``node``, those in ``if TYPE_CHECKING:`` only if ``typing``."""
    for child in ast.iter_child_nodes(node):
        if isinstance(child, (ast.Import, ast.ImportFrom)):
            yield child
        elif _type_checking(child) and not typing:
            for other in child.orelse:
                yield from _import_nodes(ast.Module(body=[other], type_ignores=[]), typing)
        else:
            yield from _import_nodes(child, typing)


def _part(module: str) -> str:
    """The part a gaitlib module belongs to (gaitlib.generator.build.plan -> gaitlib.generator)."""
    parts = module.split(".")
    return ".".join(parts[:2]) if len(parts) > 1 and ".".join(parts[:2]) in MAY_IMPORT else "gaitlib"


def _in(module: str, prefixes) -> bool:
    return any(module == p or module.startswith(p + ".") for p in prefixes)


def _violations(folders: tuple[str, ...], bad) -> list[str]:
    out = []
    for path in _python_files():
        if path.relative_to(ROOT).parts[0] in folders:
            out += [f"{_rel(path)}:{line} imports {m}" for m, line in imports(path) if bad(m)]
    return out


# --------------------------------------------------------------------------- imports
def test_generator_and_library_never_import_the_web_stack():
    found = _violations(("generator", "library"), lambda m: _in(m, WEB_STACK))
    assert not found, "generator/ and library/ import the web stack:\n" + "\n".join(found)


def test_library_imports_only_numpy_h5py_and_the_standard_library():
    def bad(m: str) -> bool:
        top = m.split(".")[0]
        return not (top in sys.stdlib_module_names or top in LIBRARY_THIRD_PARTY or top == "__future__"
                    or _in(m, ["gaitlib.library"]))

    found = _violations(("library",), bad)
    assert not found, "library/ imports beyond numpy, h5py and the standard library:\n" + "\n".join(found)


def test_each_part_imports_only_the_parts_below_it():
    found = []
    for module, path in _modules().items():
        part = _part(module)
        for m, line in imports(path):
            # (``gaitlib`` itself, the namespace with ``__version__``, is below every part)
            if _in(m, ["gaitlib"]) and m != "gaitlib" and _part(m) != part and _part(m) not in MAY_IMPORT[part]:
                found.append(f"{_rel(path)}:{line}: {part} imports {m}")
    assert not found, "imports against the arrows of ARCHITECTURE.md:\n" + "\n".join(found)


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), and self-loops."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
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
            if len(comp) > 1 or v in graph.get(v, ()):
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circle():
    mods = _modules()
    graph = {m: {i for i, _ in imports(p, typing=False) if i in mods and i != m} for m, p in mods.items()}
    found = _cycles(graph)
    assert not found, "import circles (module-level and lazy imports):\n" + "\n".join(" <-> ".join(c) for c in found)


def test_the_rules_see_the_imports():
    """The reader itself: relative imports, ``from package import module`` and lazy imports."""
    mods = _modules()
    assert "gaitlib.generator.transcription" in mods and "gaitlib.cli" in mods
    spec = dict(imports(mods["gaitlib.generator.spec"]))
    assert "gaitlib.generator.terrain" in spec and "gaitlib.generator.robot" in spec  # the latter lazy
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    tree = ast.parse("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import x\nelse:\n    import y\n"
                     "def f():\n    import z\n")
    assert [a.names[0].name for a in _import_nodes(tree, typing=False)] == ["TYPE_CHECKING", "y", "z"]
    assert [a.names[0].name for a in _import_nodes(tree, typing=True)] == ["TYPE_CHECKING", "x", "y", "z"]
    assert _part("gaitlib.generator.build.plan") == "gaitlib.generator" and _part("gaitlib.cli") == "gaitlib"


# --------------------------------------------------------------------------- sizes
def test_no_source_file_over_700_lines():
    found = [f"{_rel(p)}: {n} lines" for p in _python_files() + _js_files()
             if (n := len(p.read_text().splitlines())) > MAX_FILE_LINES]
    assert not found, f"source files over {MAX_FILE_LINES} lines:\n" + "\n".join(found)


def test_no_function_over_80_lines():
    """Python functions and methods, nested ones too, from the first decorator to the last line."""
    found = []
    for path in _python_files():
        for node in ast.walk(_tree(path)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                start = min([node.lineno] + [d.lineno for d in node.decorator_list])
                n = node.end_lineno - start + 1
                if n > MAX_FUNCTION_LINES:
                    found.append(f"{_rel(path)}:{node.lineno} {node.name}: {n} lines")
    assert not found, f"functions over {MAX_FUNCTION_LINES} lines:\n" + "\n".join(found)


# --------------------------------------------------------------------------- family names
JS_FAMILY = re.compile(r"""(["'`])(%s)\1""" % "|".join(sorted(FAMILY_NAMES)))


def test_family_names_are_spelled_in_the_registry_only():
    """"flat", "stairs", "piles" as string literals (Python constants, quoted JS strings) only
    in generator/families.py and generator/terrain.py; everything else reads the registry."""
    found = []
    for path in _python_files():
        if _rel(path) in FAMILY_HOMES:
            continue
        for node in ast.walk(_tree(path)):
            if isinstance(node, ast.Constant) and node.value in FAMILY_NAMES:
                found.append(f"{_rel(path)}:{node.lineno} {node.value!r}")
    for path in _js_files():
        for i, line in enumerate(path.read_text().splitlines(), 1):
            found += [f"{_rel(path)}:{i} {m.group(0)}" for m in JS_FAMILY.finditer(line)]
    assert not found, "family names outside the registry:\n" + "\n".join(found)


@pytest.mark.parametrize("text, hits", [('x = "flat"', 1), ('x = "flat-speed0.5"', 0), ('"""flat ground"""', 0)])
def test_the_family_rule_sees_literals_only(text, hits):
    tree = ast.parse(text)
    assert sum(isinstance(n, ast.Constant) and n.value in FAMILY_NAMES for n in ast.walk(tree)) == hits
