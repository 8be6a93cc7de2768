"""meshcat's server, bound to 127.0.0.1 only: ``python -m scara_robust.render.live_server``.

meshcat's ``ZMQWebSocketBridge`` binds its ZeroMQ socket to 127.0.0.1 but lets tornado's web
server listen on every interface; here the web application it makes listens on 127.0.0.1 too.
The server prints ``zmq_url=...`` and ``web_url=...`` and runs until it is terminated.
"""

from __future__ import annotations

import functools
import os
import threading
import time
import warnings
from typing import Any

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)  # pyzmq's ioloop notice
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

__all__ = ["LoopbackBridge", "main"]

LOOPBACK = "127.0.0.1"


class LoopbackBridge(ZMQWebSocketBridge):
    """meshcat's bridge whose web server listens on 127.0.0.1 only."""

    def make_app(self) -> Any:
        app = super().make_app()
        app.listen = functools.partial(app.listen, address=LOOPBACK)
        return app


def _exit_with_parent(period_s: float = 0.5) -> None:
    """End this server when the process that started it is gone (even if it was killed)."""
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(period_s)
        os._exit(0)

    threading.Thread(target=watch, daemon=True).start()


def main() -> None:
    """Start the bridge on free ports, print its addresses, serve until terminated."""
    _exit_with_parent()
    bridge = LoopbackBridge(host=LOOPBACK)
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
