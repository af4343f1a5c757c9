"""Seeing SimpleSim: :mod:`~reload.render.renderer` (pygame frames and window),
:mod:`~reload.render.icons` (per-class target icons), :mod:`~reload.render.play`
(keyboard driving), :mod:`~reload.render.video` (mp4 / gif of any policy) and
:mod:`~reload.render.figures` (the thesis's figures from saved results).

Submodules are imported on demand, so ``import reload`` never loads pygame or
matplotlib.
"""
