"""Planning helpers shared by the planner and the oracle (pure JAX at act time).

* :func:`entropy_tables`: the detector's expected entropy E[H] as a function of
  the distance (and of the viewing angle), from SPEC section 3, computed once
  per :class:`SimParams` with NumPy (quadrature over the Gaussian noise, the
  false classes' split entropy by a fixed-seed Monte Carlo average).
* :func:`permutations`: every visiting order of ``max_targets`` slots, a
  constant table (120 rows for 5 targets).
* :func:`decide`: one step of the information-aware planner. It is documented
  in :mod:`reload.policies.planner`; the oracle calls it with the targets' true
  facing directions.
"""

from __future__ import annotations

import functools
import itertools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from reload.policies.base import view
from reload.sim.params import SimParams

D_STEP = 2.0  # distance resolution of the entropy table (world units)
A_STEP = 5.0  # viewing-angle resolution (degrees)
FOV_MARGIN = 0.5  # degrees added to FOV/2 when predicting what will be in view
FACING_BINS = 24  # hypotheses of a target's facing direction (15 degrees apart)


class PlanConfig(NamedTuple):
    """Tunable constants of the planner (all static)."""

    dwell_guess: float = 3.0  # close observations a visit is expected to make
    pursuit_offset: float = 16.0  # degrees: goal bearing held while approaching
    max_offset: float = 60.0  # degrees: the largest approach bearing before turning
    visit_dwell: float = 1.0  # steps spent at each target, in the visiting-order estimate
    endgame_weight: float = 0.5  # value of one step nearer a target worth revisiting
    front_weight: float = 0.0  # oracle: weight of the landing's viewing angle
    landing_weight: float = 0.0  # weight of what the landing on the goal would see
    stall_steps: int = 4  # steps without progress before views stop counting
    learn_facing: bool = True  # planner: infer the facing of a target it dwells on
    entropy_noise: float = 0.12  # std of one observation's entropy about its mean
    turn_grid: int = 41  # turn candidates in [-A, A]
    drive_grid: int = 9  # drive candidates in [0, L]


class Tables(NamedTuple):
    h_dist: np.ndarray  # (Nd,) E[H] at distance d, viewing angle uniform on [0, 180]
    h_da: np.ndarray  # (Nd, Na) E[H] at distance d and viewing angle alpha
    perms: np.ndarray  # (P, T) int32 visiting orders


def _split_entropy(num_classes: int) -> float:
    """E[-sum s_i ln s_i] for the false classes' shares s (N - 1 iid uniforms,
    normalised). A fixed-seed Monte Carlo average: no closed form we know of."""
    if num_classes <= 2:
        return 0.0
    rng = np.random.default_rng(12345)
    u = rng.uniform(size=(200_000, num_classes - 1))
    s = u / u.sum(axis=1, keepdims=True)
    return float(np.mean(-np.sum(s * np.log(s), axis=1)))


def expected_entropy_of_confidence(c: np.ndarray, params: SimParams) -> np.ndarray:
    """E[H] of one observation whose noiseless true-class confidence is ``c``.

    H = [-c ln c - (1-c) ln(1-c) + (1-c) H_split] / ln N with c the noisy,
    clipped confidence; averaged over the noise on a dense grid."""
    c = np.asarray(c, np.float64)
    hs = _split_entropy(params.num_classes)
    z = np.linspace(-6.0, 6.0, 481)
    w = np.exp(-0.5 * z**2)
    w /= w.sum()
    cn = np.clip(c[..., None] + params.noise_std * z, 0.0, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(cn > 0, -cn * np.log(np.where(cn > 0, cn, 1.0)), 0.0)
        b = np.where(cn < 1, -(1 - cn) * np.log(np.where(cn < 1, 1 - cn, 1.0)), 0.0)
    h = (a + b + (1 - cn) * hs) / math.log(params.num_classes)
    return np.sum(h * w, axis=-1)


@functools.lru_cache(maxsize=16)
def entropy_tables(params: SimParams) -> Tables:
    wsum = params.distance_weight + params.orientation_weight
    d = np.arange(0.0, params.diagonal + 2 * D_STEP, D_STEP)
    a = np.arange(0.0, 180.0 + A_STEP, A_STEP)
    dist_f = np.exp(-params.distance_falloff * d / params.diagonal)
    c = (params.distance_weight * dist_f[:, None]
         + params.orientation_weight * (1.0 - a[None, :] / 180.0)) / wsum
    h_da = expected_entropy_of_confidence(c, params)
    # alpha uniform on [0, 180]: trapezoid average over the angle grid
    wa = np.ones_like(a)
    wa[0] = wa[-1] = 0.5
    h_dist = (h_da * wa).sum(axis=1) / wa.sum()
    return Tables(h_dist.astype(np.float32), h_da.astype(np.float32),
                  permutations(params.max_targets))


@functools.lru_cache(maxsize=8)
def permutations(n: int) -> np.ndarray:
    """All visiting orders of ``n`` slots, shape (n!, n)."""
    if n > 7:
        raise ValueError(f"permutations: max_targets={n} is too many for an exact search (<= 7)")
    return np.asarray(list(itertools.permutations(range(n))), np.int32)


def lookup_dist(table: np.ndarray, d: jax.Array) -> jax.Array:
    """Linear interpolation of a (Nd,) table at distances ``d``."""
    x = jnp.clip(d / D_STEP, 0.0, table.shape[0] - 1.001)
    i = jnp.floor(x).astype(jnp.int32)
    f = x - i
    t = jnp.asarray(table)
    return t[i] * (1 - f) + t[i + 1] * f


def lookup_da(table: np.ndarray, d: jax.Array, alpha: jax.Array) -> jax.Array:
    """Bilinear interpolation of a (Nd, Na) table."""
    x = jnp.clip(d / D_STEP, 0.0, table.shape[0] - 1.001)
    y = jnp.clip(alpha / A_STEP, 0.0, table.shape[1] - 1.001)
    i, j = jnp.floor(x).astype(jnp.int32), jnp.floor(y).astype(jnp.int32)
    fx, fy = x - i, y - j
    t = jnp.asarray(table)
    return ((t[i, j] * (1 - fy) + t[i, j + 1] * fy) * (1 - fx)
            + (t[i + 1, j] * (1 - fy) + t[i + 1, j + 1] * fy) * fx)


def wrap(deg: jax.Array) -> jax.Array:
    return 180.0 - jnp.mod(180.0 - deg, 360.0)


def psi(x: jax.Array, y: jax.Array) -> jax.Array:
    """Angle (deg, counter-clockwise) of a body-frame vector from the forward axis."""
    return jnp.rad2deg(jnp.arctan2(-x, y))


class PlanCarry(NamedTuple):
    started: jax.Array  # () bool: an observation has been sensed since reset
    goal: jax.Array  # () int32, -1 = none
    visited: jax.Array  # (T,) bool: seen from close range
    count: jax.Array  # (T,) int32: observations so far
    prev_entropy: jax.Array  # (T,) Hbar at the previous step
    best_dist: jax.Array  # () closest approach to the current goal so far
    stall: jax.Array  # () int32 steps without getting closer to the goal
    dwelt: jax.Array  # () bool: the last action was chosen for what it observed
    heading: jax.Array  # () the robot's heading relative to its first one (sum of turns)
    facing_ll: jax.Array  # (T, K) log-likelihood of each facing hypothesis, per target


def init_carry(params: SimParams) -> PlanCarry:
    t = params.max_targets
    return PlanCarry(jnp.array(False), jnp.array(-1, jnp.int32), jnp.zeros((t,), bool),
                     jnp.zeros((t,), jnp.int32), jnp.ones((t,), jnp.float32),
                     jnp.array(jnp.inf, jnp.float32), jnp.zeros((), jnp.int32),
                     jnp.array(False), jnp.zeros((), jnp.float32),
                     jnp.zeros((t, FACING_BINS), jnp.float32))


def _motion(params: SimParams) -> tuple[float, float]:
    if params.action == "discrete":
        return params.discrete_move, params.discrete_turn
    return params.linear_step, params.angular_step


def close_range(params: SimParams) -> float:
    """Distance under which an observation counts as the close visit."""
    return 0.5 * params.discrete_move if params.action == "discrete" else 1.0


def steps_to_reach(d, beta, params: SimParams, cfg: PlanConfig):
    """Estimated steps to land on a target at distance ``d`` and bearing
    ``beta`` while keeping it out of view (turn and drive in one step)."""
    lin, ang = _motion(params)
    far = jnp.maximum(d - lin, 0.0)
    off = cfg.pursuit_offset * jnp.minimum(far / lin, 1.0)
    turn = jnp.maximum(jnp.abs(beta) - ang - off, 0.0) / ang
    drive = far / (lin * math.cos(math.radians(cfg.pursuit_offset)))
    return 1.0 + drive + turn


def plan_order(dx, dy, todo, budget, h_visit, params: SimParams, cfg: PlanConfig,
               first=None):
    """Best visiting order of the targets in ``todo`` (exact search over all
    permutations). Value of an order: sum over its targets of
    ``max(R - t_k, 0) * (1 - h_visit)``, t_k its arrival step. Returns
    (first target or -1, arrival steps (T,), value rate per step)."""
    tab = entropy_tables(params)
    perms = jnp.asarray(tab.perms)  # (P, T)
    lin, ang = _motion(params)
    cos_off = math.cos(math.radians(cfg.pursuit_offset))
    p = perms.shape[0]
    px = jnp.zeros((p,))
    py = jnp.zeros((p,))
    hx = jnp.zeros((p,))
    hy = jnp.ones((p,))  # current travel direction (body frame)
    t = jnp.zeros((p,))
    val = jnp.zeros((p,))
    arrive = jnp.full(perms.shape, jnp.inf)
    first_k = jnp.full((p,), -1, jnp.int32)
    gain = 1.0 - h_visit
    for i in range(perms.shape[1]):
        k = perms[:, i]
        act = todo[k]
        vx, vy = dx[k] - px, dy[k] - py
        dist = jnp.sqrt(vx**2 + vy**2)
        ux, uy = vx / jnp.maximum(dist, 1e-6), vy / jnp.maximum(dist, 1e-6)
        cosang = jnp.clip(ux * hx + uy * hy, -1.0, 1.0)
        turn_deg = jnp.rad2deg(jnp.arccos(cosang))
        legs = (1.0 + jnp.maximum(dist - lin, 0.0) / (lin * cos_off)
                + jnp.maximum(turn_deg - ang - cfg.pursuit_offset, 0.0) / ang)
        t_new = t + legs
        val = val + jnp.where(act, jnp.maximum(budget - t_new, 0.0) * gain, 0.0)
        arrive = arrive.at[:, i].set(jnp.where(act, t_new, jnp.inf))
        first_k = jnp.where((first_k < 0) & act, k, first_k)
        t = jnp.where(act, t_new + cfg.visit_dwell, t)
        px, py = jnp.where(act, dx[k], px), jnp.where(act, dy[k], py)
        hx, hy = jnp.where(act, ux, hx), jnp.where(act, uy, hy)
    if first is not None:
        val = val + jnp.where((first >= 0) & (first_k == first), 1e6, 0.0)
    best = jnp.argmax(val)
    # arrival step of each slot in the best order
    arr = jnp.full((dx.shape[0],), jnp.inf).at[perms[best]].set(arrive[best])
    reach = todo & (arr < budget)
    rate = jnp.sum(jnp.where(reach, gain, 0.0))
    return first_k[best], jnp.where(todo, arr, jnp.inf), rate


def decide(obs, carry: PlanCarry, params: SimParams, cfg: PlanConfig = PlanConfig(),
           facing=None, pose=None):
    """One decision. Returns ``(turn_deg, drive_units, discrete_index, new_carry)``.

    ``facing`` (T,) is each target's facing direction relative to the robot's
    heading (degrees, counter-clockwise), known only to the oracle; ``None``
    means unknown (the viewing angle is then averaged out). ``pose`` (the
    robot's world position (2,) and heading), also the oracle's only, lets the
    look-ahead clamp moves at the world's edge as the simulator does.
    """
    tab = entropy_tables(params)
    o = view(obs, params)
    mask = o.mask
    dist = o.distance
    bear = o.heading_error
    hbar = jnp.where(mask, o.entropy, 1.0)
    eps = params.under_robot_eps
    lin, ang = _motion(params)
    dclose = close_range(params)
    budget = o.budget.astype(jnp.float32)

    # --- book-keeping: which targets did the last step observe? --------------
    # a change of Hbar is an observation; so is being clearly inside the FOV
    # (Hbar may not change when the new entropy equals the mean, e.g. both 0)
    changed = hbar != carry.prev_entropy
    if params.num_walls:
        seen = changed
    else:
        clear = (jnp.abs(bear) <= 0.5 * params.fov - FOV_MARGIN) & (dist > 1.0)
        seen = changed | clear
    seen = seen & mask & carry.started
    count = carry.count + seen.astype(jnp.int32)
    visited = carry.visited | (seen & (dist <= dclose))
    n = count.astype(jnp.float32)

    # --- the facing directions, from the entropies seen (planner only) -------
    # the entropy of the last observation of m is (n+1) Hbar_new - n Hbar_old;
    # its expected value depends on the viewing angle, hence on m's facing
    hyp = jnp.arange(FACING_BINS, dtype=jnp.float32) * (360.0 / FACING_BINS)
    facing_ll = carry.facing_ll
    learn = facing is None and cfg.learn_facing and params.action != "discrete"
    if learn:
        n_old = carry.count.astype(jnp.float32)
        h_last = (n_old + 1.0) * hbar - n_old * carry.prev_entropy
        from_t = carry.heading + jnp.where(dist < eps, 180.0, psi(-o.dx, -o.dy))  # (T,)
        a_h = jnp.abs(wrap(from_t[:, None] - hyp[None, :]))  # (T, K)
        pred = lookup_da(tab.h_da, jnp.broadcast_to(dist[:, None], a_h.shape), a_h)
        ll = -0.5 * ((h_last[:, None] - pred) / cfg.entropy_noise) ** 2
        facing_ll = facing_ll + jnp.where(seen[:, None], ll, 0.0)
    h_close = float(tab.h_dist[0]) if facing is None else float(tab.h_da[0, 0])
    h_plan = float(tab.h_dist[0])

    # --- goal: the next target of the best visiting order --------------------
    todo = mask & ~visited
    keep = (carry.goal >= 0) & todo[jnp.maximum(carry.goal, 0)]
    first, arrive, rate = plan_order(o.dx, o.dy, todo, budget, h_plan, params, cfg,
                                     first=jnp.where(keep, carry.goal, -1))
    reachable = jnp.isfinite(arrive) & (arrive < budget)
    explore = (first >= 0) & jnp.any(reachable)
    # endgame: revisit the target whose mean entropy a close look improves most
    j_all = steps_to_reach(dist, bear, params, cfg)
    j_all = jnp.where(dist <= dclose, 0.0, j_all)
    gain_rev = (hbar - h_close) * jnp.maximum(budget - j_all, 0.0) / (n + 1.0)
    gain_rev = jnp.where(mask & visited, gain_rev, -jnp.inf)
    rev = jnp.argmax(gain_rev).astype(jnp.int32)
    rev_ok = gain_rev[rev] > 0
    goal = jnp.where(explore, first, jnp.where(rev_ok, rev, -1)).astype(jnp.int32)
    g = jnp.maximum(goal, 0)
    has_goal = goal >= 0
    rate = jnp.where(explore, rate,
                     cfg.endgame_weight * jnp.maximum(gain_rev[rev], 0.0)
                     / jnp.maximum(budget, 1.0))
    t_arr = jnp.where(jnp.isfinite(arrive), jnp.minimum(arrive, budget), budget)
    # stall guard: the one-step look-ahead can sit in a local optimum where
    # every way forward shows some target from afar; after a few steps without
    # getting closer to the goal, views stop counting against a move
    same = goal == carry.goal
    progress = (dist[g] < carry.best_dist - 0.5) | (dist[g] <= dclose)
    best_dist = jnp.where(same & ~progress, carry.best_dist, dist[g])
    stall = jnp.where(same & ~progress & explore,
                      carry.stall + jnp.where(carry.dwelt, 0, 1), 0)
    stalled = (stall >= cfg.stall_steps) & explore

    # --- candidate actions ---------------------------------------------------
    if params.action == "discrete":
        tau = jnp.array([0.0, -ang, 0.0, ang, 0.0])
        s = jnp.array([0.0, 0.0, lin, 0.0, -lin])
    else:
        tg = jnp.linspace(-ang, ang, cfg.turn_grid)
        sg = jnp.linspace(0.0, lin, cfg.drive_grid)
        tau = jnp.repeat(tg, sg.shape[0])
        s = jnp.tile(sg, tg.shape[0])
        # exact landing on the goal, when it is within one step's reach
        can_land = has_goal & (dist[g] <= lin) & (jnp.abs(bear[g]) <= ang)
        land_tau = jnp.where(can_land, bear[g], 0.0)
        land_s = jnp.where(can_land, dist[g], 0.0)
        tau = jnp.concatenate([tau, land_tau[None]])
        s = jnp.concatenate([s, land_s[None]])
    rad = jnp.deg2rad(tau)
    fx, fy = -jnp.sin(rad), jnp.cos(rad)  # new forward, in the current body frame
    rx, ry = jnp.cos(rad), jnp.sin(rad)  # new right
    px, py = s * fx, s * fy  # new position
    if pose is not None:
        pos, head = pose
        hr = jnp.deg2rad(head)
        wx = jnp.clip(pos[0] + s * jnp.cos(hr + rad), params.lo, params.hi) - pos[0]
        wy = jnp.clip(pos[1] + s * jnp.sin(hr + rad), params.lo, params.hi) - pos[1]
        px = wx * jnp.sin(hr) - wy * jnp.cos(hr)
        py = wx * jnp.cos(hr) + wy * jnp.sin(hr)
    qx = o.dx[None, :] - px[:, None]  # (C, T)
    qy = o.dy[None, :] - py[:, None]
    ndx = qx * rx[:, None] + qy * ry[:, None]
    ndy = qx * fx[:, None] + qy * fy[:, None]
    nd = jnp.sqrt(ndx**2 + ndy**2)
    under = nd < eps
    nb = jnp.where(under, 0.0, psi(ndx, ndy))
    # pessimistic and optimistic predictions of what will be in view
    inview_p = (under | (jnp.abs(nb) <= 0.5 * params.fov + FOV_MARGIN)) & mask[None, :]
    inview_o = (under | ((jnp.abs(nb) <= 0.5 * params.fov - FOV_MARGIN) & (nd > 1.0))
                ) & mask[None, :]
    if facing is None:
        hn = lookup_dist(tab.h_dist, nd)
    else:
        from_t = jnp.where(under, tau[:, None] + 180.0, psi(-qx, -qy))
        alpha = jnp.abs(wrap(from_t - facing[None, :]))
        hn = lookup_da(tab.h_da, nd, alpha)

    if learn:
        # on top of a target, the heading sets the viewing angle: use the
        # posterior over its facing to predict the look at each candidate turn
        m_on = jnp.argmin(jnp.where(mask, dist, jnp.inf))
        on = dist[m_on] < eps
        w = jax.nn.softmax(facing_ll[m_on])
        a_c = jnp.abs(wrap(carry.heading + tau[:, None] + 180.0 - hyp[None, :]))  # (C, K)
        h_c = lookup_da(tab.h_da, jnp.zeros_like(a_c), a_c) @ w  # (C,)
        col = (jnp.arange(params.max_targets) == m_on)[None, :] & on & under
        hn = jnp.where(col, h_c[:, None], hn)

    # value of what the step would observe, in (target-mean-entropy x steps)
    tk = t_arr[None, :]
    d = cfg.dwell_guess

    def look_value(h_new):
        """Value of one more look at each target whose entropy would be h_new."""
        new_mean = (n * hbar + h_new) / (n + 1.0)
        v_known = budget * (hbar - new_mean)
        without = (n * hbar + d * h_close) / (n + d)
        with_ = (n * hbar + h_new + d * h_close) / (n + 1.0 + d)
        v_future = tk * (hbar - new_mean) - (budget - tk) * (with_ - without)
        return jnp.where(visited[None, :], v_known, v_future)

    v_obs = look_value(hn)
    v_obs = jnp.where(nd <= dclose, (budget * (hbar - (n * hbar + hn) / (n + 1.0))), v_obs)
    close = nd <= dclose
    is_goal = (jnp.arange(params.max_targets) == g)[None, :] & has_goal
    v_obs = jnp.where(is_goal & close & ~visited[None, :], 0.0, v_obs)
    v_obs = jnp.where(stalled, jnp.maximum(v_obs, 0.0), v_obs)
    v_each = v_obs
    inview = jnp.where(v_obs > 0, inview_o, inview_p)
    v_obs = jnp.sum(jnp.where(inview, v_obs, 0.0), axis=1)

    # value to go: steps to the goal, times the value lost per step of delay,
    # plus what turning to the goal would sweep into view. Two ways to turn:
    # right, ending with the goal just right of the FOV, or left, ending with
    # it just left of the FOV (the goal itself never crosses the FOV).
    ndg, nbg = nd[:, g], nb[:, g]
    landed = (ndg <= dclose) & inview_o[:, g]
    landable = (ndg <= lin) & (jnp.abs(nbg) <= ang)
    off = cfg.pursuit_offset
    far = jnp.maximum(ndg - lin, 0.0)
    near = ndg <= lin
    pc = jnp.maximum(-v_each, 0.0) * (~is_goal) * mask[None, :]  # (C, T) cost of a look
    edge = 0.5 * params.fov + FOV_MARGIN
    # far: drive with the goal at a bearing u in [off, max_offset] on one side
    # (a larger u, a longer path); near: turn until the goal is within one
    # step's turn, then land
    u_hi = jnp.where(near, ang, cfg.max_offset)
    u_lo = jnp.where(near, 0.0, off)

    def side(u, x_toward, x_away):
        # u: the goal's angle on this side, in [0, 360); turning toward the goal
        # by (u - u_hi) sweeps x_toward; turning away by (u_lo - u) sweeps x_away
        turn_in = jnp.maximum(u - u_hi, 0.0)
        turn_out = jnp.maximum(u_lo - u, 0.0)
        poll = (jnp.sum(jnp.where(x_toward <= turn_in[:, None], pc, 0.0), axis=1)
                + jnp.sum(jnp.where(x_away <= turn_out[:, None], pc, 0.0), axis=1))
        turn = turn_in + turn_out
        u_f = jnp.clip(u, u_lo, u_hi)
        drive = far / (lin * jnp.cos(jnp.deg2rad(jnp.maximum(u_f, off))))
        # far: the turn happens while driving, but landing needs the goal within
        # one step's turn, which the remaining drive may not leave room for
        land_turn = jnp.maximum((u_f - ang) / ang - far / lin, 0.0)
        steps = jnp.where(near, jnp.ceil(turn / ang),
                          jnp.maximum(turn - ang, 0.0) / ang + land_turn)
        # at least one step per drive length (the estimate stays consistent near
        # the goal), plus a small tie-break towards it
        drive = jnp.maximum(drive, jnp.ceil(far / lin - 1e-3)) + 0.05 * far / lin
        return 1.0 + drive + steps, poll

    x_l = jnp.mod(nb - edge, 360.0)  # turn left by this much and k enters the FOV
    x_r = jnp.mod(-nb - edge, 360.0)
    j_r, poll_r = side(jnp.mod(-nbg, 360.0), x_r, x_l)
    j_l, poll_l = side(jnp.mod(nbg, 360.0), x_l, x_r)
    cost = jnp.where(landable, rate, jnp.minimum(j_l * rate + poll_l, j_r * rate + poll_r))
    if cfg.landing_weight:  # measured: no gain, off by default
        # the landing itself: on top of the goal, heading along the last step, the
        # robot sees what lies within the FOV beyond the goal
        gx, gy = o.dx[g] - px, o.dy[g] - py  # goal from the new position, current frame
        lk_x = o.dx[None, :] - o.dx[g]  # other targets from the goal
        lk_y = o.dy[None, :] - o.dy[g]
        rel = jnp.abs(wrap(psi(lk_x, lk_y) - psi(gx, gy)[:, None]))  # (C, T)
        lk_d = jnp.sqrt(lk_x**2 + lk_y**2)
        seen_at_land = (rel <= edge) & (lk_d > dclose) & mask[None, :] & ~is_goal
        land_cost = jnp.maximum(-look_value(lookup_dist(tab.h_dist, lk_d)), 0.0)
        land_cost = jnp.sum(jnp.where(seen_at_land, land_cost, 0.0), axis=1)
        land_cost = jnp.where(stalled | landed | visited[g], 0.0, land_cost)
        cost = cost + cfg.landing_weight * land_cost
    jg = jnp.where(landed, 0.0, jnp.where(landable, 1.0, jnp.minimum(j_l, j_r)))
    v_go = -jnp.where(landed, 0.0, cost)
    if facing is not None:
        # the landing direction decides the viewing angle of the close visit
        a_land = jnp.abs(wrap(psi(-qx[:, g], -qy[:, g]) - facing[g]))
        h_land = lookup_da(tab.h_da, jnp.zeros_like(a_land), a_land)
        h_land = jnp.where(landed | visited[g], h_close, h_land)
        v_go = v_go - cfg.front_weight * jnp.maximum(budget - jg, 0.0) * (
            h_land - h_close) * jnp.where(explore, 1.0, 0.0)
    v_go = jnp.where(has_goal, v_go, 0.0)
    score = v_obs + v_go
    if params.action != "discrete":
        score = score.at[-1].add(jnp.where(can_land, 1e-3, -jnp.inf))  # prefer exact landing
    best = jnp.argmax(score)
    dwelt = v_obs[best] > 0.0
    # hard stall (twice as long): the steps-to-goal estimate itself has a local
    # optimum (it happens with the discrete moves); drive straight at the goal
    hard = stalled & (stall >= 2 * cfg.stall_steps)
    bg, dg = bear[g], dist[g]
    d_tau = jnp.clip(bg, -ang, ang)
    d_s = jnp.where(jnp.abs(bg) <= ang, jnp.minimum(dg, lin), 0.0)
    if params.action == "discrete":
        d_idx = jnp.where(jnp.abs(bg) > 0.5 * ang, jnp.where(bg > 0, 3, 1), 2)
        tau_b, s_b = jnp.where(hard, tau[d_idx], tau[best]), jnp.where(hard, s[d_idx], s[best])
        best = jnp.where(hard, d_idx, best)
    else:
        tau_b, s_b = jnp.where(hard, d_tau, tau[best]), jnp.where(hard, d_s, s[best])
    heading = jnp.mod(carry.heading + tau_b, 360.0)
    new = PlanCarry(jnp.array(True), goal, visited, count, hbar, best_dist, stall, dwelt,
                    heading, facing_ll)
    return tau_b, s_b, best.astype(jnp.int32), new


def act(obs, carry: PlanCarry, params: SimParams, cfg: PlanConfig, facing=None, pose=None):
    """:func:`decide`, then the action in the env's format (always in range)."""
    tau, s, idx, new = decide(obs, carry, params, cfg, facing, pose)
    if params.action == "discrete":
        return idx, new
    lin, ang = _motion(params)
    v = jnp.clip(s / lin, -1.0, 1.0) if lin > 0 else jnp.zeros(())
    w = jnp.clip(tau / ang, -1.0, 1.0) if ang > 0 else jnp.zeros(())
    return jnp.stack([v, w]).astype(jnp.float32), new
