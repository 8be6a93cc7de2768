"""Figures and the self-contained HTML animation.

Figures are matplotlib ``Figure`` objects (:mod:`.joint_plot`, :mod:`.cover_plot`), saved with
:func:`.figures.save_figure`; the animation (:mod:`.animate`) is built from trajectories in
memory or in a ``trajectories.npz`` and shown from disk, inline in Jupyter or in meshcat's live
viewer (:mod:`.live`).
"""
