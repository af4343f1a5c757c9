"""Search over a learned policy and value, with the simulator as the model.

Two searches, both with the true state as the root and the targets' facings,
which no observation holds, drawn by the search:

* :class:`SearchPolicy`: Gumbel MuZero (mctx) over single twists, a step or two
  deep. It does not beat its own network (docs/training.md).
* :class:`OptionSearchPolicy`: a search over whole behaviours, the learned
  network and the planner, each simulated to the episode's end under the same
  draws. It beats both.

The first, in detail.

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

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import mctx

from reload.envs.reward import REWARDS, reward_part
from reload.policies import networks
from reload.policies.base import Policy
from reload.policies.planner import PlannerPolicy
from reload.policies.planner.belief import PlanCarry, init_carry
from reload.policies.planner.decide import act as plan_act
from reload.sim import core
from reload.sim.actions import action_format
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
        # the reward the network was trained on (its value's units)
        self.reward = reward_part(cfg.get("env", {}).get("reward", "thesis"))
        self.reward_std = float(trained.meta["reward_std"])

    def cache_key(self):
        # this object: the harness's cache holds the compiled rollout, which holds
        # the policy, so no other live object can have its id
        return (type(self), id(self))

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
            reward = self.reward.step_reward(reward, st, nst.budget, params)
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


# ---------------------------------------------------------------------------
# search over options: the network or the planner, simulated to the end
# ---------------------------------------------------------------------------
NETWORK, PLANNER = 0, 1


class OptionCarry(NamedTuple):
    """:class:`OptionSearchPolicy`'s memory."""

    plan: PlanCarry  # the planner's memory, kept up to date whichever option acts
    time: jax.Array  # () int32 steps taken
    option: jax.Array  # () int32 the option followed: NETWORK or PLANNER


class OptionSearchPolicy(Policy):
    """At the first step (and every ``interval`` steps, if one is given), simulate
    each option (the trained network's mean action, or the planner) from the true
    state ``samples`` times to the episode's end, and follow the option of higher
    mean simulated return until the next decision.

    **The model** is the simulator. The facings, which no observation holds, are
    drawn from the planner's facing posterior (:func:`reload.policies.planner.belief.update_memory`:
    a bin of its 24 hypotheses by its weight, then uniformly within the bin), so
    the search knows of them what the looks so far say and no more. The robot's
    pose, the targets' positions, M, B and the looks so far are the true ones, as
    in :class:`SearchPolicy`. Both options are simulated under the same draws
    (common random numbers: the same facings and the same detector noise for
    sample ``s``), so the comparison is of the options, not of the draws. The
    return compared is the thesis's own (``horizon=None``); with a ``horizon`` the
    simulation stops after that many steps and adds the network's critic, in the
    units it was trained in (the redistributed reward over the reward scale,
    discounted by the training discount).

    **The planner's memory** (:class:`reload.policies.planner.belief.PlanCarry`) is updated
    from every observation whichever option acts. When the network acts, the
    planner's integrated heading follows the network's turn and its goal
    bookkeeping restarts (as it does while the planner explores), so the planner
    can take over at any decision.

    **Not mctx.** The comparison needs both options simulated under the same
    draws; mctx's ``recurrent_fn`` is handed a fresh key for every simulation, so
    two root actions never share draws, and with two actions and one simulation
    each, Gumbel MuZero (``gumbel_scale=0``) reduces to the argmax of their values
    taken here.

    **Batched.** Every episode of a harness batch starts at step 0, so their
    decisions fall on the same steps. Under ``vmap`` a ``lax.cond`` on a batched
    predicate runs both branches, the simulations at every step; a custom batching
    rule runs them once for the whole batch, at the steps where any episode
    decides, with all episodes' samples in one ``vmap``.

    Needs a ``ppo-set`` network (it reads ``relative+counts``), the continuous
    twist, known targets and no walls (the planner with walls reads the map
    observation, which the network does not).
    """

    uses_state = True

    def __init__(self, trained: Any, samples: int = 8, interval: int | None = None,
                 horizon: int | None = None, name: str | None = None):
        if trained.module is None or trained.recurrent:
            raise ValueError("OptionSearchPolicy needs a feed-forward set network (ppo-set)")
        if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
            raise ValueError(f"OptionSearchPolicy: samples={samples!r} must be an integer >= 1")
        for label, v, none in (("interval", interval, "once, at the first step"),
                               ("horizon", horizon, "to the episode's end")):
            if v is not None and (not isinstance(v, int) or isinstance(v, bool) or v < 1):
                raise ValueError(f"OptionSearchPolicy: {label}={v!r} must be None ({none}) "
                                 "or an integer >= 1")
        if horizon is not None:
            if "reward_std" not in trained.meta:
                raise ValueError("OptionSearchPolicy: a horizon needs the checkpoint's "
                                 "reward scale (reward_std), which it does not record")
        self.trained = trained
        self.planner = PlannerPolicy()
        self.samples, self.interval, self.horizon = samples, interval, horizon
        # measured on 2 cores, 8 samples: 0.51 and 0.44 s per episode in batches of 64
        # and 128 episodes; a batch of 200 had not ended after 20 min
        self.max_batch = max(1, 1024 // samples)
        cfg = trained.meta["config"]
        self.gamma = float(cfg["ppo"]["gamma"])
        self.reward_std = float(trained.meta.get("reward_std", 1.0))
        tail = ("" if interval is None else f"-i{interval}") + (
            "" if horizon is None else f"-h{horizon}")
        self.name = name or f"{trained.name}+planner-search{samples}{tail}"

    def cache_key(self):
        # this object: the harness's cache holds the compiled rollout, which holds
        # the policy, so no other live object can have its id
        return (type(self), id(self))

    def params_override(self, params: SimParams) -> SimParams:
        params = self.trained.params_override(params)
        where = f"OptionSearchPolicy {self.name!r}"
        if params.num_walls:
            raise ValueError(f"{where}: needs a world without walls (num_walls="
                             f"{params.num_walls}); the planner with walls reads the map "
                             "observation, which the network does not")
        if not params.known_targets:
            raise ValueError(f"{where}: needs known_targets=True")
        if action_format(params).discrete:
            raise ValueError(f"{where}: needs the continuous twist, not action="
                             f"{params.action!r}")
        return params

    def init(self, params: SimParams) -> OptionCarry:
        return OptionCarry(init_carry(params), jnp.zeros((), jnp.int32),
                           jnp.array(NETWORK, jnp.int32))

    def _network(self, obs, params):
        t = self.trained
        _, mu, _, value = networks.apply(t.module, t.net, networks.initial_carry(t.network),
                                         obs, params)
        return jnp.clip(mu, -1.0, 1.0), value

    def sample_facings(self, key, state: core.SimState, plan: PlanCarry, facing_ll):
        """(samples, T) world facings drawn from the planner's posterior ``facing_ll``
        (T, K), whose hypotheses are in the frame of the planner's integrated
        heading ``plan.heading``."""
        k_bin, k_in = jax.random.split(key)
        nb = facing_ll.shape[-1]
        width = 360.0 / nb
        idx = jax.random.categorical(k_bin, facing_ll, shape=(self.samples,) + facing_ll.shape[:1])
        face = (idx.astype(jnp.float32)
                + jax.random.uniform(k_in, idx.shape, minval=-0.5, maxval=0.5)) * width
        return jnp.mod(face - plan.heading + state.robot_heading, 360.0)

    def simulate(self, option: int, key, obs, state: core.SimState, plan: PlanCarry,
                 params: SimParams):
        """One simulated future of ``option`` from ``state`` (whose facings the caller
        drew): the thesis return to the episode's end, or with a horizon the
        discounted redistributed return over ``horizon`` steps plus the critic."""
        horizon = self.horizon or params.max_budget

        def go(c):
            h, _, _, st, _, _ = c
            return (h < horizon) & (st.budget > 0)

        def step(c):
            h, o, pc, st, ret, disc = c
            if option == NETWORK:
                a, _ = self._network(o, params)
            else:
                a, pc = plan_act(o, pc, params, self.planner.config)
            no, nst, r, _, _ = core.step(jax.random.fold_in(key, h), st, a, params)
            if self.horizon is not None:
                pay = REWARDS["redistributed"].step_reward
                r = pay(r, st, nst.budget, params) / self.reward_std
            return h + 1, no, pc, nst, ret + disc * r, disc * self.gamma

        init = (jnp.zeros((), jnp.int32), obs, plan, state, jnp.zeros(()), jnp.ones(()))
        _, o, _, st, ret, disc = jax.lax.while_loop(go, step, init)
        if self.horizon is not None:
            ret = ret + jnp.where(st.budget > 0, disc * self._network(o, params)[1], 0.0)
        return ret

    def option_values(self, key, obs, state: core.SimState, plan: PlanCarry, facing_ll,
                      params: SimParams):
        """(2, samples) the simulated returns of the network and the planner, sample
        ``s`` of both under the same facings and detector draws."""
        one = jax.tree.map(lambda x: x[None], (key, obs, state, plan, facing_ll))
        return self._lane_values(*one, params)[0]

    def _lane_values(self, key, obs, state, plan, facing_ll, params: SimParams):
        """:meth:`option_values` of a batch of lanes (leading axis L): (L, 2, samples),
        every lane's samples in one ``vmap`` (a vmap of a vmap would batch the
        planner's own custom batching rule twice)."""
        lanes, s = key.shape[0], self.samples
        k_face, k_sim = jnp.moveaxis(jax.vmap(jax.random.split)(key), 1, 0)
        faces = jax.vmap(self.sample_facings)(k_face, state, plan, facing_ll)
        keys = jax.vmap(lambda k: jax.random.split(k, s))(k_sim)
        flat = lambda x: x.reshape((lanes * s,) + x.shape[2:])  # noqa: E731
        rep = lambda x: jnp.repeat(x, s, axis=0)  # noqa: E731
        st = jax.tree.map(rep, state)._replace(target_heading=flat(faces))
        o, pc, ks = rep(obs), jax.tree.map(rep, plan), flat(keys)
        return jnp.stack([jax.vmap(
            lambda k, o_, st_, pc_, opt=opt: self.simulate(opt, k, o_, st_, pc_, params))(
                ks, o, st, pc).reshape(lanes, s) for opt in (NETWORK, PLANNER)], axis=1)

    def _choose_fn(self, params: SimParams):
        """``choose(decide, key, obs, state, plan, facing_ll, option) -> option``: the
        option of higher mean value where ``decide``, else ``option``; batched, the
        simulations run once for the batch, and only at steps where any lane decides."""

        def best(values):
            return jnp.argmax(jnp.mean(values, axis=-1), axis=-1).astype(jnp.int32)

        @jax.custom_batching.custom_vmap
        def choose(decide, key, obs, state, plan, facing_ll, option):
            return jax.lax.cond(decide, lambda: best(self.option_values(
                key, obs, state, plan, facing_ll, params)), lambda: option)

        @choose.def_vmap
        def _batched(axis_size, in_batched, decide, *args):
            decide, *args = jax.tree.map(
                lambda x, b: x if b else jnp.broadcast_to(x, (axis_size,) + jnp.shape(x)),
                [decide, *args], list(in_batched))
            *lane_args, option = args

            def run():
                return jnp.where(decide, best(self._lane_values(*lane_args, params)), option)

            return jax.lax.cond(jnp.any(decide), run, lambda: option), True

        return choose

    def act(self, key, obs, carry: OptionCarry, state, params):
        plan_action, plan = plan_act(obs, carry.plan, params, self.planner.config)
        net_action, _ = self._network(obs, params)
        # an ended episode (no budget) never decides: the harness keeps its memory, so
        # its step count stays where it ended, maybe on a multiple of the interval
        decide = (carry.time == 0 if self.interval is None
                  else carry.time % self.interval == 0) & (state.budget > 0)
        option = self._choose_fn(params)(decide, key, obs, state, carry.plan, plan.facing_ll,
                                         carry.option)
        planner_acts = option == PLANNER
        action = jnp.where(planner_acts, plan_action, net_action)
        turn = action_format(params).to_twist(net_action, params)[1]
        followed = plan._replace(heading=jnp.mod(carry.plan.heading + turn, 360.0),
                                 goal=jnp.array(-1, jnp.int32),
                                 best_cost=jnp.array(jnp.inf, jnp.float32),
                                 stall=jnp.zeros((), jnp.int32))
        plan = jax.tree.map(lambda a, b: jnp.where(planner_acts, a, b), plan, followed)
        return action, OptionCarry(plan, carry.time + 1, option)


def option_search_policy(checkpoint: str = "pretrained", samples: int = 8,
                         interval: int | None = None, horizon: int | None = None
                         ) -> OptionSearchPolicy:
    """An :class:`OptionSearchPolicy` over a checkpoint (a path, or ``"pretrained"``)."""
    from reload.policies import get_policy

    return OptionSearchPolicy(get_policy(checkpoint), samples, interval, horizon)
