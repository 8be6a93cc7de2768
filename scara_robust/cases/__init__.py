"""Named cases: complete settings of a published experiment (the paper's SR 60)."""
