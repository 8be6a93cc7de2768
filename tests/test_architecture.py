"""The layering rules of CONTRIBUTING.md, checked on the package's source.

* A module imports package modules only from its own subpackage or from lower layers.
* No function-level import of a package module; a function-level import of a third-party module
  only for the optional dependencies in ``OPTIONAL_IMPORTS`` (imported where they are used, so
  that a missing one fails at use with the install command).
* No function body longer than ``MAX_BODY_LINES`` lines; no public function with more than
  ``MAX_PUBLIC_PARAMS`` parameters (``self``/``cls`` not counted).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "scara_robust"

#: Layer of each subpackage; a module may import from its own subpackage and lower layers only.
#: Subpackages on the same layer do not import each other.
LAYERS: dict[str, int] = {
    "errors": 0,
    "_version": 0,
    "_lazy": 0,
    "parallel": 0,
    "model": 1,
    "lti": 2,
    "cover": 3,
    "synthesis": 3,
    "sim": 4,
    "io": 5,
    "realtime": 6,
    "render": 6,
    "cases": 7,
    "app": 8,
}
#: Top-level modules outside the layers: the package entry points and the deprecated aliases.
ENTRY_POINTS = {"__init__", "__main__", "_compat"}
#: Top-level modules every layer may import (among themselves they import ``errors`` only).
BASE_MODULES = {"errors", "_version", "_lazy", "parallel"}

OPTIONAL_IMPORTS = {
    "meshcat",
    "dask",
    "distributed",
    "cvxpy",
    "clarabel",
    "xacro",
    "example_robot_data",
    "IPython",
}

MAX_BODY_LINES = 80
MAX_PUBLIC_PARAMS = 8

#: Functions still over a limit, each with its reason. Keep this list short.
LONG_FUNCTIONS_ALLOWED: dict[str, str] = {}
MANY_PARAMS_ALLOWED: dict[str, str] = {}
#: Function-level imports still to move (to be emptied).
LOCAL_IMPORTS_ALLOWED: set[str] = set()


def _modules() -> list[Path]:
    return sorted(p for p in PKG.rglob("*.py"))


def _dotted(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _resolve(module: str, is_pkg: bool, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = module.split(".")
    if not is_pkg:
        base = base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join([*base, *([node.module] if node.module else [])])


def _layer_of(dotted: str) -> str | None:
    """Subpackage (or top-level module) of a dotted name; ``"__init__"`` for the package root."""
    parts = dotted.split(".")
    if parts[0] != "scara_robust":
        return None
    if len(parts) < 2 or not ((PKG / parts[1]).is_dir() or (PKG / f"{parts[1]}.py").is_file()):
        return "__init__"  # a name of the package root, e.g. __version__
    return parts[1]


def _imports(path: Path) -> list[tuple[ast.stmt, str, bool]]:
    """``(node, imported module, inside a function)`` for every import in ``path``."""
    tree = ast.parse(path.read_text())
    module = _dotted(path)
    is_pkg = path.name == "__init__.py"
    out: list[tuple[ast.stmt, str, bool]] = []

    def visit(node: ast.AST, in_func: bool) -> None:
        for child in ast.iter_child_nodes(node):
            f = in_func or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef))
            if isinstance(child, ast.Import):
                out.extend((child, a.name, in_func) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                target = _resolve(module, is_pkg, child)
                if target == "scara_robust" or (child.level and not child.module):
                    # "from . import x": x is a module of that package
                    out.extend((child, f"{target}.{a.name}", in_func) for a in child.names)
                else:
                    out.append((child, target, in_func))
            visit(child, f)

    visit(tree, False)
    return out


def _functions(path: Path):
    tree = ast.parse(path.read_text())
    module = _dotted(path)

    def visit(node: ast.AST, prefix: str):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = f"{prefix}.{child.name}"
                yield name, child
                yield from visit(child, name)
            elif isinstance(child, ast.ClassDef):
                yield from visit(child, f"{prefix}.{child.name}")

    yield from visit(tree, module)


def _body_lines(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    body = fn.body
    first = body[0]
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
        body = body[1:]  # the docstring does not count
    if not body:
        return 0
    return (body[-1].end_lineno or body[-1].lineno) - body[0].lineno + 1


def test_every_module_is_in_a_layer():
    for path in _modules():
        dotted = _dotted(path)
        layer = _layer_of(dotted)
        if layer in ENTRY_POINTS:
            continue
        assert layer in LAYERS, f"{dotted} is in no layer; add its subpackage to LAYERS"


def test_imports_go_down_the_layers():
    bad = []
    for path in _modules():
        dotted = _dotted(path)
        own = _layer_of(dotted)
        if own in ENTRY_POINTS:
            continue
        for node, target, _ in _imports(path):
            dep = _layer_of(target)
            if dep is None:
                continue
            if dep in ENTRY_POINTS:
                bad.append(f"{dotted}:{node.lineno} imports {target} (an entry point)")
            elif own in BASE_MODULES and dep in BASE_MODULES:
                if dep != own and dep != "errors":  # base modules build on errors only
                    bad.append(f"{dotted}:{node.lineno} ({own}) imports {target} ({dep})")
            elif dep != own and dep not in BASE_MODULES and LAYERS[dep] >= LAYERS[own]:  # type: ignore[index]
                bad.append(f"{dotted}:{node.lineno} ({own}) imports {target} ({dep})")
    assert not bad, "imports against the layers:\n" + "\n".join(bad)


def test_no_function_level_imports():
    bad = []
    for path in _modules():
        dotted = _dotted(path)
        for node, target, in_func in _imports(path):
            if not in_func:
                continue
            top = target.split(".")[0]
            if top in OPTIONAL_IMPORTS or f"{dotted}:{target}" in LOCAL_IMPORTS_ALLOWED:
                continue
            bad.append(f"{dotted}:{node.lineno} imports {target} inside a function")
    assert not bad, "function-level imports:\n" + "\n".join(bad)


def test_function_bodies_are_short():
    bad = []
    for path in _modules():
        for name, fn in _functions(path):
            n = _body_lines(fn)
            if n > MAX_BODY_LINES and name not in LONG_FUNCTIONS_ALLOWED:
                bad.append(f"{name}: {n} lines")
    assert not bad, f"function bodies over {MAX_BODY_LINES} lines:\n" + "\n".join(bad)


def test_public_functions_take_few_parameters():
    bad = []
    for path in _modules():
        for name, fn in _functions(path):
            if any(part.startswith("_") and part != "__init__" for part in name.split(".")[1:]):
                continue
            a = fn.args
            params = [*a.posonlyargs, *a.args, *a.kwonlyargs]
            count = len([p for p in params if p.arg not in ("self", "cls")])
            if count > MAX_PUBLIC_PARAMS and name not in MANY_PARAMS_ALLOWED:
                bad.append(f"{name}: {count} parameters")
    assert not bad, f"public functions over {MAX_PUBLIC_PARAMS} parameters:\n" + "\n".join(bad)


@pytest.mark.parametrize(
    ("source", "expected"),
    [
        ("from .x import y", "scara_robust.model.x"),
        ("from ..lti import linearize", "scara_robust.lti"),
        ("from ..errors import ParameterError", "scara_robust.errors"),
    ],
)
def test_import_resolution(tmp_path, source, expected):
    # the checker itself: relative imports resolve against the module's package
    node = ast.parse(source).body[0]
    assert isinstance(node, ast.ImportFrom)
    assert _resolve("scara_robust.model.robot", False, node) == expected


def test_allow_lists_hold_no_stale_entries():
    # an entry whose function got short (or was removed) must leave the list
    long_now = {
        name
        for path in _modules()
        for name, fn in _functions(path)
        if _body_lines(fn) > MAX_BODY_LINES
    }
    assert set(LONG_FUNCTIONS_ALLOWED) <= long_now, set(LONG_FUNCTIONS_ALLOWED) - long_now
    many_now = set()
    for path in _modules():
        for name, fn in _functions(path):
            a = fn.args
            count = len([p for p in [*a.posonlyargs, *a.args, *a.kwonlyargs] if p.arg != "self"])
            if count > MAX_PUBLIC_PARAMS:
                many_now.add(name)
    assert set(MANY_PARAMS_ALLOWED) <= many_now, set(MANY_PARAMS_ALLOWED) - many_now
    local_now = {
        f"{_dotted(path)}:{target}"
        for path in _modules()
        for _, target, in_func in _imports(path)
        if in_func
    }
    assert LOCAL_IMPORTS_ALLOWED <= local_now, LOCAL_IMPORTS_ALLOWED - local_now
