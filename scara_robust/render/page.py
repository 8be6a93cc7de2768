"""The self-contained HTML page of an animation.

meshcat's JavaScript viewer (``main.min.js``) is inlined, and the scene is embedded as meshcat
scene commands, msgpack-encoded and base64'd inside a JSON data block, which a small loader
script feeds to ``viewer.handle_command_bytearray`` (what meshcat's ``static_html()`` does with
the commands its server recorded, minus the server). Strings from untrusted files reach the page
as data only: in the base64 commands or in the JSON block, whose ``<``, ``>``, ``&``, U+2028 and
U+2029 are ``\\uXXXX`` escapes, put into the page by the loader with ``textContent``; the
``<title>`` is HTML-escaped. A Content-Security-Policy lets only the page's two scripts run (by
their SHA-256) and forbids every fetch (``default-src 'none'``).
"""

from __future__ import annotations

import base64
import functools
import hashlib
import html
import json
import re
from collections.abc import Mapping, Sequence
from importlib import resources
from typing import Any

import umsgpack

from ..errors import RenderError

__all__ = ["DATA_ELEMENT_ID", "encode_commands", "json_for_script", "page_html", "viewer_js"]

#: ``id`` of the page's JSON data block.
DATA_ELEMENT_ID = "scara-robust-data"


def viewer_js() -> str:
    """meshcat's bundled viewer (``main.min.js``), checked to be safe to inline."""
    try:
        src = (resources.files("meshcat") / "viewer" / "dist" / "main.min.js").read_text("utf-8")
    except (FileNotFoundError, OSError) as exc:
        raise RenderError(
            f"meshcat's viewer script main.min.js is missing ({exc}); reinstall meshcat "
            "(`pip install --force-reinstall meshcat`)."
        ) from exc
    if re.search(r"</script|<!--", src, flags=re.IGNORECASE):
        raise RenderError(
            "meshcat's main.min.js contains '</script' or '<!--' and cannot be inlined safely; "
            "use the meshcat version this package was tested with (0.3.2)."
        )
    return src


def json_for_script(value: Any) -> str:
    """JSON text safe inside an HTML ``<script>`` element.

    ``<``, ``>``, ``&``, U+2028 and U+2029 are written as ``\\uXXXX`` escapes, so no string can
    close the element or start a comment, whatever it contains.
    """
    text = json.dumps(value, ensure_ascii=True, allow_nan=False, separators=(",", ":"))
    for ch, esc in (
        ("<", "\\u003c"),
        (">", "\\u003e"),
        ("&", "\\u0026"),
        ("\u2028", "\\u2028"),
        ("\u2029", "\\u2029"),
    ):
        text = text.replace(ch, esc)
    return text


_LOADER_JS = """
(function () {
  "use strict";
  var root = document.documentElement;
  var data = JSON.parse(document.getElementById("%(data_id)s").textContent);
  document.getElementById("scara-title").textContent = data.title;
  var legend = document.getElementById("scara-legend");
  data.tracks.forEach(function (entry) {
    var li = document.createElement("li");
    li.textContent = entry.description ? entry.name + ": " + entry.description : entry.name;
    legend.appendChild(li);
  });
  try {
    var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
    window.viewer = viewer;
    data.commands.forEach(function (b64) {
      var bin = atob(b64);
      var bytes = new Uint8Array(bin.length);
      for (var i = 0; i < bin.length; i++) { bytes[i] = bin.charCodeAt(i); }
      viewer.handle_command_bytearray(bytes);
    });
    root.setAttribute("data-scara-clips", String(viewer.animator.actions.length));
    root.setAttribute("data-scara-duration", String(viewer.animator.duration));
    root.setAttribute("data-scara-status", "ready");
    // Show the animation controls (play / pause / time) with the scene tree folded.
    var folders = viewer.gui.__folders || {};
    if (folders.Scene) { folders.Scene.close(); }
    viewer.gui.open();
    window.setInterval(function () {
      root.setAttribute("data-scara-time", viewer.animator.time.toFixed(2));
    }, 250);
  } catch (err) {
    root.setAttribute("data-scara-status", "error");
    document.getElementById("scara-error").textContent =
      "The 3D viewer could not start (" + err + "). It needs a browser with WebGL enabled.";
  }
})();
"""

_PAGE = """<!DOCTYPE html>
<html lang="en" data-scara-status="loading">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta http-equiv="Content-Security-Policy" content="%(csp)s">
<meta name="generator" content="scara-robust">
<title>%(title)s</title>
<style>
body { margin: 0; font-family: sans-serif; }
#meshcat-pane { width: 100vw; height: 100vh; overflow: hidden; }
#scara-info { position: absolute; left: 8px; top: 8px; padding: 6px 10px; color: #fff;
  background: rgba(0, 0, 0, 0.45); border-radius: 4px; font-size: 13px; max-width: 45vw; }
#scara-info h1 { font-size: 15px; margin: 0 0 4px 0; }
#scara-info ul { margin: 0; padding-left: 18px; }
#scara-error { color: #ffb0b0; }
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="scara-info"><h1 id="scara-title"></h1><ul id="scara-legend"></ul>
<div>Black line: reference path of the tool; red: its actual path. Translucent arms: other
vertices. Controls (top right): Animations &rarr; play / pause / reset / time / timeScale.</div>
<div id="scara-error"></div>
<noscript>This animation needs JavaScript and WebGL.</noscript></div>
<script>%(viewer_js)s</script>
<script type="application/json" id="%(data_id)s">%(data_json)s</script>
<script>%(loader_js)s</script>
</body>
</html>
"""


def page_html(
    title: str,
    legend: Sequence[tuple[str, str]],
    encoded: Sequence[str],
    meta: Mapping[str, Any],
) -> str:
    """The HTML page: meshcat's viewer, the data block and the loader, under a strict CSP.

    Parameters
    ----------
    title
        Page title and heading (plain text).
    legend
        ``(name, description)`` of each labelled arm (plain text).
    encoded
        The scene commands, msgpack-packed and base64-encoded (:func:`encode_commands`).
    meta
        Facts about the animation, stored in the data block (robot, fps, frames, duration).
    """
    data = {
        "title": title,
        "tracks": [{"name": name, "description": text} for name, text in legend],
        "meta": dict(meta),
        "commands": list(encoded),
    }
    viewer_js = _viewer_js_cached()
    loader_js = _LOADER_JS % {"data_id": DATA_ELEMENT_ID}
    # Only these two scripts may run (by hash): even markup that slipped into the page could not
    # execute, and nothing may be fetched (default-src 'none').
    hashes = " ".join(
        "'sha256-" + base64.b64encode(hashlib.sha256(js.encode("utf-8")).digest()).decode() + "'"
        for js in (viewer_js, loader_js)
    )
    csp = f"default-src 'none'; script-src {hashes}; style-src 'unsafe-inline'; img-src data: blob:"
    return _PAGE % {
        "csp": csp,
        "title": html.escape(title, quote=True)
        .replace("\u2028", "&#8232;")
        .replace("\u2029", "&#8233;"),
        "viewer_js": viewer_js,
        "data_id": DATA_ELEMENT_ID,
        "data_json": json_for_script(data),
        "loader_js": loader_js,
    }


def encode_commands(commands: Sequence[Mapping[str, Any]]) -> list[str]:
    """Each meshcat command msgpack-packed (floats as float32) and base64-encoded."""
    return [
        base64.b64encode(umsgpack.packb(cmd, force_float_precision="single")).decode("ascii")
        for cmd in commands
    ]


@functools.lru_cache(maxsize=1)
def _viewer_js_cached() -> str:
    return viewer_js()
