#!/usr/bin/env python3
"""Renders a Robot Flow v1 evaluation set with MuJoCo, a renderer the project does not use otherwise.

The set checks whether a flow model trained on `lilac synth` (the project's own raycaster) transfers
to images from another renderer: MuJoCo's OpenGL renderer with its own shading, specular highlights,
shadow maps, builtin textures (checker, gradient, speckle, tile marks), skyboxes and primitive shapes
(boxes, cylinders, spheres, capsules, ellipsoids, and lathe meshes for bowls and cups).

Splits and seeds (each seed is used for nothing else):
  val   seed 24601   (default 200 episodes)  -- may be looked at while developing
  test  seed 61379   (default 300 episodes)  -- report on it only; never look at it for any choice

Method, per episode (episode i of a split with seed s depends only on (s, i)):
  1. A scene like the synth's: a table top at z = 0 (world z up, metres), an optional back wall,
     a floor, 2-4 tabletop objects (or a cabinet with two drawers), 1-3 lights, and a camera
     sampled in the synth's ranges (azimuth +-0.6 rad about the table front, elevation 35-70 deg,
     0.6-1.0 m away, horizontal FOV 45-65 deg, square 128 px images, cx = cy = (W-1)/2).
  2. A task with the synth's tags and instruction style (pick, move_near, place_on, place_in,
     push_left, push_right, rotate, open_drawer, close_drawer) and a rigid motion of the target
     over H = 8 steps (step 0 = the image), eased with smoothstep like the synth's motions.
  3. MuJoCo renders colour, segmentation and depth at 4x resolution without multisampling; the
     colour image is the 4x4 box average in linear light (16 samples per pixel); depth.png is the
     4x depth at the final pixels' centres (uint16 millimetres, depth_scale 0.001, planar depth
     along the optical axis).
  4. Tracks from segmentation and depth: N = 32 query points are drawn from the target's
     segmentation mask at step 0 (interior pixels of the 4x mask, so sub-pixel positions at 1/4 px
     steps), back-projected with the rendered depth into the camera frame, mapped into the target's
     frame, carried by its rigid motion and projected at every step. A point is visible at step t
     when its pixel of the step-t segmentation render belongs to the target and the rendered depth
     there agrees with the point's depth within 3 mm (3x3 neighbourhood at 4x resolution).
  5. target_bbox from the step-0 mask; world_from_camera from MuJoCo's camera pose converted to
     OpenCV's optical frame; visual_prompt is the oracle arrow (centroid of the query points at
     step 0 to their centroid at step H-1, as `lilac eval --prompt oracle` computes it) with source
     "oracle" and visual_prompt_error "ok". No ee_trajectory.

Usage (normally through scripts/mujoco-set.sh, which creates the virtual environment):
  MUJOCO_GL=egl python3 scripts/render-mujoco.py --out DIR [--val 200] [--test 300]
      [--val-seed 24601] [--test-seed 61379] [--overlay-dir DIR]
  MUJOCO_GL=egl python3 scripts/render-mujoco.py --check-camera
      (projects markers at known points with this script's camera model and compares them with
      MuJoCo's segmentation render; fails above 0.1 px)

Headless rendering needs an OpenGL backend: MUJOCO_GL=egl (Debian/Ubuntu: `apt-get install
libegl1 libgl1 libgles2`, mesa's software EGL works without a GPU) or MUJOCO_GL=osmesa
(`apt-get install libosmesa6`).

Determinism: the JSON, the scene and the motions are a function of the seeds; images are byte-
identical on the same MuJoCo version and OpenGL driver (another driver may differ in the last bit
of a pixel, and so move a query point drawn at a mask's edge).
"""

import argparse
import json
import math
import os
import shutil
import sys
import time

VAL_SEED = 24601
TEST_SEED = 61379
SIZE_PX = 128
HORIZON = 8
POINTS = 32
SUPERSAMPLE = 4
VIS_TOL_M = 0.003
MAX_ATTEMPTS = 200

try:
    import numpy as np
except ImportError:
    sys.exit("render-mujoco.py: numpy is missing; run scripts/mujoco-set.sh, which installs the pinned packages")
try:
    from PIL import Image
except ImportError:
    sys.exit("render-mujoco.py: Pillow is missing; run scripts/mujoco-set.sh, which installs the pinned packages")

os.environ.setdefault("MUJOCO_GL", "egl")
try:
    import mujoco
except ImportError as e:
    sys.exit(f"render-mujoco.py: cannot import mujoco ({e}); run scripts/mujoco-set.sh, which installs it")

GL_HELP = (
    "MuJoCo found no OpenGL backend for headless rendering (MUJOCO_GL={gl}).\n"
    "  EGL:    apt-get install libegl1 libgl1 libgles2   then MUJOCO_GL=egl\n"
    "  OSMesa: apt-get install libosmesa6                then MUJOCO_GL=osmesa\n"
    "Mesa's software drivers work without a GPU. Underlying error: {err}"
)

# --- colours and objects (names as the synth's) ---------------------------------------------------

COLOURS = [
    ("red", (205, 35, 35)),
    ("green", (40, 160, 60)),
    ("blue", (35, 80, 200)),
    ("yellow", (235, 200, 40)),
    ("orange", (240, 130, 30)),
    ("purple", (130, 60, 170)),
    ("white", (235, 235, 230)),
    ("black", (35, 35, 38)),
    ("pink", (240, 130, 180)),
    ("brown", (130, 80, 45)),
]

TABLETOP_KINDS = ["block", "can", "bottle", "ball", "bowl", "cup", "capsule", "egg"]
GRASPABLE = ["block", "can", "bottle", "ball", "cup", "capsule", "egg"]
SMALL = ["block", "ball", "can"]

TASKS = [
    ("pick", 2.0),
    ("move_near", 2.5),
    ("place_on", 1.5),
    ("place_in", 1.0),
    ("push_left", 1.0),
    ("push_right", 1.0),
    ("rotate", 0.8),
    ("open_drawer", 0.8),
    ("close_drawer", 0.8),
]

TEMPLATES = {
    "pick": [
        "pick up the {x}", "pick the {x}", "pick {x}", "grab the {x}", "lift the {x}", "take the {x}",
        "Could you take the {x}?", "can you pick up the {x} for me?", "I need the {x}, pick it up",
        "lift the {x} off the table",
    ],
    "move_near": [
        "move the {x} near the {y}", "move {x} near {y}", "put the {x} next to the {y}",
        "bring the {x} close to the {y}", "place the {x} beside the {y}",
        "Could you move the {x} over to the {y}?", "take the {x} and set it down by the {y}",
    ],
    "place_on": [
        "put the {x} on top of the {y}", "place the {x} on the {y}", "stack the {x} on the {y}",
        "Take the {x} to put it on top of the {y}", "can you put the {x} onto the {y}?",
    ],
    "place_in": [
        "put the {x} in the {y}", "place the {x} into the {y}", "drop the {x} into the {y}",
        "put {x} into {y}", "Could you put the {x} inside the {y}?",
    ],
    "push_left": [
        "push the {x} to the left", "slide the {x} left", "nudge the {x} a bit to the left",
        "push {x} left", "move the {x} leftwards by pushing it",
    ],
    "push_right": [
        "push the {x} to the right", "slide the {x} right", "nudge the {x} a bit to the right",
        "push {x} right", "move the {x} rightwards by pushing it",
    ],
    "rotate_cw": [
        "rotate the {x} clockwise", "turn the {x} clockwise", "twist the {x} to the right",
        "spin {x} clockwise",
    ],
    "rotate_ccw": [
        "rotate the {x} counterclockwise", "turn the {x} anticlockwise", "twist the {x} to the left",
        "spin {x} counterclockwise",
    ],
    "open_drawer": [
        "open the {x}", "pull the {x} open", "open {x}", "Could you open the {x}?", "pull out the {x}",
    ],
    "close_drawer": [
        "close the {x}", "push the {x} shut", "close {x}", "Could you close the {x}?", "shut the {x}",
    ],
}


class Rng:
    """A seeded generator with the few draws the scene sampler needs."""

    def __init__(self, seed, index):
        self.g = np.random.default_rng(np.random.SeedSequence([seed, index]))

    def range(self, lo, hi):
        return float(lo + (hi - lo) * self.g.random())

    def below(self, n):
        return int(self.g.integers(0, n))

    def chance(self, p):
        return bool(self.g.random() < p)

    def pick(self, seq):
        return seq[self.below(len(seq))]


# --- small geometry helpers (quaternions are MuJoCo's [w, x, y, z]) --------------------------------


def quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    ])


def quat_axis(axis, angle):
    axis = np.asarray(axis, float)
    axis = axis / np.linalg.norm(axis)
    s = math.sin(angle / 2)
    return np.array([math.cos(angle / 2), axis[0] * s, axis[1] * s, axis[2] * s])


def quat_to_mat(q):
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, float))
    return m.reshape(3, 3)


def smoothstep(s):
    s = min(max(s, 0.0), 1.0)
    return s * s * (3 - 2 * s)


def look_at(eye, target):
    """world_from_camera rotation (columns: right, down, forward) of an OpenCV camera, z up."""
    fwd = target - eye
    fwd = fwd / np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    if np.linalg.norm(right) < 1e-9:
        right = np.array([1.0, 0.0, 0.0])
    right = right / np.linalg.norm(right)
    down = np.cross(fwd, right)
    return np.stack([right, down, fwd], axis=1)


class Camera:
    def __init__(self, rot_wc, eye, fov_rad, size):
        self.R = rot_wc  # world_from_camera rotation, OpenCV optical frame
        self.eye = eye
        self.size = size
        self.fov = fov_rad
        self.f = 0.5 * size / math.tan(0.5 * fov_rad)
        self.c = (size - 1) / 2.0

    def to_cam(self, p_world):
        return (np.asarray(p_world) - self.eye) @ self.R

    def project(self, p_world):
        p = self.to_cam(p_world)
        if p[..., 2].min() <= 1e-6:
            return None
        return np.stack([self.f * p[..., 0] / p[..., 2] + self.c, self.f * p[..., 1] / p[..., 2] + self.c], -1)


# --- objects --------------------------------------------------------------------------------------


def lathe_mesh(profile_outer, profile_inner, segments=32):
    """A closed surface of revolution about z: the outer profile (r, z) from the bottom centre up to
    the rim, then the inner profile from the rim down to the inner bottom centre."""
    profile = list(profile_outer) + list(profile_inner)
    verts, faces = [], []
    rings = []
    for r, z in profile:
        if r < 1e-9:
            rings.append([len(verts)])
            verts.append((0.0, 0.0, z))
        else:
            ring = []
            for k in range(segments):
                a = 2 * math.pi * k / segments
                ring.append(len(verts))
                verts.append((r * math.cos(a), r * math.sin(a), z))
            rings.append(ring)
    for a, b in zip(rings[:-1], rings[1:]):
        if len(a) == 1 and len(b) == 1:
            continue
        if len(a) == 1:
            for k in range(segments):
                faces.append((a[0], b[(k + 1) % segments], b[k]))
        elif len(b) == 1:
            for k in range(segments):
                faces.append((a[k], a[(k + 1) % segments], b[0]))
        else:
            for k in range(segments):
                k1 = (k + 1) % segments
                faces.append((a[k], a[k1], b[k1]))
                faces.append((a[k], b[k1], b[k]))
    return verts, faces


def bowl_mesh(r, d, t=0.004):
    outer = [(0.0, 0.0)]
    inner = []
    n = 10
    for i in range(1, n + 1):
        a = (math.pi / 2) * i / n
        outer.append((r * math.sin(a), d * (1 - math.cos(a))))
    for i in range(n, -1, -1):
        a = (math.pi / 2) * i / n
        inner.append(((r - t) * math.sin(a), t + (d - t) * (1 - math.cos(a))))
    inner[-1] = (0.0, t)
    return lathe_mesh(outer, inner)


def cup_mesh(r, h, t=0.004):
    outer = [(0.0, 0.0), (r, 0.0), (r, h)]
    inner = [(r - t, h), (r - t, t), (0.0, t)]
    return lathe_mesh(outer, inner)


class Obj:
    """A tabletop object: geoms in the body frame (origin on the table at the footprint centre)."""

    def __init__(self, kind, colour, name, aliases, geoms, footprint, height):
        self.kind, self.colour, self.name, self.aliases = kind, colour, name, aliases
        self.geoms, self.footprint, self.height = geoms, footprint, height
        self.pos = np.zeros(3)
        self.quat = np.array([1.0, 0, 0, 0])
        self.meshes = []  # (name, verts, faces)


def make_object(kind, colour, rng):
    c = colour[0]
    g = []
    if kind == "block":
        h = [rng.range(0.02, 0.035) for _ in range(3)]
        noun = "block" if rng.chance(0.5) else "cube"
        alias = "cube" if noun == "block" else "block"
        g.append(dict(type="box", size=h, pos=[0, 0, h[2]]))
        o = Obj(kind, colour, f"{c} {noun}", [f"{c} {alias}"], g, math.hypot(h[0], h[1]), 2 * h[2])
    elif kind == "can":
        r, hh = rng.range(0.028, 0.036), rng.range(0.05, 0.062)
        brand = {"red": ["coke", "coke can"], "green": ["7up can", "sprite"], "blue": ["pepsi", "pepsi can"]}
        g.append(dict(type="cylinder", size=[r, hh], pos=[0, 0, hh]))
        o = Obj(kind, colour, f"{c} can", brand.get(c, [f"{c} soda can"]), g, r, 2 * hh)
    elif kind == "bottle":
        r, hh = rng.range(0.026, 0.034), rng.range(0.08, 0.1)
        g.append(dict(type="cylinder", size=[r, hh], pos=[0, 0, hh]))
        g.append(dict(type="cylinder", size=[r * 0.4, 0.02], pos=[0, 0, 2 * hh + 0.02]))
        o = Obj(kind, colour, f"{c} bottle", [f"{c} water bottle"], g, r, 2 * (hh + 0.02))
    elif kind == "ball":
        r = rng.range(0.025, 0.04)
        aliases = {"red": ["red apple", "apple"], "green": ["green apple", "apple"], "orange": ["orange"]}
        g.append(dict(type="sphere", size=[r], pos=[0, 0, r]))
        o = Obj(kind, colour, f"{c} ball", aliases.get(c, [f"{c} sphere"]), g, r, 2 * r)
    elif kind == "egg":
        rx, rz = rng.range(0.022, 0.03), rng.range(0.03, 0.042)
        g.append(dict(type="ellipsoid", size=[rx, rx, rz], pos=[0, 0, rz]))
        o = Obj(kind, colour, f"{c} egg", [f"{c} ellipsoid"], g, rx, 2 * rz)
    elif kind == "capsule":
        r, hl = rng.range(0.015, 0.022), rng.range(0.025, 0.045)
        # Lying on the table along the body's x axis.
        g.append(dict(type="capsule", size=[r, hl], pos=[0, 0, r], quat=list(quat_axis([0, 1, 0], math.pi / 2))))
        o = Obj(kind, colour, f"{c} capsule", [f"{c} pill"], g, hl + r, 2 * r)
    elif kind == "bowl":
        r = rng.range(0.06, 0.085)
        d = r * rng.range(0.5, 0.65)
        g.append(dict(type="mesh", mesh="bowl", pos=[0, 0, 0]))
        o = Obj(kind, colour, f"{c} bowl", [f"{c} dish"], g, r, d)
        o.meshes.append(("bowl", *bowl_mesh(r, d)))
    elif kind == "cup":
        r, hh = rng.range(0.032, 0.045), rng.range(0.04, 0.055)
        g.append(dict(type="mesh", mesh="cup", pos=[0, 0, 0]))
        g.append(dict(type="box", size=[0.01, 0.004, hh * 0.6], pos=[r + 0.008, 0, hh]))
        o = Obj(kind, colour, f"{c} cup", [f"{c} mug", "mug"], g, r + 0.018, 2 * hh)
        o.meshes.append(("cup", *cup_mesh(r, 2 * hh)))
    else:
        raise ValueError(f"unknown object kind {kind}")
    return o


def make_cabinet(pos, yaw, body, front, rng):
    hw, hd, hh = rng.range(0.12, 0.16), rng.range(0.1, 0.13), rng.range(0.1, 0.13)
    cab = Obj("cabinet", body, f"{body[0]} cabinet", ["cabinet", "drawer unit"],
              [dict(type="box", size=[hw, hd, hh], pos=[0, 0, hh])], math.hypot(hw, hd), 2 * hh)
    q = quat_axis([0, 0, 1], yaw)
    cab.pos, cab.quat = np.array(pos, float), q
    out = [cab]
    dhh, dhw, dhd = hh * 0.42, hw * 0.85, hd * 0.9
    R = quat_to_mat(q)
    for label, zc in [("top", 2 * hh * 0.73), ("bottom", 2 * hh * 0.27)]:
        geoms = [
            dict(type="box", size=[dhw, dhd, dhh], pos=[0, dhd, 0]),
            dict(type="box", size=[dhw * 0.35, 0.008, 0.008], pos=[0, -0.012, 0], handle=True),
        ]
        other = "upper drawer" if label == "top" else "lower drawer"
        d = Obj("drawer", front, f"{label} drawer", [other, f"{label} drawer of the cabinet"], geoms, 0.0, dhh)
        d.pos = cab.pos + R @ np.array([0, -hd - 0.006, zc])
        d.quat = q.copy()
        out.append(d)
    return out


# --- scenes ---------------------------------------------------------------------------------------


def jitter(rng, c, amount):
    s = 1 + rng.range(-amount, amount)
    return [min(max(v * s, 0.0), 1.0) for v in c]


def srgb01(colour):
    return [v / 255.0 for v in colour[1]]


def fmt(v):
    return " ".join(f"{x:.6g}" for x in v)


class Scene:
    pass


def sample_camera(rng, size):
    az = -math.pi / 2 + rng.range(-0.6, 0.6)
    el = rng.range(math.radians(35), math.radians(70))
    dist = rng.range(0.6, 1.0)
    target = np.array([rng.range(-0.05, 0.05), rng.range(-0.03, 0.08), rng.range(0.0, 0.06)])
    eye = target + dist * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    fov = rng.range(math.radians(45), math.radians(65))
    return Camera(look_at(eye, target), eye, fov, size)


def in_view(cam, obj, margin):
    R = quat_to_mat(obj.quat)
    pts = np.array([obj.pos, obj.pos + R @ np.array([0, 0, obj.height])])
    uv = cam.project(pts)
    if uv is None:
        return False
    lo, hi = margin, cam.size - 1 - margin
    return bool(((uv >= lo) & (uv <= hi)).all())


def task_needs(task, rng):
    n = 2 + rng.below(3)
    if task in ("pick", "push_left", "push_right"):
        return [rng.pick(GRASPABLE)], False, n
    if task == "move_near":
        return [rng.pick(GRASPABLE), rng.pick(TABLETOP_KINDS)], False, n
    if task == "place_on":
        return [rng.pick(SMALL), "block"], False, n
    if task == "place_in":
        return [rng.pick(SMALL), "bowl"], False, n
    if task == "rotate":
        return ["block"], False, n
    return [], True, rng.below(3)


def sample_scene(rng, size, kinds, cabinet):
    s = Scene()
    s.camera = sample_camera(rng, size)
    s.objects = []
    placed = []
    if cabinet:
        body = COLOURS[6 + rng.below(4)]
        front = rng.pick(COLOURS)
        x, y, yaw = rng.range(-0.15, 0.15), rng.range(0.12, 0.2), rng.range(-0.3, 0.3)
        cab = make_cabinet([x, y, 0.0], yaw, body, front, rng)
        placed.append((x, y, cab[0].footprint + 0.02))
        fdir = quat_to_mat(cab[0].quat) @ np.array([0, -1.0, 0])
        placed.append((x + 0.2 * fdir[0], y + 0.2 * fdir[1], 0.12))
        s.objects.extend(cab)
        if not all(in_view(s.camera, o, 2.0) for o in cab[1:]):
            return None
    for kind in kinds:
        ok = False
        for _ in range(30):
            colour = rng.pick(COLOURS)
            obj = make_object(kind, colour, rng)
            if any((o.kind == obj.kind and o.colour[0] == obj.colour[0]) or o.name == obj.name
                   or obj.name in o.aliases or o.name in obj.aliases for o in s.objects):
                continue
            x, y = rng.range(-0.28, 0.28), rng.range(-0.2, 0.18)
            if any(math.hypot(px - x, py - y) < pr + obj.footprint + 0.025 for px, py, pr in placed):
                continue
            obj.pos = np.array([x, y, 0.0])
            obj.quat = quat_axis([0, 0, 1], rng.range(-math.pi, math.pi))
            if not in_view(s.camera, obj, 3.0):
                continue
            placed.append((x, y, obj.footprint))
            s.objects.append(obj)
            ok = True
            break
        if not ok:
            return None
    return s


def sample_look(rng):
    """Materials, textures and lights of one scene (MuJoCo XML fragments)."""
    look = {}
    # Table: checker tiles, speckled laminate, tile grid or a gradient, with a little gloss.
    kind = rng.below(4)
    a = jitter(rng, [0.75, 0.75, 0.72], 0.2)
    b = jitter(rng, [0.35, 0.38, 0.42], 0.3)
    base = [rng.range(0.2, 0.8) for _ in range(3)]
    wood = jitter(rng, [0.55, 0.36, 0.2], 0.25)
    if kind == 0:
        tex = f'builtin="checker" rgb1="{fmt(a)}" rgb2="{fmt(b)}"'
        rep = rng.range(5, 14)
    elif kind == 1:
        tex = f'builtin="flat" rgb1="{fmt(base)}" rgb2="{fmt(base)}" mark="random" random="{rng.range(0.02, 0.15):.3f}" markrgb="{fmt(jitter(rng, base, 0.5))}"'
        rep = rng.range(1, 3)
    elif kind == 2:
        tex = f'builtin="flat" rgb1="{fmt(wood)}" rgb2="{fmt(wood)}" mark="edge" markrgb="{fmt([v * 0.6 for v in wood])}"'
        rep = rng.range(4, 10)
    else:
        tex = f'builtin="gradient" rgb1="{fmt(base)}" rgb2="{fmt(jitter(rng, base, 0.6))}"'
        rep = 1
    look["table_tex"] = f'<texture name="table_tex" type="2d" {tex} width="256" height="256"/>'
    look["table_mat"] = (f'<material name="table" texture="table_tex" texrepeat="{rep:.3f} {rep * 0.75:.3f}" '
                         f'specular="{rng.range(0.0, 0.4):.3f}" shininess="{rng.range(0.1, 0.6):.3f}" '
                         f'reflectance="{rng.range(0.0, 0.08) if rng.chance(0.25) else 0.0:.3f}"/>')
    look["wall"] = rng.chance(0.6)
    look["wall_rgb"] = jitter(rng, [0.8, 0.78, 0.72], 0.2)
    look["floor_rgb"] = jitter(rng, [0.3, 0.28, 0.26], 0.3)
    look["sky"] = (jitter(rng, [0.6, 0.65, 0.7], 0.3), jitter(rng, [0.2, 0.2, 0.22], 0.3))
    # Lights: one key light with shadows, up to two fill lights (directional or spot).
    lights = []
    for k in range(1 + rng.below(3)):
        az = rng.range(0, 2 * math.pi)
        el = rng.range(0.6, 1.35)
        to_light = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        warm = rng.range(-0.08, 0.08)
        inten = rng.range(0.6, 1.0) if k == 0 else rng.range(0.15, 0.4)
        diffuse = [inten * (1 + warm), inten, inten * (1 - warm)]
        pos = to_light * 2.0
        directional = "true" if rng.chance(0.6) else "false"
        shadow = "true" if k == 0 else "false"
        lights.append(f'<light pos="{fmt(pos)}" dir="{fmt(-to_light)}" directional="{directional}" '
                      f'diffuse="{fmt(diffuse)}" specular="{fmt([0.3 * inten] * 3)}" castshadow="{shadow}" '
                      f'cutoff="{rng.range(35, 70):.1f}" exponent="{rng.range(1, 10):.1f}"/>')
    look["lights"] = lights
    look["ambient"] = rng.range(0.2, 0.4)
    return look


def object_material(rng, name, rgb):
    """A material in the object's named colour: plain, or with a checker/gradient texture of shades."""
    spec, shin = rng.range(0.05, 0.7), rng.range(0.1, 0.9)
    u = rng.range(0, 1)
    if u < 0.6:
        return "", f'<material name="{name}" rgba="{fmt(rgb)} 1" specular="{spec:.3f}" shininess="{shin:.3f}"/>'
    shade = [v * rng.range(0.55, 0.8) for v in rgb]
    if u < 0.8:
        tex = (f'<texture name="{name}_tex" type="cube" builtin="checker" rgb1="{fmt(rgb)}" rgb2="{fmt(shade)}" '
               f'width="{rng.pick([16, 32, 64])}" height="{rng.pick([16, 32, 64])}"/>')
    else:
        tex = f'<texture name="{name}_tex" type="cube" builtin="gradient" rgb1="{fmt(rgb)}" rgb2="{fmt(shade)}" width="64" height="64"/>'
    return tex, f'<material name="{name}" texture="{name}_tex" specular="{spec:.3f}" shininess="{shin:.3f}"/>'


def scene_xml(scene, look, rng):
    cam = scene.camera
    ss = SUPERSAMPLE * cam.size
    assets = [look["table_tex"], look["table_mat"]]
    sky1, sky2 = look["sky"]
    assets.append(f'<texture name="sky" type="skybox" builtin="gradient" rgb1="{fmt(sky1)}" rgb2="{fmt(sky2)}" width="64" height="64"/>')
    assets.append(f'<material name="floor" rgba="{fmt(look["floor_rgb"])} 1" specular="0.05"/>')
    assets.append(f'<material name="wall" rgba="{fmt(look["wall_rgb"])} 1" specular="0.02"/>')
    bodies = []
    for i, o in enumerate(scene.objects):
        tex, mat = object_material(rng, f"m{i}", srgb01(o.colour))
        if tex:
            assets.append(tex)
        assets.append(mat)
        for mname, verts, faces in o.meshes:
            v = " ".join(fmt(p) for p in verts)
            f = " ".join(f"{a} {b} {c}" for a, b, c in faces)
            assets.append(f'<mesh name="{mname}{i}" vertex="{v}" face="{f}" inertia="shell"/>')
        geoms = []
        for j, g in enumerate(o.geoms):
            attrs = f'name="o{i}g{j}" type="{g["type"]}" pos="{fmt(g["pos"])}"'
            if g["type"] == "mesh":
                attrs += f' mesh="{g["mesh"]}{i}"'
            else:
                attrs += f' size="{fmt(g["size"])}"'
            if "quat" in g:
                attrs += f' quat="{fmt(g["quat"])}"'
            if g.get("handle"):
                attrs += ' material="handle"'
            else:
                attrs += f' material="m{i}"'
            geoms.append(f"<geom {attrs}/>")
        bodies.append(f'<body name="obj{i}" mocap="true" pos="{fmt(o.pos)}" quat="{fmt(o.quat)}">{"".join(geoms)}</body>')
    assets.append('<material name="handle" rgba="0.6 0.6 0.62 1" specular="0.8" shininess="0.8"/>')
    # MuJoCo's camera looks along its -z with y up: x = right, y = -down.
    right, down = cam.R[:, 0], cam.R[:, 1]
    wall = ""
    if look["wall"]:
        wall = '<geom name="wall" type="box" size="1.2 0.01 0.9" pos="0 0.46 0.1" material="wall"/>'
    amb = look["ambient"]
    return f"""<mujoco model="lilac-mujoco-scene">
  <compiler angle="radian"/>
  <option gravity="0 0 0"/>
  <statistic extent="2" center="0 0 0"/>
  <visual>
    <global offwidth="{ss}" offheight="{ss}"/>
    <quality shadowsize="2048" offsamples="0"/>
    <map znear="0.01" zfar="4" shadowclip="1.5"/>
    <headlight ambient="{amb:.3f} {amb:.3f} {amb:.3f}" diffuse="0.1 0.1 0.1" specular="0 0 0"/>
  </visual>
  <default><geom contype="0" conaffinity="0" density="500"/></default>
  <asset>{"".join(assets)}</asset>
  <worldbody>
    {"".join(look["lights"])}
    <geom name="floor" type="plane" size="0 0 0.1" pos="0 0 -0.74" material="floor"/>
    <geom name="table" type="box" size="0.6 0.45 0.02" pos="0 0 -0.02" material="table"/>
    {wall}
    <camera name="cam" pos="{fmt(cam.eye)}" xyaxes="{fmt(right)} {fmt(-down)}" fovy="{math.degrees(cam.fov):.6f}"/>
    {"".join(bodies)}
  </worldbody>
</mujoco>"""


# --- tasks ----------------------------------------------------------------------------------------


def refer(obj, scene, rng):
    u = rng.range(0, 1)
    others = [o for o in scene.objects if o is not obj]
    unamb = [a for a in obj.aliases if all(o.name != a and a not in o.aliases for o in others)]
    if u < 0.25 and unamb:
        return rng.pick(unamb)
    if u < 0.4:
        noun = obj.name.split(" ")[-1]
        unique = sum(1 for o in scene.objects if o.kind == obj.kind or o.name.endswith(noun)) == 1
        if unique and obj.kind != "drawer":
            return noun
    return obj.name


def realise(template, x, y, rng):
    s = template.replace("{x}", x).replace("{y}", y)
    question = s.endswith("?")
    sentence = template[:1].isupper()
    k = rng.below(6)
    if k == 0 and not question and not sentence:
        s = "please " + s
    elif k == 1 and not question:
        s = s + ", please"
    if rng.chance(0.5):
        s = s[:1].upper() + s[1:]
    if not question and rng.chance(0.4):
        s += "."
    return s


def sample_task(rng):
    total = sum(w for _, w in TASKS)
    u = rng.range(0, total)
    for t, w in TASKS:
        u -= w
        if u < 0:
            return t
    return "pick"


def plan_motion(task, scene, rng):
    """(target index, reference index or None, instruction, [(pos, quat)] per step) or None."""
    steps = [t / (HORIZON - 1) for t in range(HORIZON)]
    up = np.array([0, 0, 1.0])
    if task in ("open_drawer", "close_drawer"):
        drawers = [i for i, o in enumerate(scene.objects) if o.kind == "drawer"]
        if not drawers:
            return None
        target = rng.pick(drawers)
        depth = scene.objects[0].footprint * 0.5
        travel = rng.range(0.08, min(max(depth, 0.09), 0.16))
        d = scene.objects[target]
        outward = quat_to_mat(d.quat) @ np.array([0, -1.0, 0])
        closed, opened = d.pos.copy(), d.pos + outward * travel
        frm, to = (closed, opened) if task == "open_drawer" else (opened, closed)
        d.pos = frm.copy()
        poses = [(frm * (1 - smoothstep(s)) + to * smoothstep(s), d.quat.copy()) for s in steps]
        x = refer(d, scene, rng)
        return target, None, realise(rng.pick(TEMPLATES[task]), x, "", rng), poses
    target = next((i for i, o in enumerate(scene.objects) if o.kind not in ("cabinet", "drawer")), None)
    if target is None:
        return None
    obj = scene.objects[target]
    p0, q0 = obj.pos.copy(), obj.quat.copy()
    ref = target + 1 if task in ("move_near", "place_on", "place_in") else None
    key = task
    if task == "pick":
        lift = rng.range(0.08, 0.18)
        drift = np.array([rng.range(-0.03, 0.03), rng.range(-0.03, 0.03), 0])
        tilt = rng.range(-0.15, 0.15)
        poses = [(p0 + up * lift * smoothstep(s) + drift * smoothstep(s),
                  quat_mul(quat_axis([1, 0, 0], tilt * smoothstep(s)), q0)) for s in steps]
    elif task in ("move_near", "place_on", "place_in"):
        r = scene.objects[ref]
        q = r.pos
        if task == "move_near":
            v = np.array([p0[0] - q[0], p0[1] - q[1], 0])
            ang = rng.range(-1.0, 1.0)
            v = quat_to_mat(quat_axis([0, 0, 1], ang)) @ v
            v = np.array([1.0, 0, 0]) if np.linalg.norm(v) < 1e-9 else v / np.linalg.norm(v)
            gap = obj.footprint + r.footprint + rng.range(0.01, 0.04)
            goal, final_z = np.array([q[0], q[1], 0]) + v * gap, 0.0
        elif task == "place_on":
            goal, final_z = np.array([q[0], q[1], 0]), r.height
        else:
            goal, final_z = np.array([q[0], q[1], 0]), 0.01
        arc = rng.range(0.06, 0.14) + final_z
        yaw = rng.range(-0.6, 0.6)
        poses = []
        for s in steps:
            a = smoothstep(s)
            xy = p0 * (1 - a) + goal * a
            z = final_z * a + arc * math.sin(math.pi * s)
            poses.append((np.array([xy[0], xy[1], z]), quat_mul(quat_axis([0, 0, 1], yaw * a), q0)))
    elif task in ("push_left", "push_right"):
        rgt = scene.camera.R[:, 0]
        flat = np.array([rgt[0], rgt[1], 0])
        left = -flat / np.linalg.norm(flat) if np.linalg.norm(flat) > 1e-9 else np.array([-1.0, 0, 0])
        direction = left if task == "push_left" else -left
        dist, spin = rng.range(0.08, 0.18), rng.range(-0.3, 0.3)
        poses = [(p0 + direction * dist * smoothstep(s), quat_mul(quat_axis([0, 0, 1], spin * smoothstep(s)), q0))
                 for s in steps]
    elif task == "rotate":
        cw = rng.chance(0.5)
        key = "rotate_cw" if cw else "rotate_ccw"
        angle = rng.range(0.8, 1.8) * (-1 if cw else 1)
        lift = rng.range(0.0, 0.03)
        poses = [(p0 + up * lift * math.sin(math.pi * s), quat_mul(quat_axis([0, 0, 1], angle * smoothstep(s)), q0))
                 for s in steps]
    else:
        return None
    x = refer(obj, scene, rng)
    y = refer(scene.objects[ref], scene, rng) if ref is not None else ""
    return target, ref, realise(rng.pick(TEMPLATES[key]), x, y, rng), poses


# --- rendering ------------------------------------------------------------------------------------


class SceneRenderer:
    """Renders colour, segmentation (body ids) and planar depth of one compiled scene."""

    def __init__(self, xml):
        try:
            self.model = mujoco.MjModel.from_xml_string(xml)
        except ValueError as e:
            raise RuntimeError(f"MuJoCo rejected the generated scene: {e}") from e
        self.data = mujoco.MjData(self.model)
        size = self.model.vis.global_.offwidth
        try:
            self.r = mujoco.Renderer(self.model, size, size)
        except Exception as e:  # noqa: BLE001 - any GL failure gets the same advice
            sys.exit(GL_HELP.format(gl=os.environ.get("MUJOCO_GL"), err=e))
        self.geom_body = self.model.geom_bodyid.copy()

    def set_pose(self, obj_index, pos, quat):
        mid = self.model.body_mocapid[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, f"obj{obj_index}")]
        self.data.mocap_pos[mid] = pos
        self.data.mocap_quat[mid] = quat

    def body_id(self, obj_index):
        return mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, f"obj{obj_index}")

    def render(self, rgb=True):
        mujoco.mj_forward(self.model, self.data)
        self.r.update_scene(self.data, camera="cam")
        out = {}
        if rgb:
            out["rgb"] = self.r.render().copy()
        self.r.enable_segmentation_rendering()
        seg = self.r.render()
        self.r.disable_segmentation_rendering()
        body = np.full(seg.shape[:2], -1, np.int32)
        is_geom = (seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)) & (seg[..., 0] >= 0)
        body[is_geom] = self.geom_body[seg[..., 0][is_geom]]
        out["body"] = body
        self.r.enable_depth_rendering()
        out["depth"] = self.r.render().astype(np.float64)
        self.r.disable_depth_rendering()
        return out

    def close(self):
        self.r.close()


def downsample(img, k):
    h, w = img.shape[0] // k, img.shape[1] // k
    return img.reshape(h, k, w, k, *img.shape[2:]).mean(axis=(1, 3))


def srgb_average(rgb_hi, k):
    """Box-filters an sRGB image in linear light (the 16 samples of each output pixel)."""
    v = rgb_hi.astype(np.float64) / 255.0
    lin = np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)
    m = downsample(lin, k)
    s = np.where(m <= 0.0031308, m * 12.92, 1.055 * np.power(m, 1 / 2.4) - 0.055)
    return np.clip(np.round(s * 255.0), 0, 255).astype(np.uint8)


def interior(mask):
    m = mask.copy()
    m[1:, :] &= mask[:-1, :]
    m[:-1, :] &= mask[1:, :]
    m[:, 1:] &= mask[:, :-1]
    m[:, :-1] &= mask[:, 1:]
    return m


def visible_at(uv, z, body, depth, target_body, k, size):
    """Per point: inside the image, and a target pixel with matching depth in the 3x3 neighbourhood
    of its pixel in the k-times render. Also returns, for the points whose own pixel shows the
    target, the rendered depth minus the point's depth there (a check of the camera model)."""
    n = uv.shape[0]
    vis = np.zeros(n, bool)
    residuals = []
    hs = body.shape[0]
    for i in range(n):
        u, v = uv[i]
        if not (-0.5 <= u <= size - 0.5 and -0.5 <= v <= size - 0.5):
            continue
        j0 = int(round((u + 0.5) * k - 0.5))
        i0 = int(round((v + 0.5) * k - 0.5))
        a, b = max(i0 - 1, 0), min(i0 + 2, hs)
        c, d = max(j0 - 1, 0), min(j0 + 2, hs)
        ok = (body[a:b, c:d] == target_body) & (np.abs(depth[a:b, c:d] - z[i]) <= VIS_TOL_M)
        vis[i] = bool(ok.any())
        if vis[i] and 0 <= i0 < hs and 0 <= j0 < hs and body[i0, j0] == target_body:
            residuals.append(depth[i0, j0] - z[i])
    return vis, residuals


def r3(v):
    return round(float(v), 3)


def try_episode(rng, split, index):
    task = sample_task(rng)
    kinds, cabinet, n = task_needs(task, rng)
    kinds = list(kinds)
    while not cabinet and len(kinds) < n:
        kinds.append(rng.pick(TABLETOP_KINDS))
    if cabinet:
        kinds = [rng.pick(TABLETOP_KINDS) for _ in range(n)]
    scene = sample_scene(rng, SIZE_PX, kinds, cabinet)
    if scene is None:
        return None
    plan = plan_motion(task, scene, rng)
    if plan is None:
        return None
    target, ref, instruction, poses = plan
    look = sample_look(rng)
    cam = scene.camera
    k = SUPERSAMPLE
    rend = SceneRenderer(scene_xml(scene, look, rng))
    try:
        tb = rend.body_id(target)
        r0 = rend.render()
        mask_hi = r0["body"] == tb
        min_px = max(12, int(SIZE_PX * SIZE_PX * 0.002))
        if mask_hi.sum() / (k * k) < min_px:
            return None
        cand = np.argwhere(interior(mask_hi))
        if len(cand) < POINTS:
            return None
        pick = rng.g.choice(len(cand), size=POINTS, replace=False)
        ij = cand[np.sort(pick)]
        # Sub-pixel positions at the final resolution and their rendered depth.
        uv0 = np.stack([(ij[:, 1] + 0.5) / k - 0.5, (ij[:, 0] + 0.5) / k - 0.5], 1)
        z0 = r0["depth"][ij[:, 0], ij[:, 1]]
        p_cam = np.stack([(uv0[:, 0] - cam.c) / cam.f * z0, (uv0[:, 1] - cam.c) / cam.f * z0, z0], 1)
        p_world = p_cam @ cam.R.T + cam.eye
        pos0, q0 = poses[0]
        R0 = quat_to_mat(q0)
        p_obj = (p_world - pos0) @ R0  # R0^T (p - t)
        tracks, vis, residuals = [], [], []
        for t, (pos, q) in enumerate(poses):
            pw = p_obj @ quat_to_mat(q).T + pos
            pc = cam.to_cam(pw)
            if pc[:, 2].min() <= 1e-3:
                return None
            uv = np.stack([cam.f * pc[:, 0] / pc[:, 2] + cam.c, cam.f * pc[:, 1] / pc[:, 2] + cam.c], 1)
            if t == 0:
                rt = r0
            else:
                rend.set_pose(target, pos, q)
                rt = rend.render(rgb=False)
            v, res = visible_at(uv, pc[:, 2], rt["body"], rt["depth"], tb, k, SIZE_PX)
            if t > 0:
                residuals.extend(res)
            if t == 0 and not v.all():
                # The query points were drawn on the visible mask: a miss means a geometry mismatch.
                raise RuntimeError(f"{split} episode {index}: {int((~v).sum())} query points fail the visibility test at step 0")
            tracks.append([[r3(a), r3(b)] for a, b in uv])
            vis.append([bool(x) for x in v])
        # Points carried by the motion must land on the rendered surface (a guard against gross
        # errors; --check-camera measures the camera model's agreement with MuJoCo's to sub-pixel).
        if residuals and np.median(np.abs(residuals)) > 0.002:
            raise RuntimeError(f"{split} episode {index}: tracked points lie {np.median(np.abs(residuals)) * 1000:.1f} mm "
                               "(median) off the rendered depth; the camera model disagrees with MuJoCo's")
        last = np.array(tracks[-1])
        inside = ((last >= 0) & (last <= SIZE_PX - 1)).all(axis=1).sum()
        if inside * 2 < POINTS:
            return None
        first = np.array(tracks[0])
        if np.linalg.norm(last - first, axis=1).max() < 2.0:
            return None
        rgb = srgb_average(r0["rgb"], k)
        depth_lo = depth_mm_at_centres(r0["depth"], k)
    finally:
        rend.close()
    # The box of the step-0 mask: a pixel j of the k-times render covers [j/k - 0.5, (j+1)/k - 0.5].
    ys, xs = np.nonzero(mask_hi)
    bbox = [r3(xs.min() / k - 0.5), r3(ys.min() / k - 0.5), r3((xs.max() + 1) / k - 0.5), r3((ys.max() + 1) / k - 0.5)]
    # The oracle arrow as `lilac eval --prompt oracle` computes it: centroids of the written tracks.
    m0, m1 = first.mean(axis=0), last.mean(axis=0)
    wfc = np.eye(4)
    wfc[:3, :3] = cam.R
    wfc[:3, 3] = cam.eye
    tags = {"task": task, "object": scene.objects[target].name, "renderer": f"mujoco-{mujoco.__version__}"}
    if ref is not None:
        tags["reference"] = scene.objects[ref].name
    episode = {
        "format": "robot-flow-episode",
        "version": 1,
        "id": f"mujoco-{split}-{index:06d}",
        "source": "mujoco",
        "instruction": instruction,
        "image": "rgb.png",
        "depth": "depth.png",
        "depth_scale": 0.001,
        "camera": {"width": SIZE_PX, "height": SIZE_PX, "fx": round(cam.f, 6), "fy": round(cam.f, 6),
                   "cx": cam.c, "cy": cam.c},
        "world_from_camera": [[round(float(v), 9) for v in row] for row in wfc],
        "target_bbox": bbox,
        "tracks": tracks,
        "visibility": vis,
        "visual_prompt": {"start": [r3(m0[0]), r3(m0[1])], "end": [r3(m1[0]), r3(m1[1])], "source": "oracle"},
        "visual_prompt_error": "ok",
        "tags": tags,
    }
    return episode, rgb, depth_lo


def depth_mm_at_centres(depth_hi, k):
    """Depth in millimetres at the final pixels' centres from the k-times render: a k x k block's
    centre lies between its 2 x 2 middle samples, averaged where they agree within 5 mm (else the
    nearest surface of the four is taken, so an edge never gets a depth between two surfaces)."""
    h = depth_hi.shape[0] // k
    blk = depth_hi.reshape(h, k, h, k)
    mid = blk[:, k // 2 - 1:k // 2 + 1, :, k // 2 - 1:k // 2 + 1].transpose(0, 2, 1, 3).reshape(h, h, 4)
    spread = mid.max(axis=2) - mid.min(axis=2)
    d = np.where(spread <= 0.005, mid.mean(axis=2), mid.min(axis=2))
    mm = np.round(d * 1000.0)
    mm[(mm <= 0) | (mm > 65535) | ~np.isfinite(mm)] = 0
    return mm.astype(np.uint16)


def generate(seed, split, index):
    rng = Rng(seed, index)
    for _ in range(MAX_ATTEMPTS):
        ep = try_episode(rng, split, index)
        if ep is not None:
            return ep
    raise RuntimeError(f"{split} episode {index}: no valid scene after {MAX_ATTEMPTS} attempts")


def compact_json(obj):
    """Pretty JSON with every innermost array on one line ([x, y] pairs, visibility rows)."""
    text = json.dumps(obj, indent=2)
    out, i = [], 0
    while i < len(text):
        ch = text[i]
        if ch == "[":
            j = i + 1
            while j < len(text) and text[j] not in "[]{\"":
                j += 1
            if j < len(text) and text[j] == "]":
                items = [s.strip() for s in text[i + 1:j].split(",") if s.strip()]
                out.append("[" + ", ".join(items) + "]")
                i = j + 1
                continue
        if ch == '"':
            j = i + 1
            while text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            out.append(text[i:j + 1])
            i = j + 1
            continue
        out.append(ch)
        i += 1
    return "".join(out)


def draw_overlay(rgb, episode, path, scale=4):
    """The image at `scale` x with every track drawn (step 0 green to step H-1 red), for checking."""
    from PIL import ImageDraw
    img = Image.fromarray(rgb).resize((SIZE_PX * scale, SIZE_PX * scale), Image.NEAREST)
    d = ImageDraw.Draw(img)
    tr, vis = episode["tracks"], episode["visibility"]
    H = len(tr)
    for n in range(len(tr[0])):
        for t in range(H - 1):
            a = [(c + 0.5) * scale for c in tr[t][n]]
            b = [(c + 0.5) * scale for c in tr[t + 1][n]]
            d.line([tuple(a), tuple(b)], fill=(255, 255, 255), width=1)
        for t in range(H):
            x, y = [(c + 0.5) * scale for c in tr[t][n]]
            col = (int(255 * t / (H - 1)), int(255 * (1 - t / (H - 1))), 0) if vis[t][n] else (120, 120, 120)
            d.ellipse([x - 2, y - 2, x + 2, y + 2], fill=col)
    bx = [(c + 0.5) * scale for c in episode["target_bbox"]]
    d.rectangle(bx, outline=(255, 255, 0))
    vp = episode["visual_prompt"]
    d.line([tuple((c + 0.5) * scale for c in vp["start"]), tuple((c + 0.5) * scale for c in vp["end"])],
           fill=(255, 0, 0), width=2)
    img.save(path)


def check_camera(trials=5, markers=12, k=8):
    """Projects small spheres at random world points with this script's camera model and compares
    with the centroids of their masks in MuJoCo's segmentation render at k times the resolution.
    Returns the largest error in pixels of the final resolution."""
    errs = []
    for trial in range(trials):
        rng = Rng(999, trial)
        cam = sample_camera(rng, SIZE_PX)
        pts = [np.array([rng.range(-0.3, 0.3), rng.range(-0.25, 0.25), rng.range(0.0, 0.1)]) for _ in range(markers)]
        right, down = cam.R[:, 0], cam.R[:, 1]
        geoms = "".join(f'<geom type="sphere" size="0.0015" pos="{fmt(p)}"/>' for p in pts)
        size = k * SIZE_PX
        xml = (f'<mujoco><statistic extent="2" center="0 0 0"/><visual><global offwidth="{size}" offheight="{size}"/>'
               f'<quality offsamples="0"/><map znear="0.01" zfar="4"/></visual><worldbody>{geoms}'
               f'<camera name="cam" pos="{fmt(cam.eye)}" xyaxes="{fmt(right)} {fmt(-down)}" '
               f'fovy="{math.degrees(cam.fov):.6f}"/></worldbody></mujoco>')
        model = mujoco.MjModel.from_xml_string(xml)
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        try:
            r = mujoco.Renderer(model, size, size)
        except Exception as e:  # noqa: BLE001 - any GL failure gets the same advice
            sys.exit(GL_HELP.format(gl=os.environ.get("MUJOCO_GL"), err=e))
        r.update_scene(data, "cam")
        r.enable_segmentation_rendering()
        seg = r.render()[..., 0]
        r.close()
        for gi, p in enumerate(pts):
            ys, xs = np.nonzero(seg == gi)
            if len(xs) < 3:
                continue
            centroid = np.array([(xs.mean() + 0.5) / k - 0.5, (ys.mean() + 0.5) / k - 0.5])
            errs.append(np.abs(centroid - cam.project(p[None])[0]).max())
    if not errs:
        raise RuntimeError("check-camera: no marker was rendered")
    print(f"check-camera: {len(errs)} markers, projection vs MuJoCo's render: max {max(errs):.3f} px, "
          f"median {float(np.median(errs)):.3f} px at {SIZE_PX} px")
    return max(errs)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", help="output folder (created; an existing Robot Flow set there is replaced)")
    ap.add_argument("--val", type=int, default=200, help="episodes of the val split (default 200)")
    ap.add_argument("--test", type=int, default=300, help="episodes of the test split (default 300)")
    ap.add_argument("--val-seed", type=int, default=VAL_SEED)
    ap.add_argument("--test-seed", type=int, default=TEST_SEED)
    ap.add_argument("--overlay-dir", help="also write track overlays of the first 8 val episodes here")
    ap.add_argument("--check-camera", action="store_true",
                    help="only compare the camera model with MuJoCo's render (markers at known points) and exit")
    args = ap.parse_args()
    if args.check_camera:
        sys.exit(0 if check_camera() < 0.1 else 1)
    if not args.out:
        ap.error("--out is required")
    if args.val < 0 or args.test < 0 or args.val + args.test == 0:
        sys.exit("render-mujoco.py: --val and --test must be >= 0 and not both 0")
    if args.val_seed == args.test_seed:
        sys.exit("render-mujoco.py: --val-seed and --test-seed must differ")
    out = os.path.abspath(args.out)
    if os.path.exists(out) and os.listdir(out):
        if not os.path.isfile(os.path.join(out, "dataset.json")):
            sys.exit(f"render-mujoco.py: {out} is not empty and is not a Robot Flow set; refusing to write into it")
        shutil.rmtree(os.path.join(out, "episodes"), ignore_errors=True)
        os.remove(os.path.join(out, "dataset.json"))
    os.makedirs(os.path.join(out, "episodes"), exist_ok=True)
    if args.overlay_dir:
        os.makedirs(args.overlay_dir, exist_ok=True)
    splits = {"val": [], "test": []}
    total = args.val + args.test
    done, t0 = 0, time.time()
    for split, count, seed in [("val", args.val, args.val_seed), ("test", args.test, args.test_seed)]:
        for i in range(count):
            episode, rgb, depth = generate(seed, split, i)
            d = os.path.join(out, "episodes", episode["id"])
            os.makedirs(d, exist_ok=True)
            with open(os.path.join(d, "episode.json"), "w") as f:
                f.write(compact_json(episode) + "\n")
            Image.fromarray(rgb, "RGB").save(os.path.join(d, "rgb.png"))
            Image.fromarray(depth).save(os.path.join(d, "depth.png"))
            if args.overlay_dir and split == "val" and i < 8:
                draw_overlay(rgb, episode, os.path.join(args.overlay_dir, f"{episode['id']}.png"))
            splits[split].append(episode["id"])
            done += 1
            if done % 10 == 0 or done == total:
                rate = done / max(time.time() - t0, 1e-9)
                print(f"\r{done}/{total} episodes, {rate:.2f} episodes/s", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    index = {"format": "robot-flow", "version": 1, "horizon": HORIZON, "splits": splits}
    with open(os.path.join(out, "dataset.json"), "w") as f:
        json.dump(index, f, indent=2)
        f.write("\n")
    elapsed = time.time() - t0
    print(f"wrote {total} episodes (val {args.val}, seed {args.val_seed}; test {args.test}, seed {args.test_seed}) "
          f"to {out} in {elapsed:.0f} s ({total / elapsed:.2f} episodes/s)")


if __name__ == "__main__":
    main()
