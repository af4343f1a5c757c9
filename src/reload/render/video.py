"""Videos of any policy: ``record(policy, "out.mp4" | "out.gif", episodes=K, seed=S)``.

Episodes are keyed and run by the one rollout the evaluation harness runs
(:mod:`reload.sim.rollout`), recording every step, so the video of episode ``e``
of seed ``s`` shows the same episode, with the same return, as row ``e`` of
``reload evaluate`` with that seed.

Each episode gives ``B + 1`` frames (the start and one per step, B its budget),
or ``max_steps + 1`` when ``max_steps`` cuts it short. ``.mp4`` goes through
imageio-ffmpeg (H.264), ``.gif`` through imageio's pillow plugin. The file is
written to a temporary name beside the target and renamed when complete.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path

import jax
import numpy as np

from reload.fileio import atomic_write
from reload.render.episodes import episode_steps
from reload.sim import core
from reload.sim.params import SimParams

FORMATS = (".mp4", ".gif")


def rollout_frames(policy, params: SimParams | None = None, *, episodes: int = 1, seed: int = 0,
                   max_steps: int | None = None, scale: float = 1.0,
                   summaries: list | None = None, camera: bool = False) -> Iterator[np.ndarray]:
    """Yield rgb frames of ``episodes`` episodes of ``policy`` (a name, a checkpoint
    path or a :class:`~reload.policies.base.Policy`). A dict per episode
    (``episode``, ``return``, ``max_available``, ``steps``) is appended to
    ``summaries`` when given. ``camera``: add the robot's camera view beside the
    world (:class:`~reload.render.renderer.SimRenderer`)."""
    from reload.policies import get_policy
    from reload.render.renderer import SimRenderer

    params = params or SimParams()
    pol = get_policy(policy)
    params = pol.params_override(params)
    if not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"record: episodes={episodes!r} must be an integer >= 1")
    if max_steps is not None and max_steps < 1:
        raise ValueError(f"record: max_steps={max_steps!r} must be >= 1")

    renderer = SimRenderer(params, mode="rgb_array", camera=camera)
    try:
        for e in range(episodes):
            first, steps = episode_steps(pol, params, seed, e)
            state = first
            trail = [tuple(np.asarray(state.robot_pos).tolist())]
            renderer.title = f"policy {pol.name}   episode {e} (seed {seed})"
            yield _scaled(renderer.draw(state, info={}, reward=0.0, trail=trail), scale)
            budget = int(first.budget)
            horizon = budget if max_steps is None else min(budget, max_steps)
            for t in range(horizon):
                state = jax.tree.map(lambda x, t=t: x[t], steps["state"])
                info = jax.tree.map(lambda x, t=t: x[t], steps["info"])
                trail.append(tuple(np.asarray(state.robot_pos).tolist()))
                yield _scaled(renderer.draw(state, info=info, reward=float(steps["reward"][t]),
                                            trail=trail), scale)
            if summaries is not None:
                summaries.append({
                    "episode": e, "steps": int(state.time), "budget": int(state.initial_budget),
                    "num_targets": int(state.num_targets),
                    "return": float(state.episode_return),
                    "max_available": float(core.max_available(state.initial_budget, params)),
                })
    finally:
        renderer.close()


def _scaled(frame: np.ndarray, scale: float) -> np.ndarray:
    if scale == 1.0:
        return frame
    import pygame

    h, w = frame.shape[:2]
    # keep both sides multiples of 16 (what H.264 encoders want)
    nw, nh = max(16, int(round(w * scale / 16)) * 16), max(16, int(round(h * scale / 16)) * 16)
    surf = pygame.surfarray.make_surface(frame.transpose(1, 0, 2))
    small = pygame.transform.smoothscale(surf, (nw, nh))
    return np.ascontiguousarray(pygame.surfarray.array3d(small).transpose(1, 0, 2))


def check_output(out: str | os.PathLike) -> Path:
    """``out`` as a Path if a video can be written there, else a ValueError that says
    why: the wrong ending, an existing directory, or a file where a directory of the
    path would have to be."""
    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        raise ValueError(f"record: output {str(out)!r} must end in one of {FORMATS}")
    if out.is_dir():
        raise ValueError(f"record: output {str(out)!r} is a directory; name a file in it")
    for parent in out.parents:
        if parent.exists() or parent.is_symlink():
            if not parent.is_dir():
                raise ValueError(f"record: cannot write {str(out)!r}: {str(parent)!r} is a "
                                 "file, not a directory")
            break
    return out


def write_video(frames, out: str | os.PathLike, fps: int = 15) -> int:
    """Write frames to ``out`` (.mp4 or .gif), atomically. Returns the frame count."""
    import imageio.v2 as imageio

    out = check_output(out)
    ext = out.suffix.lower()
    if not (isinstance(fps, (int, float)) and fps > 0):
        raise ValueError(f"record: fps={fps!r} must be a positive number")
    n = 0

    def write(tmp: str) -> None:
        nonlocal n
        if ext == ".mp4":
            writer = imageio.get_writer(tmp, format="FFMPEG", fps=fps, codec="libx264",
                                        quality=7, macro_block_size=16,
                                        ffmpeg_log_level="error")
        else:
            # the pillow GIF writer takes the frame duration in milliseconds
            writer = imageio.get_writer(tmp, format="GIF", mode="I", duration=1000.0 / fps,
                                        loop=0)
        with writer:
            for frame in frames:
                if n == 0:
                    with warnings.catch_warnings():
                        # imageio-ffmpeg starts ffmpeg (fork+exec) at the first frame; JAX
                        # warns about any fork, but the child execs at once, so nothing
                        # of JAX runs in it
                        warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called")
                        writer.append_data(frame)
                else:
                    writer.append_data(frame)
                n += 1
        if n == 0:
            raise ValueError("record: no frames to write")

    atomic_write(out, write, suffix=ext)
    return n


def record(policy, out: str | os.PathLike, *, episodes: int = 1, seed: int = 0,
           params: SimParams | None = None, fps: int = 15, max_steps: int | None = None,
           scale: float = 1.0, progress: Callable[[int], None] | None = None,
           camera: bool = False) -> dict:
    """Record ``episodes`` episodes of ``policy`` to ``out`` (.mp4 or .gif).

    Returns ``{"path", "frames", "episodes": [per-episode dicts]}``.
    """
    check_output(out)  # fail before compiling anything
    summaries: list[dict] = []
    frames = rollout_frames(policy, params, episodes=episodes, seed=seed, max_steps=max_steps,
                            scale=scale, summaries=summaries, camera=camera)
    if progress is not None:
        frames = _counting(frames, progress)
    n = write_video(frames, out, fps=fps)
    return {"path": str(out), "frames": n, "episodes": summaries}


def _counting(frames, progress):
    for i, f in enumerate(frames):
        progress(i + 1)
        yield f
