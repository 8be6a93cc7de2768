"""The controller-fit step before issue 13 (margins, reduction, sampled loop), kept verbatim
so that ``bench_controller_fit.py`` times the old path against the new one in the same run."""
