"""``python -m scara_robust``: the ``scara-robust`` command."""

from __future__ import annotations

import sys

from .app.cli import console

if __name__ == "__main__":
    sys.exit(console())
