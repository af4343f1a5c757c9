"""The keys of ``reload play`` and of the envs' ``get_keys_to_action``: key names ->
pygame codes, and a set of pressed keys -> an action in the env's format (arrows
drive and turn and combine, space stays)."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame  # noqa: E402

from reload.sim.actions import action_format  # noqa: E402
from reload.sim.params import SimParams  # noqa: E402

KEY_NAMES: dict[str, int] = {
    "up": pygame.K_UP, "down": pygame.K_DOWN, "left": pygame.K_LEFT, "right": pygame.K_RIGHT,
    "space": pygame.K_SPACE, "p": pygame.K_p, "r": pygame.K_r, "esc": pygame.K_ESCAPE,
}
ARROWS = (pygame.K_UP, pygame.K_DOWN, pygame.K_LEFT, pygame.K_RIGHT)


def keys_to_action(keys: set[int], params: SimParams):
    """The action for a set of pressed keys (arrows and/or space)."""
    v = (pygame.K_UP in keys) - (pygame.K_DOWN in keys)
    w = (pygame.K_LEFT in keys) - (pygame.K_RIGHT in keys)
    fmt = action_format(params)
    if fmt.discrete:  # the closest discrete action: turning first, as the format maps twists
        return int(fmt.from_twist(np.float32(v), np.float32(w), params))
    return np.array([v, w], dtype=np.float32)


def parse_script(script: Sequence[str]) -> list[list[int]]:
    """Key names -> pygame key codes, per frame; a clear error for unknown names."""
    frames = []
    for i, entry in enumerate(script):
        codes = []
        for name in str(entry).lower().split("+"):
            name = name.strip()
            if name not in KEY_NAMES:
                raise ValueError(f"scripted_keys[{i}] = {entry!r}: unknown key {name!r}; "
                                 f"valid keys: {sorted(KEY_NAMES)} (combine with '+')")
            codes.append(KEY_NAMES[name])
        frames.append(codes)
    return frames
