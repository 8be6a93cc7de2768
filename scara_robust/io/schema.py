"""The JSON Schemas of the file contracts, shipped in the package, and validation against them.

``design-1.schema.json`` describes ``design.json`` (``scara-robust/design/1``) and
``summary-1.schema.json`` describes ``summary.json`` (``scara-robust/summary/1``); both are
JSON Schema draft 2020-12 and live in ``scara_robust/io/schemas/``. :func:`validate` checks a
document and raises the package's error with the schema's message in one line.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Mapping
from importlib import resources
from typing import Any

import jsonschema

from ..errors import DesignFileError, ScaraRobustError

__all__ = ["DESIGN_SCHEMA", "SCHEMA_FILES", "SUMMARY_SCHEMA", "load_schema", "validate"]

DESIGN_SCHEMA = "scara-robust/design/1"
SUMMARY_SCHEMA = "scara-robust/summary/1"

#: Schema name -> file in ``scara_robust/io/schemas/``.
SCHEMA_FILES = {
    DESIGN_SCHEMA: "design-1.schema.json",
    SUMMARY_SCHEMA: "summary-1.schema.json",
}

#: Longest excerpt of the offending value quoted in a message [characters].
_QUOTE_CHARS = 80


@functools.cache
def load_schema(name: str) -> dict[str, Any]:
    """The JSON Schema of ``name`` (``"scara-robust/design/1"`` or ``"scara-robust/summary/1"``)."""
    if name not in SCHEMA_FILES:
        raise DesignFileError(f"no schema '{name}'; the package has {', '.join(SCHEMA_FILES)}.")
    text = resources.files(__package__).joinpath("schemas", SCHEMA_FILES[name]).read_text("utf-8")
    schema: dict[str, Any] = json.loads(text)
    return schema


@functools.cache
def _validator(name: str) -> jsonschema.Draft202012Validator:
    return jsonschema.Draft202012Validator(load_schema(name))


def validate(
    doc: Mapping[str, Any],
    name: str,
    what: str = "document",
    error: type[ScaraRobustError] = DesignFileError,
) -> None:
    """Raise ``error`` unless ``doc`` validates against the schema ``name``.

    Parameters
    ----------
    doc
        The parsed JSON document.
    name
        Schema name (:data:`DESIGN_SCHEMA`, :data:`SUMMARY_SCHEMA`).
    what
        What the document is, for the message (``"design file 'd.json'"``).
    error
        Exception class to raise.

    Examples
    --------
    >>> validate({"schema": "scara-robust/summary/1", "grid": {"vertices": 0}}, SUMMARY_SCHEMA)
    Traceback (most recent call last):
    ...
    scara_robust.errors.DesignFileError: document does not follow scara-robust/summary/1 at grid.vertices: 0 is less than the minimum of 1.
    """
    best = jsonschema.exceptions.best_match(_validator(name).iter_errors(doc))
    if best is None:
        return
    where = ".".join(str(p) for p in best.absolute_path) or "the top level"
    raise error(f"{what} does not follow {name} at {where}: {_one_line(best)}.")


def _one_line(err: jsonschema.ValidationError) -> str:
    """The schema's message, with a long offending value shortened, on one line."""
    message = err.message
    quoted = repr(err.instance)
    if len(quoted) > _QUOTE_CHARS and message.startswith(quoted):
        message = quoted[:_QUOTE_CHARS] + "..." + message[len(quoted) :]
    return " ".join(message.split()).rstrip(".")
