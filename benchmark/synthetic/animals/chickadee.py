"""Chickadee-like preset: a freely moving bird in a large arena, six calibrated wide-angle cameras.

Units are millimetres; world z up, arena floor z = 0 spanning ``|x|, |y| <= 600``. Six cameras stand
around the arena, looking down at its center through lenses with strong barrel distortion; the bird
covers a small part of a frame, so labeled frames are crops around it (`make_dataset` cuts them) while
videos stay full-frame. 18 keypoints on head, body, wings, tail and feet (left and right look alike).

Behaviour: the bird stands, turns its head (fast turns), pecks, hops (fast smooth steps of 4-15 cm
with a jump) and now and then flies to another place in the arena, sometimes close to the walls and so
to the edges of some cameras' frames; wings flap during flights and hops.
"""

from __future__ import annotations

import numpy as np

from benchmark.synthetic.motion import fast_events, smooth_noise, smoothstep
from benchmark.synthetic.presets import SynthConfig
from benchmark.synthetic.primitives import Scene
from benchmark.synthetic.render import Backdrop, room_backdrop
from benchmark.synthetic.rigs import aimed_cameras, ring_positions
from benchmark.synthetic.skeleton import BodyFrame, SceneBuilder, rot_x, rot_y, rot_z, surface_point

VERSION = 1
KEYPOINTS = [
    "beak_tip", "beak_base", "head_top", "head_back", "left_eye", "right_eye", "throat", "breast", "belly",
    "back", "left_shoulder", "right_shoulder", "left_wing_tip", "right_wing_tip", "tail_base", "tail_tip",
    "left_foot", "right_foot",
]  # fmt: skip
VIEWS = ["cam1", "cam2", "cam3", "cam4", "cam5", "cam6"]
LIGHTING = {"ambient": 0.4, "diffuse": 0.7, "gain_drift": 0.1}
BACKGROUND = {"brightness": 0.5, "contrast": 0.25}  # config synthetic.background overrides

ARENA = 600.0
BODY_AXES = (40.0, 24.0, 25.0)
HEAD_R = 15.0
WING_AXES = (38.0, 4.0, 15.0)
TAIL_AXES = (32.0, 12.0, 2.5)
CAP_AXES = (14.0, 13.5, 10.0)
GRAY, DARK, WHITE, BUFF = (0.55, 0.56, 0.58), (0.1, 0.1, 0.11), (0.88, 0.88, 0.86), (0.8, 0.74, 0.62)

RIG_DEFAULTS = {
    "distance": 1300.0,  # horizontal distance of the cameras from the arena center
    "height": 600.0,
    "extent": 1000.0,  # world extent at the target spanned by the frame's shorter side
    "target": [0.0, 0.0, 80.0],
    "azimuth_offset_deg": 15.0,
    "jitter_deg": 8.0,
    "roll_deg": 4.0,
}
MOTION_DEFAULTS = {"hop_rate_hz": 0.8, "flight_rate_hz": 0.12, "head_turn_rate_hz": 1.0, "perch_height": [150.0, 320.0]}
# the room around the rig (render.room_backdrop): corners, wall tint, wave and tile scales
ROOM = {"lo": (-2000.0, -2000.0, 0.0), "hi": (2000.0, 2000.0, 2000.0), "color": (0.85, 0.82, 0.76),
        "wave_scale": 0.012, "tile_amp": 0.08, "tile_size": 150.0, "floor_half": ARENA, "floor_gain": 1.35}  # fmt: skip


def make_rig(cfg: SynthConfig, rng: np.random.Generator) -> list:
    """Cameras on a ring above the arena walls, aimed at its center, with strong radial distortion."""
    p = {**RIG_DEFAULTS, **cfg.rig}
    n = cfg.n_views
    azimuth = p["azimuth_offset_deg"] + 360.0 * np.arange(n) / n + rng.uniform(-1, 1, n) * p["jitter_deg"]
    target = np.asarray(p["target"], dtype=float)
    radius = np.hypot(p["distance"], p["height"] - target[2])
    elevation = np.rad2deg(np.arctan2(p["height"] - target[2], p["distance"])) + rng.uniform(-3, 3, n)
    positions = ring_positions(target, radius, azimuth, elevation)
    return aimed_cameras(
        cfg, positions, target, rng, jitter_default=0.15, aim_std=30.0, roll_deg=p["roll_deg"], extent=p["extent"]
    )


def make_backdrop(cfg: SynthConfig, rng: np.random.Generator) -> Backdrop:
    """The room; its floor (the arena) has large tiles and smooth stains."""
    return room_backdrop(rng, {**BACKGROUND, **cfg.background}, **ROOM)


def _trajectory(rng: np.random.Generator, n_frames: int, fps: float, m: dict):
    """Ground position (T, 2), height (T,), heading (T,) and an airborne gate (T,) built from smooth steps."""
    frames = np.arange(n_frames)
    pos = np.tile(rng.uniform(-0.6, 0.6, 2) * ARENA, (n_frames, 1))
    height = np.zeros(n_frames)
    heading = np.full(n_frames, rng.uniform(-np.pi, np.pi))
    airborne = np.zeros(n_frames)
    current, cur_h, cur_yaw = pos[0].copy(), 0.0, heading[0]
    t = rng.exponential(fps / m["hop_rate_hz"])
    while t < n_frames:
        if rng.random() < m["flight_rate_hz"] / (m["hop_rate_hz"] + m["flight_rate_hz"]):
            target = rng.uniform(-0.9, 0.9, 2) * ARENA  # anywhere, also by the walls
            new_h = rng.uniform(*m["perch_height"]) if rng.random() < 0.4 else 0.0
            duration = rng.uniform(0.4, 0.8) * fps
        else:
            direction = cur_yaw + rng.normal(0, 0.8)
            step = rng.uniform(40.0, 150.0) * np.array([np.cos(direction), np.sin(direction)])
            target = np.clip(current + step, -0.95 * ARENA, 0.95 * ARENA)
            new_h = cur_h
            duration = rng.uniform(0.12, 0.2) * fps
        move = target - current
        new_yaw = np.arctan2(move[1], move[0]) if np.linalg.norm(move) > 1 else cur_yaw
        new_yaw = cur_yaw + np.angle(np.exp(1j * (new_yaw - cur_yaw)))  # shortest turn
        ramp = smoothstep((frames - t) / duration)
        turn = smoothstep((frames - t + 0.3 * duration) / (0.6 * duration))
        pos += ramp[:, None] * move
        height += ramp * (new_h - cur_h)
        heading += turn * (new_yaw - cur_yaw)
        s = (frames - t) / duration
        inside = (s > 0) & (s < 1)
        airborne += np.where(inside, np.sin(np.pi * np.clip(s, 0, 1)), 0.0)
        current, cur_h, cur_yaw = target, new_h, new_yaw
        t += duration + rng.exponential(fps / m["hop_rate_hz"])
    return pos, height, heading, np.clip(airborne, 0.0, 1.0)


def make_scene(cfg: SynthConfig, rng: np.random.Generator, n_frames: int) -> Scene:
    """Primitives and keypoints of one session of ``n_frames`` frames."""
    m = {**MOTION_DEFAULTS, **cfg.motion}
    fps, T = cfg.fps, n_frames
    pos, height, heading, air = _trajectory(rng, T, fps, m)
    jump = 30.0 * air + height
    ground = np.concatenate([pos, np.zeros((T, 1))], axis=-1)
    drift = smooth_noise(rng, T, 4, 0.5 * fps)
    yaw = heading + 0.1 * drift[:, 0]
    pitch = -0.35 + 0.08 * drift[:, 1] + 0.25 * air  # body tilted tail-down; level in flight
    body_rot = rot_z(yaw) @ rot_y(pitch)
    body_c = ground + np.stack([np.zeros(T), np.zeros(T), 45.0 + jump], axis=-1)
    body = BodyFrame(body_c, body_rot)
    b = SceneBuilder(T)
    b.ellipsoid(body_c, body_rot, BODY_AXES, GRAY, kind=0, amp=0.12, freq=1.5)
    head_turn = (
        0.9 * np.tanh(smooth_noise(rng, T, 1, 0.6 * fps)[:, 0])
        + 0.7 * fast_events(rng, T, m["head_turn_rate_hz"] / fps, 0.12 * fps, 1)[:, 0]
    )
    peck = np.abs(fast_events(rng, T, 0.3 / fps, 0.25 * fps, 1)[:, 0])
    head_rot = rot_z(yaw + head_turn) @ rot_y(0.2 * drift[:, 2] + 0.9 * np.minimum(peck, 1.0))
    neck = body.point([28.0, 0.0, 12.0])
    head_c = neck + np.einsum("tij,j->ti", head_rot, [8.0, 0.0, 10.0])
    b.ellipsoid(head_c, head_rot, (HEAD_R,) * 3, WHITE)
    cap_c = head_c + np.einsum("tij,j->ti", head_rot, [0.0, 0.0, 6.0])
    b.ellipsoid(cap_c, head_rot, CAP_AXES, DARK)
    bib_c = head_c + np.einsum("tij,j->ti", head_rot, [4.0, 0.0, -9.0])
    b.ellipsoid(bib_c, head_rot, (9.0, 8.0, 7.0), DARK)
    beak_a = head_c + np.einsum("tij,j->ti", head_rot, [13.0, 0.0, -1.0])
    beak_b = head_c + np.einsum("tij,j->ti", head_rot, [25.0, 0.0, -3.0])
    beak = b.capsule(beak_a, beak_b, 2.4, (0.15, 0.14, 0.13))
    b.keypoint("beak_tip", beak_b, 2.0, (beak,))
    b.keypoint("beak_base", beak_a, 2.5, (beak,))
    head_axes = (HEAD_R,) * 3
    b.keypoint("head_top", surface_point(cap_c, head_rot, CAP_AXES, (0.2, 0.0, 1.0), lift=0.3), 2.0)
    b.keypoint("head_back", surface_point(head_c, head_rot, head_axes, (-1.0, 0.0, 0.3), lift=0.3), 2.0)
    for side, label in ((1.0, "left"), (-1.0, "right")):
        b.keypoint(f"{label}_eye", surface_point(head_c, head_rot, head_axes, (0.55, 0.75 * side, 0.35), lift=0.3), 1.5)
    b.keypoint("throat", surface_point(bib_c, head_rot, (9.0, 8.0, 7.0), (0.4, 0.0, -1.0), lift=0.3), 2.0)
    b.keypoint("breast", surface_point(body_c, body_rot, BODY_AXES, (1.0, 0.0, -0.35), lift=0.3), 2.5)
    b.keypoint("belly", surface_point(body_c, body_rot, BODY_AXES, (0.1, 0.0, -1.0), lift=0.3), 2.5)
    b.keypoint("back", surface_point(body_c, body_rot, BODY_AXES, (-0.1, 0.0, 1.0), lift=0.3), 2.5)

    flap_phase = 2 * np.pi * np.cumsum(np.full(T, 7.5)) / fps
    flap = air * (0.6 + 0.6 * np.sin(flap_phase))  # wings out during hops and flights
    for side, label in ((1.0, "left"), (-1.0, "right")):
        shoulder = body.point([22.0, 18.0 * side, 10.0])
        wing_rot = body_rot @ rot_x(-side * (0.1 + 1.3 * flap)) @ rot_z(side * 0.08)
        wing_c = shoulder + np.einsum("tij,j->ti", wing_rot, [-30.0, 2.0 * side, -4.0])
        b.ellipsoid(wing_c, wing_rot, WING_AXES, (0.34, 0.35, 0.37), kind=0, amp=0.25, freq=2.5)
        b.keypoint(f"{label}_shoulder", surface_point(wing_c, wing_rot, WING_AXES, (0.85, 0.8 * side, 0.4), 0.3), 2.5)
        b.keypoint(f"{label}_wing_tip", surface_point(wing_c, wing_rot, WING_AXES, (-1.0, 0.0, -0.05), 0.3), 2.0)

    tail_rot = body_rot @ rot_y(0.15 + 0.1 * drift[:, 3] - 0.3 * air)
    tail_root = body.point([-34.0, 0.0, -4.0])
    tail_c = tail_root + np.einsum("tij,j->ti", tail_rot, [-TAIL_AXES[0] + 4.0, 0.0, 0.0])
    b.ellipsoid(tail_c, tail_rot, TAIL_AXES, (0.3, 0.31, 0.33), kind=0, amp=0.15, freq=3.0)
    b.keypoint("tail_base", surface_point(body_c, body_rot, BODY_AXES, (-1.0, 0.0, 0.1), lift=0.3), 2.5)
    b.keypoint("tail_tip", surface_point(tail_c, tail_rot, TAIL_AXES, (-1.0, 0.0, 0.0), 0.3), 2.0)

    for side, label in ((1.0, "left"), (-1.0, "right")):
        hip = body.point([0.0, 9.0 * side, -20.0])
        foot = ground + np.stack([np.zeros(T), np.zeros(T), height + 20.0 * air], axis=-1)
        foot += np.einsum("tij,j->ti", rot_z(yaw), [4.0, 9.0 * side, 2.0])
        leg = b.capsule(hip, foot, 2.0, (0.28, 0.27, 0.3))
        b.keypoint(f"{label}_foot", foot, 2.0, (leg,))
    return b.build(cfg.keypoints or KEYPOINTS)
