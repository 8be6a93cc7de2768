"""Handlers of the ``scara-robust`` subcommands, one module each.

:mod:`scara_robust.app.cli` builds the argument parser without importing them and dispatches
to ``<module>:run`` by import path (see :mod:`scara_robust._lazy`), so ``--help`` stays fast.
Each ``run(args)`` returns the exit status.
"""
