"""First-person camera frames of the whole scene, in pure JAX.

:func:`render_frame` draws what the robot's camera sees, an RGB frame of
``params.frame_size`` x ``params.frame_size`` pixels, and returns with it every
target slot's true box, visible fraction and projected centre (a detector's labels)::

    frame = render_frame(key, state, params)  # jit- and vmap-able
    frame.rgb      # (S, S, 3) float32 in [0, 1]
    frame.boxes    # (T, 4) x0, y0, x1, y1 in pixels (x to the right, y down)
    frame.visible  # (T,) the fraction of each target's projected extent that shows
    frame.center   # (T, 2) where each target's centre projects
    frame.anchor   # (T, 2) the point a detector's box must cover to be this target's
    frame.coverage # (T,) the share of the frame's pixels that show the target

The camera. A pinhole at the robot's centre, ``CAMERA_HEIGHT`` above the floor,
looking level along the robot's heading. Its horizontal field of view is
``params.fov`` (the simulator's cone: a target whose centre is at bearing error
``e`` projects to ``x = S/2 - f tan e``, ``f = (S/2) / tan(fov/2)``); pixels are
square, so the vertical field of view is the same. Depth is measured along the
heading (no fish-eye).

The scene. Everything stands on the floor and is upright, so the renderer works
per column: one ray per pixel column against the target cylinders, the walls'
rectangles and the world's edges gives that column its nearest target and its
nearest structure (a wall or an edge), each with a depth and a horizontal texture
coordinate; a pixel then needs only its row's test against their vertical extents
and a texture lookup. Nothing loops over pixels x targets.

- **Targets** are upright cylinders of radius ``params.target_radius`` and height
  ``TARGET_HEIGHT`` radii, painted with their class's icon (the primitives of
  :mod:`reload.sim.camera`, in the class's colour of ``FRAME_COLORS``): the front
  half of the surface carries the icon's body and front layer, the back half its
  body and back layer (the body mirrored, as a solid object is from behind) and the
  flanks the body and side layer narrowed by ``camera.DEPTH_RATIO`` (the camera's
  side view). As in the camera's icons, the front layer shows only to a camera in
  the target's front half-plane and the back layer only to one behind
  (:func:`texture_atlas`). They are shaded by a light from a random direction.
- **Walls** (``num_walls > 0``) are boxes ``WALL_HEIGHT`` radii tall, the world's
  edges a lower fence of ``EDGE_HEIGHT`` radii, both panelled, so their perspective
  shows. A structure is taller than any target, so a target behind one is hidden
  whole; targets are all of one height and the camera is at their mid-height, so a
  nearer target covers a farther one's column whole.
- **Floor and backdrop.** A tiled floor with a few random rugs (world-anchored),
  fogged with distance; above the fence a sky gradient over a skyline of distant
  hills fixed to the world's directions.
- **Clutter, lighting and noise** come from ``key``: the floor's tiles, colours and
  rugs, the walls' and the edges' colours and panels, the skyline, the light's
  direction, ambient level, brightness, contrast and white balance, and per-pixel
  noise. The noise is a cheap integer hash of the pixel's index and 2 words drawn
  from ``key``, because JAX's threefry costs more than the whole frame on a CPU (one
  normal per channel of a 64 x 64 frame ran at 335 frames/s, batched, on the
  project's 2-core machine); the hash is not for cryptography, only decorrelated.

Labels. ``boxes`` is the target's projected extent (the cylinder's tangent rays
left and right, its nearest point's top and bottom), clipped to the frame; zeros
where ``visible`` is 0. ``visible`` is the fraction of that extent inside the frame
times the fraction of its in-frame pixels that no wall or nearer target covers
(both counted per column): 0 outside the field of view, behind a wall, fully
hidden, and for an empty slot. It is a fact about the pixels, not the simulator's ``in_fov``
(which looks at the centre's bearing and the centre line of sight): a target whose
centre is just outside the cone can still show its edge. ``center`` is the
projection of the target's axis at mid-height (always the frame's middle row);
``(-1, -1)`` for a target whose centre is not in front of the camera.

Close targets. A target nearer than about 120 units (at the default field of view
of 30 degrees) is taller than the frame, and one nearer than about 60 overflows
it on every side; its box is its extent clipped to the frame, so it can be the
whole frame, and ``visible`` (the share of the extent in the frame) falls as it
overflows, though the target fills the picture: ``coverage``, the share of the
frame's pixels that show it, says that (1 for a target that fills the frame). A
camera **inside** a target's cylinder (the robot standing on it, which the
thesis's world allows unless ``solid_targets``) sees that target fill the frame:
every column shows it (in front of everything else: its depth is ``NEAR``), the
inside of the surface where the ray leaves the cylinder, in perspective (nearer
than two radii, so taller than the frame); its box is the frame,
``visible`` 1 (its extent is the frame), ``coverage`` 1.

The anchor. ``anchor`` is the point of the frame that stands for the target when
boxes are matched to targets (:mod:`reload.sim.association`): its projected
``center`` while its whole extent lies in the frame, and the middle of its box
(its extent clipped to the frame) where the extent overflows the frame or
surrounds the camera. A target whose box is cut by the frame's edge is then
matched by a box of the part that shows, which a detector can see, and not by
one that must reach a centre at (or beyond) the frame's edge.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from reload.sim import camera
from reload.sim.core import SimState, bits_to_uniform, target_mask
from reload.sim.params import SimParams

Array = jax.Array

#: heights in units of ``params.target_radius``: a target, the camera, a wall, the edge fence
TARGET_HEIGHT = 2.0
CAMERA_HEIGHT = 1.0  # a target's mid-height: its box is centred on the horizon
WALL_HEIGHT = 3.2
EDGE_HEIGHT = 2.4
#: nearest depth the camera sees, in world units
NEAR = 0.5
#: texels of a target's surface: around it (U) and up it (V)
TEX_U, TEX_V = 64, 32
NUM_RUGS = 3
NUM_HILLS = 3
#: one colour per class (as :data:`reload.render.icons.CLASS_COLORS`), in [0, 1]
FRAME_COLORS = np.array([
    (213, 94, 0), (230, 159, 0), (86, 180, 233), (0, 158, 115), (204, 121, 167),
    (0, 114, 178), (120, 120, 120), (110, 160, 50), (140, 90, 60), (160, 80, 200),
], dtype=np.float32) / 255.0
_WALL_COLORS = np.array([(0.55, 0.58, 0.66), (0.62, 0.55, 0.50), (0.50, 0.60, 0.55),
                         (0.60, 0.60, 0.60)], dtype=np.float32)


class Frame(NamedTuple):
    """One camera frame and its labels (T = ``params.max_targets``, S = ``params.frame_size``)."""

    rgb: Array  # (S, S, 3) float32 in [0, 1]
    boxes: Array  # (T, 4) float32 x0, y0, x1, y1 in pixels, zeros where not visible
    visible: Array  # (T,) float32 in [0, 1]
    center: Array  # (T, 2) float32 (x, y) pixels
    anchor: Array  # (T, 2) float32 (x, y) pixels: the point a box must cover (module doc)
    coverage: Array  # (T,) float32 in [0, 1]: the share of the frame's pixels showing it


# ---------------------------------------------------------------------------
# the targets' textures: the camera's icons painted on a cylinder
# ---------------------------------------------------------------------------
def _paint(img: np.ndarray, prims: np.ndarray, layer: int, iu: np.ndarray, iv: np.ndarray,
           weight: np.ndarray, tint: np.ndarray) -> np.ndarray:
    """``img`` (U, V, 3) with the primitives of one icon layer painted at icon
    coordinates (iu, iv), each with opacity ``weight`` (per U)."""
    for shape, lay, cu, cv, ru, rv, rot, grey in prims:
        if int(lay) != layer:
            continue
        dx, dy = iu - cu, iv - cv
        x = math.cos(rot) * dx + math.sin(rot) * dy
        y = -math.sin(rot) * dx + math.cos(rot) * dy
        with jax.ensure_compile_time_eval():  # a constant, also when first built under jit
            sd = np.asarray(camera.signed_distance(shape, x, y, ru, rv))
        a = weight / (1.0 + np.exp(np.clip(sd * TEX_V, -50.0, 50.0)))  # a texel of blur
        img = img * (1.0 - a[..., None]) + (grey * tint) * a[..., None]
    return img


@functools.lru_cache(maxsize=1)
def texture_atlas() -> np.ndarray:
    """(2 * NUM_ICONS * TEX_U * TEX_V, 3) float32: every class's cylinder texture as
    seen from the target's front half-plane (view 0) and from its back half-plane
    (view 1); texel (u, v) of class k in view w at row ``((w * NUM_ICONS + k) * TEX_U
    + u) * TEX_V + v``. u runs round the cylinder from its back (-180 degrees off the
    target's heading) through its front (0), v from its top down. Both views carry
    the icon's body (on the front half, and mirrored on the back half, as a solid
    object is seen from behind) and its flanks; view 0 adds the front layer round the
    front, view 1 the back layer round the back, so that, as in the camera's icons,
    the front is seen only from the front half-plane (at a grazing angle from just
    behind, a cylinder would otherwise show a strip of its front)."""
    phi = ((np.arange(TEX_U) + 0.5) / TEX_U * 2.0 - 1.0) * np.pi
    v = (np.arange(TEX_V) + 0.5) / TEX_V * 2.0 - 1.0
    ph, iv = np.meshgrid(phi, v, indexing="ij")  # (U, V)
    s, c = np.sin(ph), np.cos(ph)
    flank = np.clip(5.0 * (np.abs(s) - 0.7), 0.0, 1.0)
    side_u = c / camera.DEPTH_RATIO  # a flank shows the icon narrowed, as the camera's side view
    common = ((camera.BODY, s, 1.0 - flank), (camera.BODY, side_u, flank),
              (camera.SIDE, side_u, flank))
    views = (common[:1] + ((camera.FRONT, s, np.clip(4.0 * c, 0.0, 1.0)),) + common[1:],
             common[:1] + ((camera.BACK, -s, np.clip(-4.0 * c, 0.0, 1.0)),) + common[1:])
    out = []
    for layers in views:  # each (layer, icon u, opacity)
        for k in range(camera.NUM_ICONS):
            color = FRAME_COLORS[k % len(FRAME_COLORS)]
            img = np.broadcast_to(0.45 + 0.45 * color, ph.shape + (3,)).astype(np.float64)
            for layer, iu, weight in layers:
                img = _paint(img, camera.ICON_TABLE[k], layer, iu, iv, weight, 0.4 + 0.6 * color)
            out.append(img)
    return np.clip(np.stack(out), 0.0, 1.0).astype(np.float32).reshape(-1, 3)


# ---------------------------------------------------------------------------
# the frame's random look
# ---------------------------------------------------------------------------
_LOOK = {  # name: how many uniforms
    "light": 4,  # azimuth, ambient, brightness, contrast
    "balance": 3, "floor": 3, "tile": 2, "rugs": 5 * NUM_RUGS, "wall": 3, "edge": 3,
    "panel": 1, "sky": 6, "hills": 3 * NUM_HILLS, "noise": 1,
}
NUM_LOOK_DRAWS = sum(_LOOK.values())


def _look(key: Array) -> tuple[dict[str, Array], Array]:
    """The frame's uniforms by name, and 2 uint32 words that seed the pixel noise
    (one RNG call)."""
    bits = jax.random.bits(key, (NUM_LOOK_DRAWS + 2,), jnp.uint32)
    u = bits_to_uniform(bits[:NUM_LOOK_DRAWS])
    out, i = {}, 0
    for name, n in _LOOK.items():
        out[name] = u[i:i + n]
        i += n
    return out, bits[NUM_LOOK_DRAWS:]


# ---------------------------------------------------------------------------
# per column: rays against targets and structures
# ---------------------------------------------------------------------------
class _Camera(NamedTuple):
    size: int
    focal: float
    origin: Array  # (2,)
    fwd: Array  # (2,)
    right: Array  # (2,)
    dirs: Array  # (S, 2) each column's ray, forward component 1 (the ray's parameter is depth)


def _camera(state: SimState, params: SimParams) -> _Camera:
    s = params.frame_size
    focal = 0.5 * s / math.tan(math.radians(0.5 * params.fov))
    rad = jnp.deg2rad(state.robot_heading)
    fwd = jnp.stack([jnp.cos(rad), jnp.sin(rad)])
    right = jnp.stack([jnp.sin(rad), -jnp.cos(rad)])
    slope = (jnp.arange(s, dtype=jnp.float32) + 0.5 - 0.5 * s) / focal
    dirs = fwd[None, :] + slope[:, None] * right[None, :]
    return _Camera(s, focal, state.robot_pos, fwd, right, dirs)


def inside(state: SimState, params: SimParams) -> Array:
    """(T,) bool: the camera (the robot's centre) is inside the slot's cylinder, a
    target in use closer than ``target_radius`` (the robot standing on it)."""
    rel = state.target_pos - state.robot_pos
    return (jnp.sum(rel ** 2, axis=-1) <= params.target_radius ** 2) & target_mask(state, params)


def _target_depths(cam: _Camera, state: SimState, params: SimParams) -> tuple[Array, Array]:
    """(S, T) twice: the depth at which each column's ray enters each target's
    cylinder (inf where it misses and for an empty slot), and the depth of the
    surface point its texture comes from. A camera inside a cylinder sees it fill
    every column: its depth is ``NEAR`` (nearer than anything else) and its
    texture is the surface where the ray leaves it."""
    rel = state.target_pos - cam.origin  # (T, 2)
    r2 = params.target_radius ** 2
    b = cam.dirs @ rel.T  # (S, T)
    a = jnp.sum(cam.dirs ** 2, axis=-1, keepdims=True)  # (S, 1)
    c = jnp.sum(rel ** 2, axis=-1) - r2  # (T,) <= 0: the camera is inside
    disc = b * b - a * c
    root = jnp.sqrt(jnp.maximum(disc, 0.0))
    z = (b - root) / a
    ok = (disc >= 0.0) & (z > NEAR) & (c > 0.0) & target_mask(state, params)
    zt = jnp.where(ok, z, jnp.inf)
    within = inside(state, params)[None, :]
    return jnp.where(within, NEAR, zt), jnp.where(within, (b + root) / a, zt)


def _slab(o: Array, d: Array, lo: Array, hi: Array) -> tuple[Array, Array]:
    """Entry and exit parameters of rays ``o + t d`` through slabs lo <= x <= hi
    (broadcasting), with d never exactly 0."""
    inv = 1.0 / jnp.where(jnp.abs(d) < 1e-12, 1e-12, d)
    t1, t2 = (lo - o) * inv, (hi - o) * inv
    return jnp.minimum(t1, t2), jnp.maximum(t1, t2)


def _structures(cam: _Camera, state: SimState, params: SimParams):
    """Per column the nearest structure: (depth, height, which (-1 the edge, else the
    wall's index), whether its face is across x, the coordinate along its face)."""
    o, d = cam.origin, cam.dirs
    inv = 1.0 / jnp.where(jnp.abs(d) < 1e-12, 1e-12, d)
    bound = jnp.where(d > 0, params.world_size, 0.0)
    tx, ty = (bound[:, 0] - o[0]) * inv[:, 0], (bound[:, 1] - o[1]) * inv[:, 1]
    z, x_face = jnp.minimum(tx, ty), tx < ty
    which = jnp.full(z.shape, -1, jnp.int32)
    height = jnp.full(z.shape, EDGE_HEIGHT * params.target_radius)
    w = state.walls
    if w.shape[0]:
        nx, fx = _slab(o[0], d[:, 0:1], w[None, :, 0], w[None, :, 2])  # (S, W)
        ny, fy = _slab(o[1], d[:, 1:2], w[None, :, 1], w[None, :, 3])
        near, far = jnp.maximum(nx, ny), jnp.minimum(fx, fy)
        zw = jnp.where((near <= far) & (near > NEAR), near, jnp.inf)
        k = jnp.argmin(zw, axis=-1)
        zk = jnp.take_along_axis(zw, k[:, None], axis=-1)[:, 0]
        xk = jnp.take_along_axis(nx > ny, k[:, None], axis=-1)[:, 0]
        closer = zk < z
        z = jnp.where(closer, zk, z)
        x_face = jnp.where(closer, xk, x_face)
        which = jnp.where(closer, k.astype(jnp.int32), which)
        height = jnp.where(closer, WALL_HEIGHT * params.target_radius, height)
    hit = o[None, :] + z[:, None] * d
    along = jnp.where(x_face, hit[:, 1], hit[:, 0])
    return z, height, which, x_face, along


def target_views(state: SimState) -> Array:
    """(T,) int32: the side each target slot shows the camera, 0 where the camera is
    in the target's front half-plane (on the line included: the viewing angle
    ``alpha`` of :func:`reload.sim.core.geometry` is at most 90 degrees), 1 where it
    is behind; the texture view of :func:`texture_atlas` its pixels come from."""
    rad = jnp.deg2rad(state.target_heading)
    to_cam = state.robot_pos[None, :] - state.target_pos
    ahead = to_cam[:, 0] * jnp.cos(rad) + to_cam[:, 1] * jnp.sin(rad)
    return (ahead < 0.0).astype(jnp.int32)


def _shade(normal: Array, look: dict[str, Array]) -> Array:
    """Diffuse light on surfaces with (..., 2) unit normals: ambient plus a light
    from a random azimuth, level with the floor."""
    az = 2.0 * jnp.pi * look["light"][0]
    ambient = 0.35 + 0.3 * look["light"][1]
    lam = normal[..., 0] * jnp.cos(az) + normal[..., 1] * jnp.sin(az)
    return ambient + (1.0 - ambient) * jnp.maximum(lam, 0.0)


class _Columns(NamedTuple):
    t_top: Array  # (S,) the nearest target's top row; inf where the column shows none
    t_bot: Array
    t_texel: Array  # (S,) int32 its texture column's first atlas row
    t_shade: Array  # (S,)
    s_top: Array  # (S,) the nearest structure's top and bottom rows
    s_bot: Array
    s_depth: Array
    s_height: Array
    s_color: Array  # (S, 3)


def _columns(cam: _Camera, state: SimState, params: SimParams, zt: Array, ztex: Array,
             look: dict[str, Array]) -> _Columns:
    """What each column's ray meets first: its target (if nearer than the structure)
    and its structure, with their rows, texture and light."""
    r, half, f = params.target_radius, 0.5 * cam.size, cam.focal
    zs, height, which, x_face, along = _structures(cam, state, params)
    idx = jnp.argmin(zt, axis=-1)
    z = jnp.min(zt, axis=-1)
    shows = z < zs
    # the surface it shows (for a camera inside a target, where the ray leaves it:
    # nearer than 2 radii, so taller than the frame)
    ztx = jnp.where(shows, jnp.take_along_axis(ztex, idx[:, None], axis=-1)[:, 0], 1.0)
    hit = cam.origin[None, :] + ztx[:, None] * cam.dirs
    normal = (hit - state.target_pos[idx]) / r
    # seen from inside, the surface faces the camera the other way (for its light)
    light_n = jnp.where(inside(state, params)[idx][:, None], -normal, normal)
    phi = jnp.arctan2(normal[:, 1], normal[:, 0]) - jnp.deg2rad(state.target_heading[idx])
    ubin = jnp.floor(jnp.mod(phi + jnp.pi, 2.0 * jnp.pi) * (TEX_U / (2.0 * jnp.pi)))
    ubin = jnp.clip(ubin.astype(jnp.int32), 0, TEX_U - 1)
    view = target_views(state)[idx]
    klass = view * camera.NUM_ICONS + jnp.mod(state.target_class[idx], camera.NUM_ICONS)
    t_top = jnp.where(shows, half - f * (TARGET_HEIGHT - CAMERA_HEIGHT) * r / ztx, jnp.inf)
    t_bot = jnp.where(shows, half + f * CAMERA_HEIGHT * r / ztx, jnp.inf)

    axis_n = -jnp.sign(jnp.where(x_face, cam.dirs[:, 0], cam.dirs[:, 1]))
    s_normal = jnp.stack([jnp.where(x_face, axis_n, 0.0), jnp.where(x_face, 0.0, axis_n)], -1)
    wall_rgb = jnp.asarray(_WALL_COLORS)[jnp.mod(which, len(_WALL_COLORS))]
    wall_rgb = wall_rgb * (0.75 + 0.5 * look["wall"][None, :])
    edge_rgb = 0.4 + 0.4 * look["edge"]
    color = jnp.where((which < 0)[:, None], edge_rgb[None, :], wall_rgb)
    period = (0.6 + 2.0 * look["panel"][0]) * r
    seam = jnp.mod(along, period) < 0.08 * period
    color = color * (_shade(s_normal, look) * jnp.where(seam, 0.7, 1.0))[:, None]
    return _Columns(t_top, t_bot, (klass * TEX_U + ubin) * TEX_V, _shade(light_n, look),
                    half - f * (height - CAMERA_HEIGHT * r) / zs, half + f * CAMERA_HEIGHT * r / zs,
                    zs, height, color)


# ---------------------------------------------------------------------------
# per pixel
# ---------------------------------------------------------------------------
# A pixel is drawn in two passes, so that XLA's CPU loops stay vectorised: the first
# gives each pixel (S, S) a kind, a weight and two packed words (its texel, its
# noise), the second colours the three channels from them with selects only. A
# texture gather inside the colour loop, or per-pixel work done once per channel,
# made the whole frame loop scalar and several times slower (measured).
SKY, HILL, TILE, TILE_ODD, RUG = 0, 1, 2, 3, 4  # materials of the floor and backdrop
STRUCTURE, TARGET = RUG + NUM_RUGS, RUG + NUM_RUGS + 1


def _palette(look: dict[str, Array]) -> tuple[Array, Array]:
    """Two (STRUCTURE, 3) colour tables: a material's colour is ``a * (1 - w) + b * w``
    with the pixel's weight ``w`` (the sky's height, the floor's fog)."""
    top = 0.35 + 0.5 * look["sky"][0:3]
    horizon = 0.55 + 0.4 * look["sky"][3:6]
    floor = 0.3 + 0.4 * look["floor"]
    rugs = look["rugs"].reshape(NUM_RUGS, 5)
    rug = 0.15 + 0.7 * jnp.stack([rugs[:, 3], rugs[:, 4], 1.0 - rugs[:, 3]], axis=-1)
    a = jnp.concatenate([jnp.stack([top, 0.6 * horizon, floor,
                                    floor * (0.7 + 0.2 * look["tile"][1])]), rug])
    b = jnp.concatenate([jnp.stack([horizon, 0.6 * horizon]),
                         jnp.broadcast_to(horizon, (2 + NUM_RUGS, 3))])
    return a, b


def _sky(cam: _Camera, rows: Array, look: dict[str, Array]) -> tuple[Array, Array]:
    """(material, weight), each (len(rows), S), above the horizon: the sky's gradient
    over a skyline of hills fixed to the world's directions (it turns with the robot)."""
    half = 0.5 * cam.size
    theta = jnp.arctan2(cam.dirs[:, 1], cam.dirs[:, 0])  # (S,)
    hills = look["hills"].reshape(NUM_HILLS, 3)
    freq = jnp.floor(1.0 + 6.0 * hills[:, 0])
    elev = jnp.sum(0.02 * hills[:, 1:2] * (1.0 + jnp.sin(freq[:, None] * theta[None, :]
                                                     + 2.0 * jnp.pi * hills[:, 2:3])), axis=0)
    # materialised: else XLA fuses the sines into the per-pixel loop, once per pixel
    hill_row = jax.lax.optimization_barrier(half - cam.focal * elev)
    hill = rows[:, None] > hill_row[None, :]
    weight = jnp.broadcast_to((rows / half)[:, None], hill.shape)
    return jnp.where(hill, HILL, SKY), weight


def _floor(cam: _Camera, rows: Array, params: SimParams,
           look: dict[str, Array]) -> tuple[Array, Array]:
    """(material, weight), each (len(rows), S), below the horizon: tiles and rugs
    (anchored to the world), the weight the fog of distance."""
    depth = cam.focal * CAMERA_HEIGHT * params.target_radius / (rows - 0.5 * cam.size)  # (R,)
    px = cam.origin[0] + depth[:, None] * cam.dirs[None, :, 0]  # (R, S)
    py = cam.origin[1] + depth[:, None] * cam.dirs[None, :, 1]
    tile = (1.2 + 3.0 * look["tile"][0]) * params.target_radius
    cell = jnp.floor(px * (1.0 / tile)) + jnp.floor(py * (1.0 / tile))
    mat = jnp.where(cell - 2.0 * jnp.floor(0.5 * cell) > 0.5, TILE_ODD, TILE)
    rugs = look["rugs"].reshape(NUM_RUGS, 5)
    for j in range(NUM_RUGS):
        cx, cy = rugs[j, 0] * params.world_size, rugs[j, 1] * params.world_size
        rad = (0.8 + 2.5 * rugs[j, 2]) * params.target_radius
        mat = jnp.where((px - cx) ** 2 + (py - cy) ** 2 < rad * rad, RUG + j, mat)
    fog = jnp.clip(depth / (2.0 * params.diagonal), 0.0, 0.5)
    return mat, jnp.broadcast_to(fog[:, None], mat.shape)


def _hash(x: Array) -> Array:
    """A 32-bit integer hash (the "lowbias32" xor-shift-multiply mix), for noise."""
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x846CA68B)
    return x ^ (x >> 16)


@functools.lru_cache(maxsize=1)
def _packed_atlas() -> np.ndarray:
    """:func:`texture_atlas` as one uint32 per texel (8 bits per channel), so that a
    pixel's texel is one gathered word."""
    q = np.round(texture_atlas() * 255.0).astype(np.uint32)
    return q[:, 0] | (q[:, 1] << 8) | (q[:, 2] << 16)


def _pass1(cam: _Camera, cols: _Columns, params: SimParams, look: dict[str, Array],
           seed: Array) -> tuple[Array, Array, Array, Array]:
    """Each pixel's (kind, weight, texel word, noise word), each (S, S)."""
    s, r = cam.size, params.target_radius
    n_sky = (s + 1) // 2  # rows whose centre is at or above the horizon
    rows = jnp.arange(s, dtype=jnp.float32) + 0.5
    sky, floor = _sky(cam, rows[:n_sky], look), _floor(cam, rows[n_sky:], params, look)
    kind = jnp.concatenate([sky[0], floor[0]]).astype(jnp.int32)
    weight = jnp.concatenate([sky[1], floor[1]])
    y = rows[:, None]  # (S, 1) against (S,) columns
    in_s = (y >= cols.s_top[None, :]) & (y < cols.s_bot[None, :])
    h = CAMERA_HEIGHT * r + (0.5 * s - y) * (cols.s_depth / cam.focal)[None, :]
    trim = jnp.where(h < 0.15 * r, 0.6, jnp.where(h > cols.s_height[None, :] - 0.12 * r, 1.2, 1.0))
    in_t = (y >= cols.t_top[None, :]) & (y < cols.t_bot[None, :])
    kind = jnp.where(in_t, TARGET, jnp.where(in_s, STRUCTURE, kind))
    weight = jnp.where(in_t, cols.t_shade[None, :], jnp.where(in_s, trim, weight))
    shown = jnp.isfinite(cols.t_top)
    top = jnp.where(shown, cols.t_top, 0.0)
    scale = TEX_V / jnp.where(shown, cols.t_bot - cols.t_top, 1.0)
    v = jnp.clip(((y - top[None, :]) * scale[None, :]).astype(jnp.int32), 0, TEX_V - 1)
    # the gather gets its own loop: inside the pixel loop it kept that loop scalar
    index = jax.lax.optimization_barrier(cols.t_texel[None, :] + v)
    texel = jnp.take(jnp.asarray(_packed_atlas()), index, mode="clip")
    noise = _hash(jnp.arange(s * s, dtype=jnp.uint32).reshape(s, s) + seed[0]) ^ seed[1]
    return jax.lax.optimization_barrier((kind, weight, texel, noise))


def _compose(cam: _Camera, cols: _Columns, params: SimParams, look: dict[str, Array],
             seed: Array) -> Array:
    """The (S, S, 3) frame: targets over structures over the floor and backdrop
    (:func:`_pass1`), coloured; then the light's level, white balance, contrast and
    per-pixel noise (uniform, one hashed byte per channel). (Colouring channel-first,
    (3, S, S), and transposing was x1.7 slower, measured.)"""
    kind, weight, texel, noise = _pass1(cam, cols, params, look, seed)
    k, w = kind[..., None], weight[..., None]
    pa, pb = _palette(look)
    a, b = pa[SKY], pb[SKY]
    for m in range(HILL, STRUCTURE):
        a = jnp.where(k == m, pa[m], a)
        b = jnp.where(k == m, pb[m], b)
    shifts = jnp.array([0, 8, 16], jnp.uint32)
    tex = ((texel[..., None] >> shifts) & 255).astype(jnp.float32) * (1.0 / 255.0)
    rgb = jnp.where(k == TARGET, tex * w,
                    jnp.where(k == STRUCTURE, cols.s_color[None, :, :] * w, a + (b - a) * w))
    light = look["light"]
    gain = (0.8 + 0.4 * light[2]) * (0.9 + 0.2 * look["balance"])
    contrast = 0.8 + 0.4 * light[3]
    amp = (0.03 + 0.09 * look["noise"][0]) / 255.0
    grain = ((noise[..., None] >> shifts) & 255).astype(jnp.float32) * amp - 127.5 * amp
    return jnp.clip((rgb * gain - 0.5) * contrast + 0.5 + grain, 0.0, 1.0)


# ---------------------------------------------------------------------------
# labels
# ---------------------------------------------------------------------------
def _labels(cam: _Camera, state: SimState, params: SimParams, zt: Array, zs: Array):
    """(boxes (T, 4), visible (T,), center (T, 2), anchor (T, 2), coverage (T,)) of
    every target slot (module doc)."""
    s, f, r = cam.size, cam.focal, params.target_radius
    half = 0.5 * s
    rel = state.target_pos - cam.origin
    xr, z = rel @ cam.right, rel @ cam.fwd
    dist = jnp.sqrt(xr * xr + z * z)
    beta = jnp.arctan2(xr, z)
    gamma = jnp.arcsin(jnp.clip(r / jnp.maximum(dist, 1e-6), 0.0, 1.0))
    lim = jnp.deg2rad(89.0)
    x0 = half + f * jnp.tan(jnp.clip(beta - gamma, -lim, lim))
    x1 = half + f * jnp.tan(jnp.clip(beta + gamma, -lim, lim))
    zn = jnp.maximum(z - r, NEAR)
    y0 = half - f * (TARGET_HEIGHT - CAMERA_HEIGHT) * r / zn
    y1 = half + f * CAMERA_HEIGHT * r / zn
    full = jnp.stack([x0, y0, x1, y1], axis=-1)
    within = inside(state, params)  # it surrounds the camera: its extent is the frame
    box = jnp.where(within[:, None], jnp.array([0.0, 0.0, s, s]), jnp.clip(full, 0.0, float(s)))
    area = lambda b: (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])  # noqa: E731
    in_frame = jnp.where(within, 1.0, area(box) / jnp.maximum(area(full), 1e-6))
    # per column: each target's own rows, and those of them that show
    top = jnp.clip(half - f * (TARGET_HEIGHT - CAMERA_HEIGHT) * r / zt, 0.0, float(s))
    bot = jnp.clip(half + f * CAMERA_HEIGHT * r / zt, 0.0, float(s))
    own = jnp.where(jnp.isfinite(zt), bot - top, 0.0)  # (S, T)
    nearest = (zt <= jnp.min(zt, axis=-1, keepdims=True)) & (zt < zs[:, None])
    total = jnp.sum(own, axis=0)
    shown = jnp.sum(jnp.where(nearest, own, 0.0), axis=0)
    visible = jnp.where(total > 0, in_frame * shown / jnp.maximum(total, 1e-6), 0.0)
    visible = jnp.where(target_mask(state, params), jnp.clip(visible, 0.0, 1.0), 0.0)
    boxes = jnp.where((visible > 0)[:, None], box, 0.0)
    coverage = jnp.where(target_mask(state, params), shown / float(s * s), 0.0)
    front = z > NEAR
    zc = jnp.maximum(z, NEAR)
    cx = jnp.where(front, jnp.clip(half + f * xr / zc, -1e4, 1e4), -1.0)
    cy = jnp.where(front, half + f * (CAMERA_HEIGHT - 0.5 * TARGET_HEIGHT) * r / zc, -1.0)
    center = jnp.stack([cx, cy], axis=-1)
    # the anchor: the projected centre while the whole extent is in the frame; the
    # middle of the part in the frame where it overflows the frame (module doc)
    mid = 0.5 * (boxes[:, :2] + boxes[:, 2:])
    anchor = jnp.where(((visible > 0) & ((in_frame < 1.0 - 1e-4) | within))[:, None], mid, center)
    return boxes, visible, center, anchor, jnp.clip(coverage, 0.0, 1.0)


def render_frame(key: Array, state: SimState, params: SimParams) -> Frame:
    """The robot's camera frame of ``state`` and its labels (module doc); clutter,
    light and noise drawn from ``key``. Pure: ``jit``- and ``vmap``-able (over
    ``key`` and ``state``; ``params`` is static)."""
    cam = _camera(state, params)
    look, seed = _look(key)
    zt, ztex = _target_depths(cam, state, params)
    # per column, then per pixel: the barrier keeps XLA from recomputing the columns'
    # arithmetic inside the per-pixel loops
    cols = jax.lax.optimization_barrier(_columns(cam, state, params, zt, ztex, look))
    rgb = _compose(cam, cols, params, look, seed)
    labels = _labels(cam, state, params, zt, cols.s_depth)
    return Frame(rgb.astype(jnp.float32), *(x.astype(jnp.float32) for x in labels))
