"""Deferred imports: the one mechanism that keeps ``import scara_robust`` and ``--help`` fast.

Pinocchio, python-control, matplotlib and meshcat take about a second to import. The package's
entry points therefore name what they expose by *import path*, ``"package.module:attribute"``,
and import it on first use:

* ``scara_robust.__getattr__`` resolves the public API (``scara_robust.run_design``, ...);
* the command line dispatches each subcommand to its handler module by import path;
* moved names keep working as deprecated aliases resolved the same way.

Everything else imports at module level, as usual.
"""

from __future__ import annotations

import importlib
import warnings
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["module_getattr", "resolve"]


def resolve(path: str) -> Any:
    """The object named by ``"package.module:attribute"`` (importing the module if needed).

    >>> resolve("scara_robust.errors:ParameterError").__name__
    'ParameterError'
    """
    module, sep, attribute = path.partition(":")
    if not sep or not module or not attribute:
        raise ValueError(f"import path '{path}' is not of the form 'package.module:attribute'.")
    return getattr(importlib.import_module(module), attribute)


def module_getattr(
    module_name: str, names: Mapping[str, str], *, deprecated: bool = False
) -> Callable[[str], Any]:
    """A module-level ``__getattr__`` (PEP 562) that resolves ``names`` on first access.

    Parameters
    ----------
    module_name
        ``__name__`` of the module that installs it (for the messages).
    names
        Attribute name -> import path ``"package.module:attribute"``.
    deprecated
        Warn (``DeprecationWarning``) that the name moved to its import path.
    """

    def __getattr__(name: str) -> Any:
        try:
            path = names[name]
        except KeyError:
            raise AttributeError(f"module '{module_name}' has no attribute '{name}'") from None
        if deprecated:
            new = path.replace(":", ".")
            warnings.warn(
                f"{module_name}.{name} moved to {new}; import it from there.",
                DeprecationWarning,
                stacklevel=2,
            )
        return resolve(path)

    return __getattr__
