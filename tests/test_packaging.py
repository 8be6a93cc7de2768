"""The packaging tells the truth: what the package imports is declared, and what is declared is
imported; the licence file matches the declared licence; the schemas ship with the package."""

from __future__ import annotations

import ast
import functools
import re
import sys
from importlib import metadata, resources
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

from .test_architecture import OPTIONAL_IMPORTS

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "scara_robust"
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _requirement_name(req: str) -> str:
    return _norm(re.split(r"[\s<>=!~;\[(]", req.strip(), maxsplit=1)[0])


def _imported_top_modules() -> dict[str, set[str]]:
    """Third-party top-level module -> package modules importing it (function level included)."""
    out: dict[str, set[str]] = {}
    for path in PKG.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            for name in names:
                top = name.split(".")[0]
                if top != "scara_robust" and top not in sys.stdlib_module_names:
                    out.setdefault(top, set()).add(str(path.relative_to(ROOT)))
    return out


@functools.cache
def _module_map() -> dict[str, set[str]]:
    """Top-level module -> distributions, including those installed below a prefix (the cmeel
    wheels of Pinocchio and Coal put theirs in ``cmeel.prefix/lib/pythonX.Y/site-packages``)."""
    out = {m: {_norm(d) for d in ds} for m, ds in metadata.packages_distributions().items()}
    for dist in metadata.distributions():
        for f in dist.files or ():
            parts = f.parts
            if "site-packages" in parts[:-1]:
                top = parts[parts.index("site-packages") + 1]
                out.setdefault(top.removesuffix(".py"), set()).add(_norm(dist.metadata["Name"]))
    return out


def _distributions_of(module: str) -> set[str]:
    return _module_map().get(module, set())


RUNTIME = {_requirement_name(r) for r in PYPROJECT["project"]["dependencies"]}
EXTRAS = {
    _requirement_name(r)
    for reqs in PYPROJECT["project"]["optional-dependencies"].values()
    for r in reqs
}


def test_every_imported_module_is_declared():
    missing = []
    for module, users in sorted(_imported_top_modules().items()):
        dists = _distributions_of(module)
        assert dists, f"'{module}' (imported by {sorted(users)}) is not installed"
        declared = RUNTIME if module not in OPTIONAL_IMPORTS else RUNTIME | EXTRAS
        if not dists & declared:
            missing.append(f"{module} ({'/'.join(sorted(dists))}) imported by {sorted(users)}")
    assert not missing, "imported but not declared:\n" + "\n".join(missing)


def test_every_runtime_dependency_is_imported():
    provided: set[str] = set()
    for module in _imported_top_modules():
        provided |= _distributions_of(module)
    unused = sorted(RUNTIME - provided)
    assert not unused, f"declared runtime dependencies the package never imports: {unused}"


def test_optional_imports_are_never_required_at_module_level():
    # an optional dependency is imported inside the function that needs it, nowhere else
    for path in PKG.rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in tree.body:
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
                if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names = [node.module]
                for name in names:
                    assert name.split(".")[0] not in OPTIONAL_IMPORTS, f"{path}: {name}"


def test_every_dependency_has_bounds():
    for req in PYPROJECT["project"]["dependencies"]:
        assert ">=" in req and "<" in req.replace("<=", ""), (
            f"{req}: needs a lower and an upper bound"
        )


def test_the_licence_file_is_the_declared_licence():
    assert PYPROJECT["project"]["license"] == {"text": "BSD-3-Clause"}
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("BSD 3-Clause License")
    assert "Neither the name of the copyright holder" in text


def test_the_version_is_read_from_one_place():
    from scara_robust import __version__

    assert PYPROJECT["project"]["dynamic"] == ["version"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {
        "attr": "scara_robust._version.__version__"
    }
    assert metadata.version("scara-robust") == __version__


def test_the_schemas_ship_with_the_package():
    data = PYPROJECT["tool"]["setuptools"]["package-data"]["scara_robust"]
    assert "io/schemas/*.schema.json" in data
    files = resources.files("scara_robust").joinpath("io", "schemas")
    assert sorted(f.name for f in files.iterdir() if f.name.endswith(".schema.json")) == [
        "design-1.schema.json",
        "summary-1.schema.json",
    ]
