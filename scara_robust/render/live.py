"""A live meshcat viewer of an animation's scene, for those who want to orbit it interactively.

:func:`serve_commands` starts meshcat's own server (``meshcat.servers.zmqserver``) in a child
process, bound to this machine only (127.0.0.1: its ZeroMQ socket and its web server), sends it
the scene commands of an :class:`~scara_robust.render.animate.Animation`, and returns a
:class:`LiveViewer` with the URL to open. The static HTML page stays the default way to look at
an animation; this is an addition.
"""

from __future__ import annotations

import contextlib
import functools
import io
import os
import re
import select
import subprocess
import sys
import time
import webbrowser
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..errors import RenderError

__all__ = ["LiveViewer", "serve_commands"]

#: Seconds to wait for the server to print its addresses.
START_TIMEOUT_S = 30.0


class _Lowered:
    """A command that is already lowered (what meshcat's window ``send`` expects)."""

    def __init__(self, data: Mapping[str, Any]) -> None:
        self._data = data

    def lower(self) -> Mapping[str, Any]:
        return self._data


@dataclass
class LiveViewer:
    """A running meshcat server showing a scene.

    Attributes
    ----------
    url
        Where to open the viewer (``http://127.0.0.1:<port>/static/``).
    zmq_url
        The server's ZeroMQ address (``tcp://127.0.0.1:<port>``).
    process
        The server process (started by :func:`serve_commands`, ended by :meth:`close`).
    """

    url: str
    zmq_url: str
    process: subprocess.Popen[bytes] = field(repr=False)
    _window: Any = field(default=None, repr=False)

    def send(self, commands: Sequence[Mapping[str, Any]]) -> None:
        """Send more lowered meshcat commands to the viewer."""
        for command in commands:
            self._window.send(_Lowered(command))

    def scene_html(self) -> str:
        """The server's own static page of the current scene (meshcat's ``get_scene``)."""
        return str(self._window.get_scene())

    def wait(self, timeout_s: float | None = None) -> None:
        """Block until the server ends (or ``timeout_s`` [s] pass); Ctrl-C stops waiting."""
        try:
            self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            pass

    def close(self) -> None:
        """Stop the server process (and its web server)."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=5)

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _read_addresses(proc: subprocess.Popen[bytes], timeout_s: float) -> dict[str, str]:
    """``zmq_url`` and ``web_url`` from the first lines the server prints."""
    found: dict[str, str] = {}
    deadline = time.monotonic() + timeout_s
    assert proc.stdout is not None
    while len(found) < 2:
        left = deadline - time.monotonic()
        if left <= 0 or proc.poll() is not None:
            proc.kill()
            raise RenderError(
                "the meshcat server did not start (no address printed); check that meshcat is "
                "installed (`pip install meshcat`) and that local ports 6000+ and 7000+ are free."
            )
        ready, _, _ = select.select([proc.stdout], [], [], min(left, 0.5))
        if ready:
            line = proc.stdout.readline().decode("utf-8", "replace").strip()
            match = re.fullmatch(r"(zmq_url|web_url)=(\S+)", line)
            if match:
                found[match.group(1)] = match.group(2)
    return found


def serve_commands(
    commands: Sequence[Mapping[str, Any]], *, open_browser: bool = False
) -> LiveViewer:
    """Start meshcat's server on 127.0.0.1 and show ``commands`` in it.

    Parameters
    ----------
    commands
        Lowered meshcat scene commands (an animation's ``commands``).
    open_browser
        Also open the viewer's URL in the default web browser.

    Returns
    -------
    LiveViewer
        The running server; call ``close()`` (or use it as a context manager) to stop it.

    Raises
    ------
    RenderError
        The server did not start.
    """
    import meshcat.visualizer as mcv  # optional at use: starting a server needs zmq and tornado

    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "scara_robust.render.live_server"],
        bufsize=0,  # unbuffered: select() then sees each line the server prints
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        stdin=subprocess.DEVNULL,
        env=env,
        start_new_session=True,
    )
    addresses = _read_addresses(proc, START_TIMEOUT_S)
    for name, url in addresses.items():
        if not re.match(r"^[a-z]+://127\.0\.0\.1:\d+", url):
            proc.kill()
            raise RenderError(f"the meshcat server is not on 127.0.0.1 ({name}={url}).")
    window = _quiet(mcv.ViewerWindow, addresses["zmq_url"], start_server=False, server_args=[])
    viewer = LiveViewer(addresses["web_url"], addresses["zmq_url"], proc, window)
    try:
        viewer.send(commands)
    except Exception:
        viewer.close()
        raise
    if open_browser:
        webbrowser.open(viewer.url, new=2)
    return viewer


def _quiet(factory: Any, *args: Any, **kwargs: Any) -> Any:
    """Call ``factory`` with its stdout chatter ("You can open the visualizer...") silenced."""
    with contextlib.redirect_stdout(io.StringIO()):
        return functools.partial(factory, *args, **kwargs)()
