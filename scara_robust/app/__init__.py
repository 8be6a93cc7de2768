"""End-to-end runs, the summary document and the ``scara-robust`` command."""
