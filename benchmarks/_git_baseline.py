"""Modules of an earlier commit of this repository, imported beside today's package.

A benchmark's baseline is often "the code before the change": instead of a copy of it in the
tree, :func:`load_baseline` reads the modules from git at that commit (``git show``), rewrites
their relative imports so that the modules of the set import each other and everything else is
today's ``scara_robust``, and imports them as ``<alias>.<name>``. Needs a git checkout with
that commit (a clone, not an sdist).
"""

from __future__ import annotations

import re
import subprocess
import sys
import types
from collections.abc import Mapping
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

_FROM = re.compile(r"^(\s*)from\s+(\.+)([\w.]*)\s+import\s+(.*)$")


def _absolute(package: str, dots: str, rest: str) -> str:
    parts = package.split(".")
    base = parts[: len(parts) - (len(dots) - 1)]
    return ".".join(base + ([rest] if rest else []))


def _rewrite(source: str, package: str, mapping: Mapping[str, str], alias: str) -> str:
    """``from .x import y`` made absolute; modules of ``mapping`` point into ``alias``."""
    out = []
    for line in source.splitlines():
        m = _FROM.match(line)
        if m is None:
            out.append(line)
            continue
        indent, dots, rest, names = m.groups()
        target = _absolute(package, dots, rest)
        single = names.split(" as ")[0].strip()
        if f"{target}.{single}" in mapping and "," not in names and "(" not in names:
            out.append(
                f"{indent}from {alias} import {mapping[f'{target}.{single}']}"
                + (f" as {names.split(' as ')[1].strip()}" if " as " in names else "")
            )
        elif target in mapping:
            out.append(f"{indent}from {alias}.{mapping[target]} import {names}")
        else:
            out.append(f"{indent}from {target} import {names}")
    return "\n".join(out) + "\n"


def load_baseline(commit: str, modules: Mapping[str, str], alias: str) -> types.ModuleType:
    """Import ``modules`` (today's dotted name -> short name) as of ``commit`` under ``alias``.

    Returns the package ``alias``; its modules are attributes (``pkg.margins``), imported in
    the order given (a module must come after the ones it imports).
    """
    pkg = types.ModuleType(alias)
    pkg.__path__ = []  # a package: ``from alias import x`` works
    sys.modules[alias] = pkg
    for dotted, short in modules.items():
        path = dotted.replace(".", "/") + ".py"
        try:
            source = subprocess.run(
                ["git", "show", f"{commit}:{path}"],
                cwd=ROOT,
                capture_output=True,
                text=True,
                check=True,
            ).stdout
        except (OSError, subprocess.CalledProcessError) as exc:
            raise SystemExit(
                f"the baseline needs {path} at commit {commit} from git ({exc}); run the "
                "benchmark in a git clone of the repository."
            ) from exc
        package = dotted.rsplit(".", 1)[0]
        code = _rewrite(source, package, modules, alias)
        mod = types.ModuleType(f"{alias}.{short}")
        mod.__file__ = f"{commit[:8]}:{path}"
        sys.modules[mod.__name__] = mod
        exec(compile(code, mod.__file__, "exec"), mod.__dict__)
        setattr(pkg, short, mod)
    return pkg
