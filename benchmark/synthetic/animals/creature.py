"""Procedural creatures: the renderer's generic pretraining corpus, never one of the benchmark's animals.

The paper fine-tunes backbones pretrained on generic images (ImageNet DINO, MAE, SAM) that never saw a pose
label of the animal they are fine-tuned on. This preset is that corpus in miniature: every session draws a
new creature, so a backbone pretrained on it with keypoint heatmaps learns what articulated bodies, limbs
and their joints look like without ever seeing a fly, a mouse or a bird.

Units are millimetres; world z up, ground z = 0. One creature per session, drawn from the session's
random stream:

* a body ellipsoid (length 30-90 mm, random girth), a head on a neck of random length and pose;
* 2 to 6 legs (1 to 3 pairs) on the body, each a two-segment chain of random lengths walking in a gait
  of random frequency; the leg slots it does not use carry appendages instead (antennae, horns, fins)
  that wave freely, so every keypoint slot is on the body in every frame;
* a tail chain of random length (0-1.5 body lengths) and curl;
* random albedo per part, striped or spotted textures of random amplitude and frequency;
* a random walk on the ground with turns, bobbing, and bouts of rest.

The rig is drawn per dataset seed: ``n_cameras`` cameras at random azimuths, elevations (10-70°),
distances and rolls around the creature's range, with random radial distortion. 18 keypoints:
``head``, ``snout``, ``neck``, ``body_front``, ``body_back``, ``tail_mid``, ``tail_tip``, then per limb slot
``limb<i>_mid`` (knee, or an appendage's middle) and ``limb<i>_tip`` (foot or appendage tip) for slots 0-4
and the tip alone for slot 5.
"""

from __future__ import annotations

import colorsys
from typing import NamedTuple

import numpy as np
from jaxtyping import Float

from benchmark.synthetic.motion import Signal, activity_gate, gait_phase, smooth_noise
from benchmark.synthetic.presets import SynthConfig
from benchmark.synthetic.primitives import Scene
from benchmark.synthetic.render import Backdrop, room_backdrop
from benchmark.synthetic.rigs import aimed_cameras, ring_positions
from benchmark.synthetic.skeleton import BodyFrame, SceneBuilder, rot_y, rot_z, two_link_ik, unit

__all__ = ["VERSION", "KEYPOINTS", "VIEWS", "LIGHTING", "BACKGROUND", "make_rig", "make_backdrop", "make_scene"]

VERSION = 1
N_SLOTS = 6
KEYPOINTS = [
    "head", "snout", "neck", "body_front", "body_back", "tail_mid", "tail_tip",
    *(f"limb{i}_{part}" for i in range(N_SLOTS) for part in ("mid", "tip") if (i, part) != (N_SLOTS - 1, "mid")),
]  # fmt: skip
VIEWS = ["view1", "view2", "view3", "view4", "view5", "view6"]
LIGHTING = {"ambient": 0.4, "diffuse": 0.7, "gain_drift": 0.1}
BACKGROUND = {"brightness": 0.4, "contrast": 0.35}

RIG_DEFAULTS = {"distance": [450.0, 700.0], "elevation_deg": [10.0, 70.0], "extent": 240.0, "roll_deg": 15.0}
MOTION_DEFAULTS = {"range_mm": 40.0, "freq_hz": [1.0, 4.0]}


def make_rig(cfg: SynthConfig, rng: np.random.Generator) -> list:
    """Cameras at random azimuths, elevations and distances around the creature's range, aimed near its centre."""
    p = {**RIG_DEFAULTS, **cfg.rig}
    n = cfg.n_views
    azimuth = rng.uniform(0.0, 360.0) + 360.0 * np.arange(n) / n + rng.uniform(-25.0, 25.0, n)
    elevation = rng.uniform(*p["elevation_deg"], n)
    target = np.array([0.0, 0.0, 25.0])
    positions = np.concatenate(
        [ring_positions(target, rng.uniform(*p["distance"]), [a], [e]) for a, e in zip(azimuth, elevation)]
    )
    return aimed_cameras(
        cfg, positions, target, rng, jitter_default=0.3, aim_std=10.0, roll_deg=p["roll_deg"], extent=p["extent"]
    )


def make_backdrop(cfg: SynthConfig, rng: np.random.Generator) -> Backdrop:
    """A room of a random colour with random wall waves and floor tiles."""
    color = colorsys.hsv_to_rgb(rng.uniform(), rng.uniform(0.0, 0.5), rng.uniform(0.6, 1.0))
    return room_backdrop(
        rng,
        {**BACKGROUND, **cfg.background},
        lo=(-1500.0, -1500.0, 0.0),
        hi=(1500.0, 1500.0, 1500.0),
        color=color,
        wave_scale=rng.uniform(0.01, 0.05),
        tile_amp=rng.uniform(0.0, 0.2),
        tile_size=rng.uniform(20.0, 120.0),
    )


def _color(rng: np.random.Generator) -> tuple[float, float, float]:
    return colorsys.hsv_to_rgb(rng.uniform(), rng.uniform(0.1, 0.9), rng.uniform(0.25, 0.95))


def make_scene(cfg: SynthConfig, rng: np.random.Generator, n_frames: int) -> Scene:
    """A new creature and its motion over ``n_frames`` frames (everything drawn from ``rng``)."""
    m = {**MOTION_DEFAULTS, **cfg.motion}
    fps = cfg.fps
    shape = _draw_shape(rng)
    b = SceneBuilder(n_frames)
    body, walk = _walk(rng, n_frames, fps, m, shape)
    body_handle = _add_body(b, rng, shape, body)
    head = _add_head(b, rng, shape, body, body_handle, fps)
    _add_tail(b, rng, shape, body, fps)
    for slot in range(N_SLOTS):  # legs first (pairs along the body), appendages in the rest
        side = 1.0 if slot % 2 == 0 else -1.0
        if slot < shape.n_legs:
            joints = _leg(rng, shape, body, walk, slot, side)
        else:
            joints = _appendage(rng, shape, body, head, side, fps)
        _add_limb(b, rng, shape, slot, joints)
    return b.build(cfg.keypoints or KEYPOINTS)


class Shape(NamedTuple):
    """The creature's build, drawn once per session: body length, the body ellipsoid's semi-axes, how many legs
    and how long, and the colours of body, limbs (neck and tail too) and head."""

    length: float
    axes: tuple[float, float, float]
    n_legs: int
    leg_len: float
    body_color: tuple[float, float, float]
    limb_color: tuple[float, float, float]
    head_color: tuple[float, float, float]

    @property
    def height(self) -> float:
        """Height of the body's centre above the ground when it stands."""
        return 0.8 * self.leg_len + self.axes[2] * 0.5


def _draw_shape(rng: np.random.Generator) -> Shape:
    """Body length 30-90 mm, random girth, 2, 4 or 6 legs of 0.25-0.6 body lengths, random colours."""
    length = rng.uniform(30.0, 90.0)
    axes = (0.5 * length, rng.uniform(0.12, 0.3) * length, rng.uniform(0.12, 0.3) * length)
    n_legs = 2 * int(rng.integers(1, 4))
    leg_len = rng.uniform(0.25, 0.6) * length
    body_color, limb_color, head_color = _color(rng), _color(rng), _color(rng)
    return Shape(length, axes, n_legs, leg_len, body_color, limb_color, head_color)


class Walk(NamedTuple):
    """What the legs follow in each frame: the point on the ground under the body, its heading (yaw), the step
    phase and the activity gate (0 resting, 1 walking)."""

    ground: Float[np.ndarray, "time 3"]
    yaw: Signal
    phase: Signal
    active: Signal


def _walk(rng: np.random.Generator, n_frames: int, fps: float, m: dict, shape: Shape) -> tuple[BodyFrame, Walk]:
    """Where it goes: a bounded random walk with turns, rest bouts and bobbing; the body's frame and the walk."""
    T = n_frames
    active = activity_gate(rng, T, mean_bout=1.0 * fps, p_active=0.7, ramp=0.2 * fps)
    drift = smooth_noise(rng, T, 6, 0.8 * fps)
    ground = np.stack([m["range_mm"] * np.tanh(drift[:, 0]), m["range_mm"] * np.tanh(drift[:, 1]), np.zeros(T)], -1)
    yaw = rng.uniform(-np.pi, np.pi) + 1.5 * drift[:, 2]
    phase = gait_phase(rng, T, fps, tuple(m["freq_hz"]), speed=0.2 + 0.8 * active)
    pitch = 0.15 * drift[:, 3]
    rotation = rot_z(yaw) @ rot_y(pitch)
    bob = shape.height + 0.05 * shape.length * active * np.sin(2 * phase)
    center = ground + np.stack([np.zeros(T), np.zeros(T), bob], -1)
    return BodyFrame(center, rotation), Walk(ground, yaw, phase, active)


def _add_body(b: SceneBuilder, rng: np.random.Generator, shape: Shape, body: BodyFrame) -> tuple:
    """The body ellipsoid with a random striped or spotted texture, and its keypoints; returns its handle."""
    axes = shape.axes
    handle = b.ellipsoid(body.center, body.rotation, axes, shape.body_color, kind=int(rng.integers(0, 2)),
                         amp=rng.uniform(0, 0.4), freq=rng.uniform(1.0, 8.0))  # fmt: skip
    b.keypoint("body_front", body.point([0.8 * axes[0], 0.0, 0.3 * axes[2]]), 2.0, (handle,))
    b.keypoint("body_back", body.point([-0.8 * axes[0], 0.0, 0.3 * axes[2]]), 2.0, (handle,))
    return handle


def _add_head(
    b: SceneBuilder, rng: np.random.Generator, shape: Shape, body: BodyFrame, body_handle: tuple, fps: float
) -> BodyFrame:
    """A head of random size and snout on a neck of random length that looks around; ``neck``, ``head`` and
    ``snout``. Returns the head's frame (its centre, turned with the neck)."""
    T, length, axes = b.n_frames, shape.length, shape.axes
    neck_len = rng.uniform(0.1, 0.5) * length
    head_r = rng.uniform(0.1, 0.22) * length
    look = smooth_noise(rng, T, 2, 0.4 * fps)
    neck_rot = body.rotation @ rot_z(0.5 * np.tanh(look[:, 0])) @ rot_y(-rng.uniform(0.0, 0.8) + 0.3 * look[:, 1])
    neck_a = body.point([0.85 * axes[0], 0.0, 0.2 * axes[2]])
    neck_b = neck_a + np.einsum("tij,j->ti", neck_rot, [neck_len, 0.0, 0.0])
    neck = b.capsule(neck_a, neck_b, rng.uniform(0.3, 0.6) * head_r, shape.limb_color)
    head_c = neck_b + np.einsum("tij,j->ti", neck_rot, [0.6 * head_r, 0.0, 0.0])
    head = b.ellipsoid(head_c, neck_rot, (head_r * rng.uniform(1.0, 1.8), head_r, head_r), shape.head_color)
    snout_len = rng.uniform(0.3, 1.2) * head_r
    snout_b = head_c + np.einsum("tij,j->ti", neck_rot, [head_r + snout_len, 0.0, -0.2 * head_r])
    snout = b.capsule(head_c, snout_b, rng.uniform(0.2, 0.5) * head_r, shape.head_color)
    b.keypoint("neck", neck_a, 2.0, (neck, body_handle))
    b.keypoint("head", head_c, 2.0, (head, neck, snout))
    b.keypoint("snout", snout_b, 1.5, (snout, head))
    return BodyFrame(head_c, neck_rot)


def _add_tail(b: SceneBuilder, rng: np.random.Generator, shape: Shape, body: BodyFrame, fps: float) -> None:
    """A tail of 0-1.5 body lengths with a random curl and lift that swings; ``tail_mid`` and ``tail_tip``."""
    T, length = b.n_frames, shape.length
    tail_len = rng.uniform(0.0, 1.5) * length
    n_seg = 6
    swing = smooth_noise(rng, T, 2, 0.3 * fps)
    curl, lift = rng.uniform(-0.3, 0.3), rng.uniform(-0.4, 0.6)
    points = [body.point([-0.9 * shape.axes[0], 0.0, 0.0])]
    for i in range(n_seg):
        local = rot_z(np.pi + (curl + 0.3 * swing[:, 0]) * (i + 1)) @ rot_y(-lift - 0.2 * swing[:, 1] * (i + 1) / n_seg)
        step = np.einsum("tij,tjk,k->ti", body.rotation, local, [max(tail_len, 2.0) / n_seg, 0.0, 0.0])
        points.append(points[-1] + step)
    tail = b.chain(points, np.linspace(0.12, 0.04, n_seg) * length + 0.5, shape.limb_color)
    b.keypoint("tail_mid", points[n_seg // 2], 1.5, tuple(tail))
    b.keypoint("tail_tip", points[-1], 1.5, tuple(tail[-2:]))


def _add_limb(b: SceneBuilder, rng: np.random.Generator, shape: Shape, slot: int, joints: tuple) -> None:
    """Limb slot ``slot`` through its ``(root, mid, tip)`` joints: two segments of random thickness and stripes,
    and the slot's ``limb<slot>_mid`` and ``limb<slot>_tip`` keypoints."""
    root, knee, foot = joints
    radius = rng.uniform(0.03, 0.08) * shape.length + 0.7
    upper, lower = b.chain([root, knee, foot], [radius, 0.8 * radius], shape.limb_color,
                           stripe_amp=rng.uniform(0.0, 0.4), stripe_freq=rng.uniform(0.5, 4.0))  # fmt: skip
    points_of = {"mid": (knee, (upper, lower)), "tip": (foot, (lower,))}
    for name in [f"limb{slot}_{p}" for p in ("mid", "tip") if f"limb{slot}_{p}" in KEYPOINTS]:
        position, owners = points_of[name.rsplit("_", 1)[1]]
        b.keypoint(name, position, 1.5, owners)


def _leg(
    rng: np.random.Generator, shape: Shape, body: BodyFrame, walk: Walk, slot: int, side: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hip, knee and foot of a walking leg: the foot steps on the ground in the gait (the legs of a pair out of
    phase), the knee bends outwards and up (two segments of random lengths)."""
    T, axes, leg_len, n_legs = walk.phase.shape[0], shape.axes, shape.leg_len, shape.n_legs
    pair = slot // 2
    x = axes[0] * (0.6 - 1.2 * pair / max(n_legs // 2 - 1, 1)) if n_legs > 2 else 0.0
    root = body.point([x, 0.8 * axes[1] * side, -0.5 * axes[2]])
    phi = walk.phase + (np.pi * (slot % 2) + 0.5 * np.pi * pair)
    stride = 0.4 * leg_len * walk.active
    foot_local = np.stack(
        [x + stride * np.cos(phi), np.full(T, (0.8 * axes[1] + 0.3 * leg_len) * side), np.zeros(T)], -1
    )
    foot = walk.ground + np.einsum("tij,tj->ti", rot_z(walk.yaw), foot_local)
    foot[:, 2] = 0.1 * leg_len * walk.active * np.maximum(0.0, -np.sin(phi)) ** 2 + 2.0
    l1, l2 = leg_len * rng.uniform(0.4, 0.6), leg_len * rng.uniform(0.5, 0.7)
    knee = two_link_ik(root, foot, l1, l2, np.broadcast_to([0.0, side, 1.0], (T, 3)))
    foot = knee + l2 * unit(foot - knee)
    return root, knee, foot


def _appendage(
    rng: np.random.Generator, shape: Shape, body: BodyFrame, head: BodyFrame, side: float, fps: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Root, middle and tip of an appendage (antenna, horn, fin) on the head or the back, waving freely."""
    T, axes = body.center.shape[0], shape.axes
    on_head = rng.random() < 0.5
    base = head.center if on_head else body.point([rng.uniform(-0.5, 0.5) * axes[0], 0.0, 0.8 * axes[2]])
    wave = smooth_noise(rng, T, 2, rng.uniform(0.1, 0.5) * fps)
    ap_len = rng.uniform(0.2, 0.6) * shape.length
    frame = (head.rotation if on_head else body.rotation) @ rot_z(side * rng.uniform(0.3, 1.2) + 0.3 * wave[:, 0])
    frame = frame @ rot_y(-rng.uniform(0.3, 1.3) + 0.3 * wave[:, 1])
    knee = base + np.einsum("tij,j->ti", frame, [0.5 * ap_len, 0.0, 0.0])
    bend = frame @ rot_y(-0.5 * wave[:, 1] - rng.uniform(-0.5, 0.5))
    foot = knee + np.einsum("tij,j->ti", bend, [0.5 * ap_len, 0.0, 0.0])
    return base, knee, foot
