"""Gymnasium front ends over the JAX core: a single :class:`SimpleSimEnv` and a
batched :class:`SimpleSimVectorEnv` (one jitted call steps every env).

Both draw their randomness from one stream key per environment: ``reset(seed=s)``
sets the stream to ``PRNGKey(s)`` (for ``s >= 2**32`` the higher 32-bit words are
folded in, see :func:`seed_to_key`; negative or non-integer seeds are refused with a
ValueError); every reset and step consumes one split of it
(see :func:`reload.sim.core.step_autoreset`). The vector env gives sub-env ``i``
the seed ``s + i``, so it reproduces ``N`` single envs seeded ``s, s+1, ...``.

Episodes end by truncation (``truncated=True``) when the budget reaches 0.
``gymnasium.make`` adds a ``TimeLimit`` of ``spec.max_episode_steps`` (the
default ``max_budget``, 400) on the registered ids; the budget always ends an
episode first.

JAX cannot run in a process forked from one that has started it (the fork
inherits JAX's thread pools without their threads, and the first compilation
deadlocks), so both envs refuse to be built there with a :class:`ForkError`
that says what to use instead: ``gymnasium.make_vec(..., vectorization_mode=
"async")`` needs ``vector_kwargs={"context": "spawn"}`` where the default start
method is ``fork`` (Linux before Python 3.14), and
``vectorization_mode="vector_entry_point"`` is far faster anyway.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from reload.envs import spaces as sp
from reload.envs.dispatch import prefer_inline_dispatch
from reload.sim import core, packing
from reload.sim.params import SimParams

RENDER_MODES = ["human", "rgb_array"]


class ForkError(RuntimeError):
    """A SimpleSim env was to be built in a process forked after JAX started."""


def _fork_message(what: str) -> str:
    return (f"{what}: JAX is multithreaded and deadlocks in a process forked from one that "
            "has started it. With gymnasium.make_vec use vectorization_mode="
            "'vector_entry_point' (every env in one jitted call, the fastest), or for "
            "subprocess workers pass vector_kwargs={'context': 'spawn'} (or 'forkserver'); "
            "with multiprocessing, use a 'spawn' or 'forkserver' context.")


# The process in which a SimpleSim env first ran JAX (None: none has here or in an
# ancestor). A fork copies it, so a forked child sees its parent's pid here and knows
# that JAX's thread pools were started before the fork: public facts (the pid), no
# at-fork hook and no look into JAX's private backend state. JAX started by other code
# and never by an env is not seen (docs/quickstart.md says so).
_jax_started_in: int | None = None


def _note_jax_start() -> None:
    """Record that this process runs JAX now (called as an env is built)."""
    global _jax_started_in
    if _jax_started_in is None:
        _jax_started_in = os.getpid()


def forked_after_jax() -> bool:
    """Whether this process is a fork of one in which a SimpleSim env had run JAX."""
    return _jax_started_in is not None and _jax_started_in != os.getpid()


def _calling_frames(depth: int = 8):
    """The frames of the env's constructor's callers (at most ``depth``).

    Read for two checks that gymnasium 1.4 gives an env no public means to make,
    which is why they look at its callers (issue 31 asked for public means; none
    exists, as checked against gymnasium 1.4's source): ``gymnasium.make`` keeps its
    ``max_episode_steps`` argument to itself (it is not among the env's keyword
    arguments, and the ``EnvSpec`` it sets on the env says ``max_episode_steps=None``)
    and adds the ``TimeLimit`` after the env is built; a registered
    ``additional_wrappers`` entry, which would see that TimeLimit, makes
    ``make_vec(..., vectorization_mode="vector_entry_point")`` refuse the id. And
    ``AsyncVectorEnv`` builds an env in the parent before it reads its ``context``
    and forks, the only moment at which the fork can still be refused (after it,
    JAX's own at-fork warning has fired and the worker is deadlocked)."""
    f = sys._getframe(2)
    for _ in range(depth):
        if f is None:
            return
        yield f
        f = f.f_back


def _check_process(what: str) -> None:
    """Refuse, with the fix in the message, to build an env where JAX would deadlock:
    in a forked child of a process that had started JAX, or (in the parent, before
    any worker exists) for a ``gymnasium.vector.AsyncVectorEnv`` about to fork its
    workers. AsyncVectorEnv builds one env in the parent first to read the spaces,
    which is where the second case is caught."""
    if forked_after_jax():
        raise ForkError(_fork_message(what))
    from gymnasium.vector import AsyncVectorEnv

    for f in _calling_frames():
        if f.f_code is AsyncVectorEnv.__init__.__code__:
            context = f.f_locals.get("context")
            method = context if context is not None else (
                multiprocessing.get_start_method(allow_none=True)
                or multiprocessing.get_all_start_methods()[0])
            if method == "fork":
                raise ForkError(_fork_message(
                    f"{what} in an AsyncVectorEnv whose workers fork (start method 'fork')"))
            return


def _check_time_limit(params: SimParams) -> None:
    """Under ``gymnasium.make``, refuse a ``max_budget`` above the ``TimeLimit`` that
    make adds from the id's ``spec.max_episode_steps`` when the caller gave no
    ``max_episode_steps`` of their own: the wrapper would cut episodes short."""
    from gymnasium.envs import registration

    for f in _calling_frames():
        if f.f_code is registration.make.__code__:
            spec = f.f_locals.get("env_spec")
            limit = getattr(spec, "max_episode_steps", None)
            if (f.f_locals.get("max_episode_steps") is None and limit is not None
                    and limit < params.max_budget):
                from reload.sim.params import ParamError

                raise ParamError(
                    f"max_budget={params.max_budget} is above the TimeLimit gymnasium.make "
                    f"puts on {spec.id} (spec.max_episode_steps={limit}, the default "
                    f"max_budget): pass max_episode_steps={params.max_budget} (or -1 for no "
                    "TimeLimit) to gymnasium.make, or episodes would be cut at "
                    f"{limit} steps")
            return


def make_params(params: SimParams | None = None, **options: Any) -> SimParams:
    """SimParams from an optional base and keyword options (validated)."""
    if params is not None and not isinstance(params, SimParams):
        raise TypeError(
            f"params must be a reload.sim.params.SimParams or None, got {type(params).__name__} "
            f"{params!r:.60}; pass single fields as keyword options instead, e.g. max_targets=3"
        )
    base = params if params is not None else SimParams()
    return base.replace(**options) if options else base


def _check_seed(seed: Any, where: str = "reset(seed=...)") -> int:
    """``seed`` as a Python int, or a ValueError naming it: any non-negative integer."""
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"{where}: seed={seed!r} is invalid: must be a non-negative integer "
                         f"(or None), got {type(seed).__name__}")
    seed = int(seed)
    if seed < 0:
        raise ValueError(f"{where}: seed={seed} is invalid: must be a non-negative integer")
    return seed


def seed_to_key(seed: int) -> jax.Array:
    """The stream key of a non-negative integer seed, without aliasing.

    ``PRNGKey(seed)`` for ``0 <= seed < 2**32`` (the keys every existing seed has always
    given); for larger seeds, ``PRNGKey(seed mod 2**32)`` with each higher 32-bit word
    folded in (``jax.random.fold_in``), so ``2**32`` does not replay ``0``.
    """
    seed = _check_seed(seed)
    key = jax.random.PRNGKey(seed & 0xFFFFFFFF)
    rest = seed >> 32
    while rest:
        key = jax.random.fold_in(key, rest & 0xFFFFFFFF)
        rest >>= 32
    return key


def _seed_key(seed: int | None) -> jax.Array:
    if seed is None:
        seed = int(np.random.SeedSequence().generate_state(1)[0])
    return seed_to_key(seed)


def _info_to_numpy(info: dict[str, jax.Array]) -> dict[str, np.ndarray]:
    return {k: np.asarray(v) for k, v in info.items()}


class EpisodeEndedError(gym.error.ResetNeeded, RuntimeError):
    """``step()`` called after the episode ended (``truncated=True``) without a
    ``reset()``: the budget would go negative, outside ``observation_space``."""


class SimpleSimEnv(gym.Env):
    """SimpleSim as a Gymnasium environment.

    Keyword options are :class:`~reload.sim.params.SimParams` fields (for example
    ``fov=45, max_targets=3, observation="absolute", action="discrete"``), or a
    whole ``params=SimParams(...)``. ``render_mode`` is ``None``, ``"human"``
    (a pygame window) or ``"rgb_array"`` (frames from :meth:`render`).

    ``info`` after every step: ``mean_entropy`` (T,), ``in_view`` (T,) bool,
    ``confidence`` (T,) this step's noisy true-class confidences (0 where not in
    view), ``max_available`` (the episode's 10 * (1 - 0.1717) * B). ``reset``'s
    info holds ``num_targets``, ``budget`` and ``max_available``.
    """

    metadata = {"render_modes": RENDER_MODES, "render_fps": 15}

    def __init__(self, render_mode: str | None = None, params: SimParams | None = None,
                 **options: Any):
        _check_process(type(self).__name__)
        _note_jax_start()
        prefer_inline_dispatch()  # one small call per step: inline is 3x faster (dispatch.py)
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode={render_mode!r}: must be None or one of {RENDER_MODES}")
        self.params = make_params(params, **options)
        _check_time_limit(self.params)
        self.render_mode = render_mode
        self.observation_space = sp.observation_space(self.params)
        self.action_space = sp.action_space(self.params)
        p = self.params
        # the action check of step(), looked up once: the lookup and the message's name
        # were a tenth of a step's time (docs/speed.md)
        self._check_action = sp.action_checker(p, where=f"{type(self).__name__}.step action")
        # The whole (key, state) travels as one packed float32 vector, and the
        # step's results come back as one float vector: see reload.sim.packing.
        key0 = jax.random.PRNGKey(0)
        carry = jax.eval_shape(lambda k: core.reset_stream(k, p)[::2], key0)
        self._carry_layout = packing.layout_of(carry)
        t = p.max_targets
        # result vector: obs, reward, done, mean_entropy, in_view, confidence, max_available
        n_obs = self.observation_space.shape[0]
        self._slices = {}
        i = 0
        for name, n in (("obs", n_obs), ("reward", 1), ("done", 1), ("mean_entropy", t),
                        ("in_view", t), ("confidence", t), ("max_available", 1)):
            self._slices[name] = slice(i, i + n)
            i += n

        def reset_packed(key):
            key, obs, state = core.reset_stream(key, p)
            return packing.pack((key, state)), obs

        def step_packed(carry_vec, action):
            key, state = packing.unpack(carry_vec, self._carry_layout)
            key, obs, state, reward, done, info = core.step_stream(key, state, action, p)
            res = jnp.concatenate([
                obs, reward[None], done.astype(jnp.float32)[None], info["mean_entropy"],
                info["in_view"].astype(jnp.float32), info["confidence"],
                info["max_available"][None],
            ])
            return packing.pack((key, state)), res

        self._reset_fn = jax.jit(reset_packed)
        self._step_fn = jax.jit(step_packed)
        self._carry: jax.Array | None = None
        self._ended = False
        self._renderer = None
        self._trail: list[tuple[float, float]] = []
        self._last_info: dict[str, Any] = {}
        self._last_reward = 0.0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            seed = _check_seed(seed, f"{type(self).__name__}.reset(seed=...)")
        super().reset(seed=seed)
        if seed is not None or self._carry is None:
            key = _seed_key(seed)
        else:
            key = self._key
        self._carry, obs = self._reset_fn(key)
        self._ended = False
        obs = np.asarray(obs)
        info = {
            "num_targets": int(self.state.num_targets),
            "budget": int(self.state.budget),
            "max_available": float(core.max_available(self.state.initial_budget, self.params)),
        }
        self._last_info, self._last_reward = {}, 0.0
        if self.render_mode is not None:
            self._trail = [tuple(np.asarray(self.state.robot_pos).tolist())]
            if self.render_mode == "human":
                self.render()
        return np.asarray(obs), info

    def step(self, action):
        if self._carry is None:
            raise RuntimeError("SimpleSimEnv.step() called before reset()")
        if self._ended:
            raise EpisodeEndedError(
                f"{type(self).__name__}.step(): the episode ended (truncated=True, the budget "
                "is spent); call reset() before step() after the episode ended")
        a = self._check_action(action)
        self._carry, res = self._step_fn(self._carry, a)
        res = np.asarray(res)
        sl = self._slices
        obs = res[sl["obs"]]
        reward = float(res[sl["reward"]][0])
        done = bool(res[sl["done"]][0])
        self._ended = done
        info = {
            "mean_entropy": res[sl["mean_entropy"]],
            "in_view": res[sl["in_view"]] > 0.5,
            "confidence": res[sl["confidence"]],
            "max_available": res[sl["max_available"]][0],
        }
        if self.render_mode is not None:
            self._trail.append(tuple(np.asarray(self.state.robot_pos).tolist()))
            self._last_info, self._last_reward = info, reward
            if self.render_mode == "human":
                self.render()
        return obs, reward, False, done, info

    @property
    def _key(self) -> jax.Array:
        return jnp.asarray(packing.unpack_numpy(np.asarray(self._carry), self._carry_layout)[0])

    @property
    def state(self) -> core.SimState | None:
        """The current :class:`~reload.sim.core.SimState` (NumPy arrays), or None."""
        if self._carry is None:
            return None
        return packing.unpack_numpy(np.asarray(self._carry), self._carry_layout)[1]

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode= to make()")
            return None
        if self.state is None:
            raise RuntimeError("render() called before reset()")
        if self._renderer is None:
            from reload.render.renderer import SimRenderer

            self._renderer = SimRenderer(self.params, mode=self.render_mode,
                                         fps=self.metadata["render_fps"])
        return self._renderer.draw(self.state, info=self._last_info, reward=self._last_reward,
                                   trail=self._trail)

    def get_keys_to_action(self) -> dict[tuple[int, ...], Any]:
        """Pygame key combinations -> actions, for ``gymnasium.utils.play.play``: the
        keys of ``reload play`` (arrows drive and turn and combine, space stays).
        Every combination of those five keys is mapped, so play's ``noop`` is only
        used while no key is held: pass ``noop=np.zeros(2, np.float32)`` for the
        continuous ids (or ``wait_on_player=True``); the discrete id's 0 stays."""
        import itertools

        from reload.envs.keys import KEY_NAMES, keys_to_action

        codes = [KEY_NAMES[k] for k in ("up", "down", "left", "right", "space")]
        out = {}
        for n in range(1, len(codes) + 1):
            for combo in itertools.combinations(codes, n):
                out[tuple(sorted(combo))] = keys_to_action(set(combo), self.params)
        return out

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # Pickling (libraries that ship envs to workers: SB3's SubprocVecEnv with spawn,
    # RLlib, Ray): the jitted functions are closures over compiled programs and do
    # not pickle, so the env pickles as its constructor's arguments and the episode
    # where it stands, and is rebuilt around them (gymnasium.utils.EzPickle keeps the
    # arguments only; a round trip here goes on stepping the same episode).
    def __getstate__(self) -> dict[str, Any]:
        return {"render_mode": self.render_mode, "params": self.params,
                "carry": None if self._carry is None else np.asarray(self._carry),
                "ended": self._ended, "trail": list(self._trail),
                "env": {k: self.__dict__[k] for k in _ENV_ATTRS if k in self.__dict__}}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(render_mode=state["render_mode"], params=state["params"])
        self.__dict__.update(state["env"])
        if state["carry"] is not None:
            self._carry = jnp.asarray(state["carry"])
        self._ended, self._trail = state["ended"], state["trail"]


class SimpleSimVectorEnv(VectorEnv):
    """``num_envs`` SimpleSim environments stepped together in one jitted call.

    Auto-resets in the same step (``AutoresetMode.SAME_STEP``): when a sub-env's
    episode ends, the returned observation is the first of its next episode, and
    ``info["final_obs"]`` holds the last observation of the one that ended
    (``info["final_return"]`` its return). Options are as for
    :class:`SimpleSimEnv`.
    """

    metadata = {"render_modes": RENDER_MODES, "render_fps": 15,
                "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 8, render_mode: str | None = None,
                 params: SimParams | None = None, max_episode_steps: int | None = None,
                 **options: Any):
        _check_process(type(self).__name__)
        _note_jax_start()
        if not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r}: must be an integer >= 1")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode={render_mode!r}: must be None or one of {RENDER_MODES}")
        self.params = p = make_params(params, **options)
        if max_episode_steps is not None and 0 < max_episode_steps < p.max_budget:
            # gymnasium.make_vec passes the id's spec.max_episode_steps (400) here
            from reload.sim.params import ParamError

            raise ParamError(
                f"max_episode_steps={max_episode_steps} is below max_budget={p.max_budget}: "
                "the vector env ends episodes by their budget alone; pass "
                f"max_episode_steps={p.max_budget} for longer budgets, or max_budget="
                f"{max_episode_steps} for shorter episodes")
        self.max_episode_steps = max_episode_steps
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.single_observation_space = sp.observation_space(p)
        self.single_action_space = sp.action_space(p)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space,
                                                              self.num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self._reset_fn = jax.jit(jax.vmap(lambda k: core.reset_stream(k, p)))
        # resets only the envs whose episode ended; the same bits as vmap(step_autoreset)
        self._step_fn = jax.jit(lambda k, s, a: core.step_autoreset_batch(k, s, a, p))
        self._keys = None
        self.state = None
        self._single = None

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        where = f"{type(self).__name__}.reset(seed=...)"
        if seed is None:
            seeds = [int(s) for s in np.random.SeedSequence().generate_state(self.num_envs)]
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
            first = _check_seed(seed, where)
            seeds = [first + i for i in range(self.num_envs)]
        else:
            if isinstance(seed, (str, bytes)) or not hasattr(seed, "__len__"):
                raise ValueError(f"{where}: seed={seed!r} is invalid: must be a non-negative "
                                 f"integer, a list of {self.num_envs} of them, or None")
            if len(seed) != self.num_envs:
                raise ValueError(f"{where}: a list of seeds needs {self.num_envs} "
                                 f"entries, got {len(seed)}")
            seeds = [_check_seed(s, where) for s in seed]
        if all(s < 2**32 for s in seeds):  # PRNGKey(s), exactly as single envs seeded s
            keys = jax.vmap(jax.random.PRNGKey)(jnp.asarray(seeds, dtype=jnp.uint32))
        else:
            keys = jnp.stack([seed_to_key(s) for s in seeds])
        self._keys, obs, self.state = self._reset_fn(keys)
        info = {
            "num_targets": np.asarray(self.state.num_targets),
            "budget": np.asarray(self.state.budget),
            "max_available": np.asarray(core.max_available(self.state.initial_budget,
                                                           self.params)),
        }
        return np.asarray(obs), info

    def step(self, actions):
        if self.state is None:
            raise RuntimeError("SimpleSimVectorEnv.step() called before reset()")
        a = sp.validate_actions(actions, self.params, batch=self.num_envs,
                                where=f"{type(self).__name__}.step actions")
        self._keys, obs, self.state, reward, done, info = self._step_fn(self._keys, self.state, a)
        done = np.asarray(done)
        return (np.asarray(obs), np.asarray(reward), np.zeros_like(done), done,
                _info_to_numpy(info))

    def render(self):
        """Render sub-env 0 (``rgb_array`` frames, or the ``human`` window)."""
        if self.render_mode is None or self.state is None:
            return None
        if self._single is None:
            from reload.render.renderer import SimRenderer

            self._single = SimRenderer(self.params, mode=self.render_mode,
                                       fps=self.metadata["render_fps"])
        s0 = jax.tree.map(lambda x: x[0], self.state)
        return self._single.draw(s0, info={}, reward=0.0, trail=[])

    def close_extras(self, **kwargs):
        if self._single is not None:
            self._single.close()
            self._single = None

    def __getstate__(self) -> dict[str, Any]:  # as SimpleSimEnv's
        return {"args": dict(num_envs=self.num_envs, render_mode=self.render_mode,
                             params=self.params, max_episode_steps=self.max_episode_steps),
                "keys": None if self._keys is None else np.asarray(self._keys),
                "state": None if self.state is None else jax.device_get(self.state),
                "env": {k: self.__dict__[k] for k in _ENV_ATTRS if k in self.__dict__}}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(**state["args"])
        self.__dict__.update(state["env"])
        if state["keys"] is not None:
            self._keys = jnp.asarray(state["keys"])
            self.state = jax.tree.map(jnp.asarray, state["state"])


#: what gymnasium's Env and VectorEnv keep beside a constructor's arguments (the
#: spec ``make`` sets, the seeded ``np_random``), kept across pickling
_ENV_ATTRS = ("spec", "_np_random", "_np_random_seed", "metadata")
