"""``reload play``: drive the robot yourself.

Turn-based: every key press (or every frame while an arrow key is held) is one
simulator step, so the budget only runs down while you act.

========  ==========================================
key       action
========  ==========================================
Up/Down   drive forward / backward (v = +1 / -1)
Left/Right turn left / right (w = +1 / -1)
(arrows combine: Up+Left drives forward while turning left)
Space     stay (one step with the zero twist)
P         pause / resume
R         abandon this episode and start a new one
Esc       quit (closing the window does too)
========  ==========================================

With the discrete action variant the keys map to the five discrete actions
(Up 2, Down 4, Left 3, Right 1, Space 0).

For tests and demos, :func:`play` takes ``scripted_keys``: a list of key names
(``"up"``, ``"down"``, ``"left"``, ``"right"``, ``"space"``, ``"p"``, ``"r"``,
``"esc"``, or combinations such as ``"up+left"``). Each entry is posted as
pygame ``KEYDOWN`` events for one frame and goes through the same event loop as
real key presses; the session ends when the script runs out.
"""

from __future__ import annotations

import dataclasses
import os
import sys
from collections.abc import Callable, Mapping, Sequence

import numpy as np

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame  # noqa: E402

from reload.envs.keys import ARROWS, keys_to_action, parse_script  # noqa: E402
from reload.sim.params import SimParams  # noqa: E402


@dataclasses.dataclass
class PlayLog:
    """What happened in a play session (returned by :func:`play`)."""

    poses: list[list[tuple[float, float, float]]]  # per episode: (x, y, heading) after each step
    actions: list[list[object]]  # per episode: the actions sent
    summaries: list[dict]  # one per finished or abandoned episode


def episode_summary(state, params: SimParams, ended_early: bool = False) -> dict:
    """A dict describing a (possibly unfinished) episode from its state."""
    m = int(np.asarray(state.num_targets))
    count = np.asarray(state.obs_count)[:m].astype(int)
    hbar = np.where(count > 0, np.asarray(state.entropy_sum)[:m] / np.maximum(count, 1), 1.0)
    prob = np.asarray(state.prob_sum)[:m]
    true = np.asarray(state.target_class)[:m].astype(int)
    guess = [int(np.argmax(prob[i])) if count[i] > 0 else None for i in range(m)]
    b0 = int(np.asarray(state.initial_budget))
    ret = float(np.asarray(state.episode_return))
    max_av = params.reward_scale * (1.0 - params.reference_min_entropy) * b0
    return {
        "steps": int(np.asarray(state.time)), "budget": b0, "num_targets": m,
        "return": ret, "max_available": max_av, "percent_of_max": 100.0 * ret / max_av,
        "obs_count": count.tolist(), "mean_entropy": [float(h) for h in hbar],
        "true_class": [params.class_names[c] for c in true],
        "best_guess": [params.class_names[g] if g is not None else None for g in guess],
        "ended_early": ended_early,
    }


def format_summary(s: dict) -> str:
    head = "episode ended early" if s["ended_early"] else "episode finished"
    lines = [f"{head}: {s['steps']} of {s['budget']} steps, return {s['return']:.1f} "
             f"= {s['percent_of_max']:.1f}% of max available ({s['max_available']:.1f})"]
    for i in range(s["num_targets"]):
        g = s["best_guess"][i]
        verdict = "not seen" if g is None else ("right" if g == s["true_class"][i] else "wrong")
        lines.append(f"  target {i} ({s['true_class'][i]}): {s['obs_count'][i]} observations, "
                     f"mean entropy {s['mean_entropy'][i]:.3f}, best guess {g} ({verdict})")
    return "\n".join(lines)


def display_problem(environ: Mapping[str, str] | None = None,
                    platform: str | None = None) -> str | None:
    """Why no window can open here (one line, with what to do), or None. On X11 and
    Wayland systems SDL needs ``DISPLAY`` or ``WAYLAND_DISPLAY``; without them and
    without an ``SDL_VIDEODRIVER`` it fails to open a window and ``play`` would wait
    for keys that can never come."""
    env = os.environ if environ is None else environ
    platform = sys.platform if platform is None else platform
    if env.get("SDL_VIDEODRIVER") or platform.startswith(("win", "cygwin", "darwin")):
        return None
    if env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"):
        return None
    return ("no display: reload play opens a window, and neither DISPLAY nor "
            "WAYLAND_DISPLAY is set. Run it on a desktop (or under xvfb-run, or ssh -X), or "
            "set SDL_VIDEODRIVER=dummy for a scripted session: "
            "reload play --keys up,up,left,space,esc")


def _read_events(paused: bool) -> tuple[set[int], bool, bool, bool]:
    """This frame's pygame events: ``(pressed drive keys, quit, restart, paused)``."""
    pressed: set[int] = set()
    quit_now = restart = False
    for ev in pygame.event.get():
        if ev.type == pygame.QUIT:
            quit_now = True
        elif ev.type == pygame.KEYDOWN:
            if ev.key == pygame.K_ESCAPE:
                quit_now = True
            elif ev.key == pygame.K_p:
                paused = not paused
            elif ev.key == pygame.K_r:
                restart = True
            elif ev.key in ARROWS or ev.key == pygame.K_SPACE:
                pressed.add(ev.key)
    return pressed, quit_now, restart, paused


def _step(env, action, log: PlayLog, trail: list) -> tuple[float, bool, dict]:
    """One step of the session's env, logged: ``(reward, done, info)``."""
    _, reward, _, done, info = env.step(action)
    st = env.state
    pose = (float(st.robot_pos[0]), float(st.robot_pos[1]), float(st.robot_heading))
    log.poses[-1].append(pose)
    log.actions[-1].append(action)
    trail.append(pose[:2])
    return reward, done, info


def play(params: SimParams | None = None, seed: int = 0, *, fps: int = 15,
         scripted_keys: Sequence[str] | None = None, max_episodes: int | None = None,
         print_fn: Callable[[str], None] = print, camera: bool = False) -> PlayLog:
    """Play SimpleSim from the keyboard in a pygame window (see the module doc).

    Episode ``k`` of the session uses ``reset(seed=seed + k)``. Returns a
    :class:`PlayLog`. With ``scripted_keys`` the keys come from the list
    (headless with ``SDL_VIDEODRIVER=dummy``) and the session ends after it.
    ``camera``: show the robot's camera view beside the world.
    """
    from reload.envs.gym_env import SimpleSimEnv
    from reload.render.renderer import SimRenderer

    params = params or SimParams()
    script = parse_script(scripted_keys) if scripted_keys is not None else None
    problem = display_problem()
    if problem is not None:
        raise RuntimeError(problem)
    env = SimpleSimEnv(params=params)
    renderer = SimRenderer(params, mode="human", fps=fps, camera=camera)
    renderer.title = "you drive: arrows, space stay, P pause, R new, Esc quit"
    if script is None:
        pygame.key.set_repeat(250, 1000 // max(1, int(fps)))
    log = PlayLog(poses=[], actions=[], summaries=[])
    episode = 0

    def new_episode():
        env.reset(seed=seed + episode)
        st = env.state
        log.poses.append([])
        log.actions.append([])
        return [tuple(np.asarray(st.robot_pos).tolist())]

    def finish(ended_early: bool):
        s = episode_summary(env.state, params, ended_early)
        log.summaries.append(s)
        print_fn(format_summary(s))

    trail = new_episode()
    info, reward = {}, 0.0
    paused = False
    frame = 0
    try:
        while True:
            if script is not None:
                if frame >= len(script):
                    break
                for code in script[frame]:
                    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=code, mod=0))
            frame += 1
            pressed, quit_now, restart, paused = _read_events(paused)
            if quit_now:
                if env.state.time > 0:
                    finish(ended_early=True)
                break
            if restart:
                if env.state.time > 0:
                    finish(ended_early=True)
                episode += 1
                trail, info, reward = new_episode(), {}, 0.0
                pressed.clear()
            if script is None and not paused:
                held = pygame.key.get_pressed()
                pressed |= {k for k in ARROWS if held[k]}
            if pressed and not paused:
                reward, done, info = _step(env, keys_to_action(pressed, params), log, trail)
                if done:
                    finish(ended_early=False)
                    renderer.draw(env.state, info=info, reward=reward, trail=trail,
                                  message="episode over")
                    episode += 1
                    if max_episodes is not None and episode >= max_episodes:
                        break
                    trail, info, reward = new_episode(), {}, 0.0
            renderer.draw(env.state, info=info, reward=reward, trail=trail,
                          message="PAUSED (P to resume)" if paused else None)
    finally:
        renderer.close()
        env.close()
    return log
