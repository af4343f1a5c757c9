"""A Gymnasium wrapper that shows a map observation as an image.

A SimpleSim env with ``observation="map"`` or ``"map+counts"``
(:mod:`reload.sim.map_obs`) returns one flat vector: the vector observation,
then the HWC image. Libraries that want images (stable-baselines3's
``CnnPolicy``, image augmentation, plotting) want the image alone, as an
``(H, W, C)`` array::

    env = MapImage(gymnasium.make("reload/SimpleSim-v0", observation="map"))
    env.observation_space   # Box(0, 255, (32, 32, 4), uint8)

``dtype=np.float32`` keeps the values in [0, 1] instead of 0..255. With
``vector=True`` the observation is a ``Dict`` of ``"image"`` and ``"vector"``
(the format's vector part: budget, M, offsets, entropies...), for policies that
read both (SB3's ``MultiInputPolicy``). The wrapper works for the single env; a
VectorEnv's batches are cut the same way by :meth:`MapImage.split`.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from reload.sim.map_obs import is_map
from reload.sim.observations import observation_format

__all__ = ["MapImage"]


class MapImage(gym.ObservationWrapper):
    """The image part of a map observation, HWC, ``uint8`` (0..255) or ``float32``
    ([0, 1]); optionally with the vector part in a ``Dict``."""

    def __init__(self, env: gym.Env, dtype=np.uint8, vector: bool = False):
        super().__init__(env)
        params = getattr(env.unwrapped, "params", None)
        fmt = observation_format(params) if params is not None else None
        if fmt is None or not is_map(fmt):
            got = getattr(params, "observation", None)
            raise ValueError(f"MapImage wraps a SimpleSim env with a map observation ('map' or "
                             f"'map+counts'); this env's observation is {got!r}")
        dtype = np.dtype(dtype)
        if dtype not in (np.dtype(np.uint8), np.dtype(np.float32)):
            raise ValueError(f"MapImage: dtype must be uint8 or float32, got {dtype}")
        self.params, self.format, self.dtype, self.vector = params, fmt, dtype, vector
        shape = fmt.image_shape(params)
        high = 255 if dtype == np.uint8 else 1.0
        image = spaces.Box(0, high, shape, dtype)
        if vector:
            low, hi = fmt.bounds(params)
            n = fmt.vector_size(params)
            self.observation_space = spaces.Dict(
                {"image": image, "vector": spaces.Box(low[:n], hi[:n], dtype=np.float32)})
        else:
            self.observation_space = image

    def split(self, obs: np.ndarray):
        """Observation(s) ``(..., size)`` -> the image ``(..., H, W, C)`` in this
        wrapper's dtype (and, with ``vector=True``, the dict with the vector part)."""
        obs = np.asarray(obs, np.float32)
        img = self.format.image(obs, self.params)
        if self.dtype == np.uint8:
            img = np.round(np.clip(img, 0.0, 1.0) * 255.0).astype(np.uint8)
        if not self.vector:
            return img
        return {"image": img, "vector": obs[..., : self.format.vector_size(self.params)]}

    def observation(self, observation):
        return self.split(observation)
