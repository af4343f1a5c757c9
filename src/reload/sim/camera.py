"""The robot's camera: what it sees of one target, rendered in pure JAX.

:func:`render` draws the small grey image (``IMAGE_SIZE`` x ``IMAGE_SIZE``,
values in [0, 1]) that the robot's camera would show of one target, centred on
it, from the target's class, its distance and its viewing angle, and from
``DRAWS_PER_IMAGE`` uniforms in (0, 1). It is a pure function of those inputs,
so it runs under ``jit`` and ``vmap``, and the same uniforms give the same
image (the step's uniforms make it seeded, like the formula detector's noise).

What the image holds:

- **The class icon.** Every class of the default list (apple, carrot, cat,
  dog, person, chair, tv-monitor, potted-plant, book, coffee-mug) is a fixed
  list of primitives (ellipses, boxes, triangles), each with a grey level,
  drawn by the code below; no image files are involved. With a class list of
  another length, class ``n`` gets icon ``n % 10``.
- **Apparent size falls with distance.** The icon's half-height is
  ``FOCAL * target_radius / distance`` pixels, at most ``MAX_HALF_SIZE``
  (pinhole camera; closer than about 75 units the icon fills the image).
- **The viewing angle sets the appearance.** ``alpha`` = 0 is the front, 90 a
  side and 180 the back (semantics §3). Each primitive belongs to one layer:
  the body (seen from everywhere), the front face (opacity ``max(0, cos
  alpha)``), the back face (``max(0, -cos alpha)``) or the sides (``sin
  alpha``). The icon is squeezed horizontally to ``sqrt(cos² alpha + k²
  sin² alpha)`` of its width (k = ``DEPTH_RATIO``), as a flat object turned
  about its vertical axis, so a side view is narrow and loses the face's
  details; the back shows other details, or none.
- **Clutter and noise.** A background with a random level and vertical
  gradient, ``NUM_BLOBS`` random blobs behind the target, a random shift of a
  few pixels, random brightness and contrast, and Gaussian pixel noise
  (std ``PIXEL_NOISE``).

The renderer is written with ``jax.numpy`` rather than a raster library
because it must be traced into the simulator's step (``jit``/``vmap``), batched
over targets and episodes; pygame's icons (:mod:`reload.render.icons`) cannot
run there.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

Array = jax.Array

IMAGE_SIZE = 32
#: pixels of icon half-height per unit of target_radius / distance
FOCAL = 42.0
MAX_HALF_SIZE = 14.0
MIN_HALF_SIZE = 0.5
DEPTH_RATIO = 0.45
NUM_BLOBS = 3
PIXEL_NOISE = 0.06
MAX_SHIFT = 2.0  # pixels, each axis
#: uniforms per image: shift (2), brightness, contrast, background level and
#: gradient (4), blobs (4 each), one per pixel for the noise
DRAWS_PER_IMAGE = 6 + 4 * NUM_BLOBS + IMAGE_SIZE * IMAGE_SIZE

ELLIPSE, BOX, TRIANGLE = 0, 1, 2
BODY, FRONT, BACK, SIDE, OFF = 0, 1, 2, 3, 4

# Each primitive: (shape, layer, cu, cv, ru, rv, rotation in radians, grey level).
# Icon coordinates: u to the right, v down, the icon within [-1, 1]². A TRIANGLE
# has its base (half-width ru) at v = cv - rv and its apex at v = cv + rv; a
# rotation of pi turns it upside down.
_ICONS: tuple[tuple[tuple[float, ...], ...], ...] = (
    (  # apple: a dark round body, stem and leaf; a highlight on the front
        (ELLIPSE, BODY, 0.0, 0.15, 0.62, 0.58, 0.0, 0.22),
        (BOX, BODY, 0.04, -0.55, 0.05, 0.2, 0.15, 0.05),
        (ELLIPSE, BODY, 0.28, -0.62, 0.22, 0.08, -0.4, 0.55),
        (ELLIPSE, FRONT, -0.25, 0.0, 0.13, 0.22, 0.3, 0.75),
    ),
    (  # carrot: a light cone, point down, with dark leaves on top
        (TRIANGLE, BODY, 0.0, 0.2, 0.34, 0.65, 0.0, 0.78),
        (BOX, BODY, 0.0, -0.65, 0.04, 0.22, 0.0, 0.12),
        (BOX, BODY, -0.15, -0.62, 0.04, 0.2, 0.45, 0.12),
        (BOX, BODY, 0.15, -0.62, 0.04, 0.2, -0.45, 0.12),
        (BOX, FRONT, 0.0, 0.0, 0.2, 0.025, 0.1, 0.5),
        (BOX, FRONT, 0.0, 0.3, 0.12, 0.025, -0.1, 0.5),
    ),
    (  # cat: a mid-grey head with pointed ears; bright eyes in front
        (ELLIPSE, BODY, 0.0, 0.15, 0.55, 0.48, 0.0, 0.38),
        (TRIANGLE, BODY, -0.35, -0.42, 0.2, 0.25, np.pi, 0.38),
        (TRIANGLE, BODY, 0.35, -0.42, 0.2, 0.25, np.pi, 0.38),
        (ELLIPSE, FRONT, -0.21, 0.05, 0.1, 0.08, 0.0, 0.97),
        (ELLIPSE, FRONT, 0.21, 0.05, 0.1, 0.08, 0.0, 0.97),
        (TRIANGLE, FRONT, 0.0, 0.3, 0.08, 0.06, 0.0, 0.9),
        (BOX, BACK, 0.0, 0.1, 0.06, 0.35, 0.0, 0.15),
    ),
    (  # dog: a light head with dark floppy ears; eyes and nose in front
        (ELLIPSE, BODY, 0.0, 0.05, 0.45, 0.52, 0.0, 0.66),
        (ELLIPSE, BODY, -0.5, 0.0, 0.15, 0.38, 0.25, 0.25),
        (ELLIPSE, BODY, 0.5, 0.0, 0.15, 0.38, -0.25, 0.25),
        (ELLIPSE, FRONT, -0.18, -0.08, 0.08, 0.08, 0.0, 0.03),
        (ELLIPSE, FRONT, 0.18, -0.08, 0.08, 0.08, 0.0, 0.03),
        (ELLIPSE, FRONT, 0.0, 0.3, 0.14, 0.1, 0.0, 0.03),
        (BOX, SIDE, 0.45, 0.3, 0.22, 0.12, 0.0, 0.66),
    ),
    (  # person: head, torso, legs; a light face in front, dark hair behind
        (ELLIPSE, BODY, 0.0, -0.62, 0.22, 0.24, 0.0, 0.3),
        (BOX, BODY, 0.0, 0.02, 0.34, 0.4, 0.0, 0.3),
        (BOX, BODY, -0.16, 0.7, 0.1, 0.28, 0.0, 0.18),
        (BOX, BODY, 0.16, 0.7, 0.1, 0.28, 0.0, 0.18),
        (ELLIPSE, FRONT, 0.0, -0.6, 0.15, 0.17, 0.0, 0.85),
        (BOX, FRONT, 0.0, -0.05, 0.06, 0.3, 0.0, 0.75),
        (ELLIPSE, BACK, 0.0, -0.66, 0.2, 0.2, 0.0, 0.05),
    ),
    (  # chair: seat, legs and backrest; slatted from the front, solid behind
        (BOX, BODY, 0.0, 0.12, 0.48, 0.07, 0.0, 0.2),
        (BOX, BODY, -0.42, 0.52, 0.05, 0.36, 0.0, 0.2),
        (BOX, BODY, 0.42, 0.52, 0.05, 0.36, 0.0, 0.2),
        (BOX, BODY, 0.0, -0.72, 0.44, 0.06, 0.0, 0.2),
        (BOX, FRONT, -0.22, -0.32, 0.05, 0.38, 0.0, 0.2),
        (BOX, FRONT, 0.22, -0.32, 0.05, 0.38, 0.0, 0.2),
        (BOX, BACK, 0.0, -0.32, 0.44, 0.38, 0.0, 0.2),
    ),
    (  # tv-monitor: a dark frame on a stand; a bright screen in front
        (BOX, BODY, 0.0, -0.12, 0.72, 0.5, 0.0, 0.1),
        (BOX, BODY, 0.0, 0.55, 0.08, 0.2, 0.0, 0.1),
        (BOX, BODY, 0.0, 0.78, 0.32, 0.06, 0.0, 0.1),
        (BOX, FRONT, 0.0, -0.12, 0.62, 0.4, 0.0, 0.88),
        (BOX, BACK, 0.0, -0.25, 0.4, 0.04, 0.0, 0.4),
        (BOX, BACK, 0.0, -0.05, 0.4, 0.04, 0.0, 0.4),
    ),
    (  # potted-plant: a light pot and dark leaves; much the same from all sides
        (BOX, BODY, 0.0, 0.6, 0.28, 0.3, 0.0, 0.62),
        (BOX, BODY, 0.0, 0.32, 0.36, 0.06, 0.0, 0.62),
        (ELLIPSE, BODY, 0.0, -0.35, 0.12, 0.45, 0.0, 0.2),
        (ELLIPSE, BODY, -0.35, -0.12, 0.32, 0.1, -0.5, 0.2),
        (ELLIPSE, BODY, 0.35, -0.12, 0.32, 0.1, 0.5, 0.2),
        (ELLIPSE, BODY, -0.25, -0.5, 0.25, 0.08, -0.9, 0.2),
        (ELLIPSE, BODY, 0.25, -0.5, 0.25, 0.08, 0.9, 0.2),
    ),
    (  # book: a dark cover; a light title in front, a bar code behind, a spine aside
        (BOX, BODY, 0.0, 0.0, 0.46, 0.64, 0.0, 0.3),
        (BOX, FRONT, 0.05, -0.32, 0.28, 0.06, 0.0, 0.92),
        (BOX, FRONT, 0.05, -0.14, 0.2, 0.045, 0.0, 0.92),
        (BOX, BACK, 0.15, 0.4, 0.16, 0.11, 0.0, 0.95),
        (BOX, SIDE, -0.4, 0.0, 0.07, 0.64, 0.0, 0.06),
    ),
    (  # coffee-mug: a white cylinder with a handle, dark coffee; a logo in front
        (BOX, BODY, 0.0, 0.08, 0.36, 0.5, 0.0, 0.93),
        (ELLIPSE, BODY, 0.0, -0.42, 0.36, 0.09, 0.0, 0.3),
        (BOX, BODY, 0.5, 0.05, 0.13, 0.26, 0.0, 0.93),
        (BOX, BODY, 0.5, 0.05, 0.05, 0.14, 0.0, 0.45),
        (ELLIPSE, FRONT, 0.0, 0.12, 0.17, 0.17, 0.0, 0.45),
    ),
)
NUM_ICONS = len(_ICONS)
_K = max(len(icon) for icon in _ICONS)
#: (NUM_ICONS, K, 8) primitive table, padded with primitives on layer OFF
ICON_TABLE = np.array(
    [list(icon) + [(ELLIPSE, OFF, 0, 0, 1, 1, 0, 0)] * (_K - len(icon)) for icon in _ICONS],
    dtype=np.float32,
)


def half_size(distance: Array, target_radius: float) -> Array:
    """The icon's apparent half-height in pixels at ``distance``."""
    d = jnp.maximum(distance, 1e-3)
    return jnp.clip(FOCAL * target_radius / d, MIN_HALF_SIZE, MAX_HALF_SIZE)


def _layer_opacity(layer: Array, cos_a: Array, sin_a: Array) -> Array:
    return jnp.select(
        [layer == BODY, layer == FRONT, layer == BACK, layer == SIDE],
        [jnp.ones_like(cos_a), jnp.maximum(cos_a, 0.0), jnp.maximum(-cos_a, 0.0), sin_a],
        jnp.zeros_like(cos_a),
    )


def signed_distance(shape: Array, x: Array, y: Array, ru: Array, rv: Array) -> Array:
    """Approximate signed distance (icon units) of points (x, y), in the
    primitive's own frame, to its outline; negative inside."""
    ell = (jnp.sqrt((x / ru) ** 2 + (y / rv) ** 2) - 1.0) * jnp.minimum(ru, rv)
    box = jnp.maximum(jnp.abs(x) - ru, jnp.abs(y) - rv)
    t = jnp.clip((y + rv) / (2.0 * rv), 0.0, 1.0)  # 0 at the base, 1 at the apex
    tri = jnp.maximum(jnp.abs(y) - rv, (jnp.abs(x) - ru * (1.0 - t)) * 0.9)
    return jnp.where(shape == ELLIPSE, ell, jnp.where(shape == BOX, box, tri))


def render(u: Array, class_id: Array, distance: Array, alpha: Array,
           target_radius: float = 25.0) -> Array:
    """The camera's ``(IMAGE_SIZE, IMAGE_SIZE)`` float32 image of one target, in [0, 1].

    ``u``: ``DRAWS_PER_IMAGE`` uniforms in (0, 1); ``class_id``: int; ``distance``
    (world units) and ``alpha`` (degrees in [0, 180], 0 = seen from the front) as in
    :class:`reload.sim.core.Geometry`. Pure, so it can be ``jit``-ed and ``vmap``-ed.
    """
    n = IMAGE_SIZE
    u = jnp.asarray(u, jnp.float32)
    shift = (u[0:2] - 0.5) * 2.0 * MAX_SHIFT
    brightness = (u[2] - 0.5) * 0.3
    contrast = 0.7 + 0.5 * u[3]
    bg_level = 0.3 + 0.4 * u[4]
    bg_slope = (u[5] - 0.5) * 0.4
    blobs = u[6:6 + 4 * NUM_BLOBS].reshape(NUM_BLOBS, 4)
    noise = jax.scipy.special.ndtri(u[6 + 4 * NUM_BLOBS:]).reshape(n, n)

    # pixel centres, in pixels from the image centre (y down)
    c = (jnp.arange(n, dtype=jnp.float32) + 0.5) - 0.5 * n
    py, px = jnp.meshgrid(c, c, indexing="ij")
    img = bg_level + bg_slope * py / (0.5 * n)
    for b in range(NUM_BLOBS):  # clutter behind the target
        bx, by = (blobs[b, 0] - 0.5) * n, (blobs[b, 1] - 0.5) * n
        br = 1.5 + 5.0 * blobs[b, 2]
        a = jax.nn.sigmoid((br - jnp.sqrt((px - bx) ** 2 + (py - by) ** 2)) / 0.7)
        img = img * (1.0 - a) + (0.15 + 0.7 * blobs[b, 3]) * a

    s = half_size(distance, target_radius)
    rad = jnp.deg2rad(jnp.clip(alpha, 0.0, 180.0))
    cos_a, sin_a = jnp.cos(rad), jnp.sin(rad)
    width = jnp.sqrt(cos_a**2 + (DEPTH_RATIO * sin_a) ** 2)
    # icon coordinates of every pixel; horizontally squeezed by the turn
    iu = (px - shift[0]) / (s * width)
    iv = (py - shift[1]) / s
    prims = jnp.asarray(ICON_TABLE)[jnp.mod(class_id, NUM_ICONS)]  # (K, 8)
    px_per_unit = s * jnp.sqrt(width)  # the edge blur: about one pixel
    for k in range(_K):
        shape, layer, cu, cv, ru, rv, rot, grey = (prims[k, i] for i in range(8))
        dx, dy = iu - cu, iv - cv
        cr, sr = jnp.cos(rot), jnp.sin(rot)
        x, y = cr * dx + sr * dy, -sr * dx + cr * dy
        sd = signed_distance(shape, x, y, ru, rv) * px_per_unit
        a = jax.nn.sigmoid(-sd / 0.5) * _layer_opacity(layer, cos_a, sin_a)
        img = img * (1.0 - a) + grey * a

    img = (img - 0.5) * contrast + 0.5 + brightness + PIXEL_NOISE * noise
    return jnp.clip(img, 0.0, 1.0)


def sample_renders(key: Array, n: int, num_classes: int, max_distance: float,
                   target_radius: float, min_distance: float = 10.0):
    """``n`` renders of random targets, as ``reload detector train`` draws its data:
    classes uniform, distances ``min + (max - min) U**2`` (near ones more often),
    viewing angles uniform in [0, 180] and the camera's uniforms as the simulator
    makes them. Returns ``(images (n, H, W), classes, distances, alphas, u)``."""
    from reload.sim import core

    kc, kd, ka, ku = jax.random.split(key, 4)
    classes = jax.random.randint(kc, (n,), 0, num_classes)
    dist = min_distance + (max_distance - min_distance) * jax.random.uniform(kd, (n,)) ** 2
    alpha = jax.random.uniform(ka, (n,), minval=0.0, maxval=180.0)
    u = core.bits_to_uniform(jax.random.bits(ku, (n, DRAWS_PER_IMAGE), jnp.uint32))
    imgs = jax.vmap(render, in_axes=(0, 0, 0, 0, None))(u, classes, dist, alpha, target_radius)
    return imgs, classes, dist, alpha, u


def render_slots(u: Array, class_id: Array, distance: Array, alpha: Array,
                 target_radius: float = 25.0) -> Array:
    """:func:`render` for every slot: ``u`` (T * DRAWS_PER_IMAGE,) -> (T, H, W)."""
    t = class_id.shape[0]
    return jax.vmap(render, in_axes=(0, 0, 0, 0, None))(
        u.reshape(t, DRAWS_PER_IMAGE), class_id, distance, alpha, target_radius)
