"""Search over a learned policy and value, with the simulator as the model (mctx).

:class:`SearchPolicy` wraps a trained set network (``ppo-set``; see
:mod:`reload.policies.networks`) and, at every step, runs Gumbel MuZero
(``mctx.gumbel_muzero_policy``, sequential halving over the root's actions) with
the network's policy as the prior and its critic as the leaf value. Because the
twist is continuous, the search chooses among a fixed set of candidate twists:
the network's own mean action and a grid of drives {0, 0.5, 1} x turns
{-1, -0.5, 0, 0.5, 1}. Their prior logits are the Gaussian policy's log-density
at each one.

**The model is the simulator**, started from the true state with one thing
hidden: the targets' facings, which no observation holds, are drawn at random
for every search (uniform in [0, 360)). The robot's pose, the targets'
positions, M, B and every target's looks so far are known to the search, as
they are to the robot. Detector noise inside the search comes from the
search's own keys. ``know_facings=True`` gives the search the true facings too
(an oracle's model, to measure what the hidden facings cost it).
``gumbel_scale`` scales the Gumbel noise at the root: Gumbel MuZero samples
its action (noise of scale 1, its default, meant for exploration in
training); with 0, the default here, it acts as deterministically as the
network's mean action does, taking the candidate of best prior logit plus
transformed value among those sequential halving kept.
``model_samples`` detector draws are taken at every expansion, and the
edge's reward and the leaf's value are their means (one draw's reward carries
the detector's noise, which the redistributed reward multiplies by the
remaining budget); the search goes on from the first draw's state.
``uses_state = True``: the search reads the state (the planner, in contrast,
acts on the observation alone).

The rewards inside the search are those the network was trained on, the
redistributed reward (:mod:`reload.envs.reward`) divided by the training
run's reward scale (the checkpoint records it), so that they add up with the
critic's values, discounted by the training discount.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import mctx

from reload.envs.reward import redistribute
from reload.policies import networks
from reload.policies.base import Policy
from reload.sim import core
from reload.sim.params import SimParams


def candidate_twists() -> jax.Array:
    """(15, 2) the fixed candidate twists (v, w); the network's mean is added first."""
    v, w = jnp.meshgrid(jnp.array([0.0, 0.5, 1.0]), jnp.array([-1.0, -0.5, 0.0, 0.5, 1.0]),
                        indexing="ij")
    return jnp.stack([v.ravel(), w.ravel()], axis=-1)


class SearchPolicy(Policy):
    """Gumbel MuZero over a trained ``ppo-set`` network, the simulator as the model."""

    uses_state = True

    def __init__(self, trained: Any, num_simulations: int = 16, name: str | None = None,
                 know_facings: bool = False, gumbel_scale: float = 0.0,
                 model_samples: int = 1):
        if trained.module is None or trained.recurrent:
            raise ValueError("SearchPolicy needs a feed-forward set network (ppo-set)")
        if "reward_std" not in trained.meta:
            raise ValueError("SearchPolicy: the checkpoint records no reward scale "
                             "(reward_std); retrain it with this version of reload")
        if not isinstance(num_simulations, int) or num_simulations < 2:
            raise ValueError(f"SearchPolicy: num_simulations={num_simulations!r} must be an "
                             "integer >= 2")
        self.trained = trained
        self.num_simulations = num_simulations
        self.know_facings = bool(know_facings)
        if not gumbel_scale >= 0.0:
            raise ValueError(f"SearchPolicy: gumbel_scale={gumbel_scale!r} must be >= 0")
        self.gumbel_scale = float(gumbel_scale)
        if not isinstance(model_samples, int) or model_samples < 1:
            raise ValueError(f"SearchPolicy: model_samples={model_samples!r} must be an "
                             "integer >= 1")
        self.model_samples = model_samples
        tag = "+oracle-search" if know_facings else "+search"
        self.name = name or f"{trained.name}{tag}{num_simulations}"
        cfg = trained.meta["config"]
        self.gamma = float(cfg["ppo"]["gamma"])
        self.redistributed = cfg.get("env", {}).get("reward", "thesis") == "redistributed"
        self.reward_std = float(trained.meta["reward_std"])

    def params_override(self, params: SimParams) -> SimParams:
        return self.trained.params_override(params)

    def _evaluate(self, state: core.SimState, params: SimParams):
        """Prior logits over the candidates, the value, and the candidates."""
        t = self.trained
        obs = core.observe(state, params)
        _, mu, log_std, value = networks.apply(t.module, t.net, networks.initial_carry(
            t.network), obs, params)
        cands = jnp.concatenate([jnp.clip(mu, -1.0, 1.0)[None], candidate_twists()], axis=0)
        z = (cands - mu) / jnp.exp(log_std)
        logits = jnp.sum(-0.5 * z**2, axis=-1)
        return logits, value, cands

    def act(self, key, obs, carry, state, params):
        k_face, k_search = jax.random.split(key)
        if not self.know_facings:  # the facings are hidden: the model draws them
            state = state._replace(target_heading=jax.random.uniform(
                k_face, state.target_heading.shape, minval=0.0, maxval=360.0))
        logits, value, cands = self._evaluate(state, params)

        def sample(rng, st, cand, action):
            _, nst, reward, done, _ = core.step(rng, st, cand[action], params)
            if self.redistributed:
                reward = redistribute(reward, core.reward_level(st, params), nst.budget)
            nlogits, nvalue, ncand = self._evaluate(nst, params)
            return nst, reward, done, nlogits, nvalue, ncand

        def recurrent_fn(_, rng, action, emb):
            # mctx batches everything; this search has a batch of one (the harness
            # vmaps over episodes)
            st, cand = jax.tree.map(lambda x: x[0], emb)
            rngs = jax.random.split(rng, self.model_samples)
            nst, reward, done, nlogits, nvalue, ncand = jax.vmap(
                sample, in_axes=(0, None, None, None))(rngs, st, cand, action[0])
            # the edge's reward and value: the mean over the model's detector draws;
            # the search goes on from the first draw's state
            first = jax.tree.map(lambda x: x[0], (nst, ncand, nlogits, done))
            out = mctx.RecurrentFnOutput(
                reward=(jnp.mean(reward) / self.reward_std)[None],
                discount=jnp.where(first[3], 0.0, self.gamma)[None],
                prior_logits=first[2][None], value=jnp.mean(nvalue)[None])
            return out, jax.tree.map(lambda x: x[None], (first[0], first[1]))

        root = mctx.RootFnOutput(prior_logits=logits[None], value=value[None],
                                 embedding=jax.tree.map(lambda x: x[None], (state, cands)))
        out = mctx.gumbel_muzero_policy((), k_search, root, recurrent_fn,
                                        num_simulations=self.num_simulations,
                                        max_num_considered_actions=cands.shape[0],
                                        gumbel_scale=self.gumbel_scale)
        return cands[out.action[0]], carry


def search_policy(checkpoint: str = "pretrained", num_simulations: int = 16) -> SearchPolicy:
    """A :class:`SearchPolicy` over a checkpoint (a path, or ``"pretrained"``)."""
    from reload.policies import get_policy

    return SearchPolicy(get_policy(checkpoint), num_simulations)
