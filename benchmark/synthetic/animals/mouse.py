"""Treadmill-mouse-like preset: a head-fixed mouse running on a treadmill, seen from the side and from below.

Units are millimetres; world x forward (the mouse's nose), y left, z up, treadmill floor at z = 0. Two
distant cameras (about 1.1 m, long focal length, negligible distortion) look at it nearly orthogonally:
``top`` from the side (the mouse's right, head to the right of the image) and ``bot`` from below through
the transparent floor, as the mirror gives in the real setup. The uncalibrated preset: its rig is used
for ground truth but no calibration file is written.

Seven keypoints as in the real data: the four paws (``paw1LH`` left hind, ``paw2LF``, ``paw3RF``,
``paw4RH``), ``tailBase``, ``tailMid`` and ``nose``. A trotting gait (LF with RH against RF with LH) at
3-7 Hz with pauses; the body bobs and sways, the tail swings; occasional fast paw and tail flicks. The
treadmill's rim stands between the side camera and the paws (stance paws hide behind it) and an obstacle
bar passes under the mouse now and then.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from benchmark.synthetic.motion import Signal, activity_gate, fast_events, gait_phase, smooth_noise
from benchmark.synthetic.presets import SynthConfig
from benchmark.synthetic.primitives import Scene
from benchmark.synthetic.render import Backdrop, room_backdrop
from benchmark.synthetic.rigs import distortion_vector, make_camera
from benchmark.synthetic.skeleton import BodyFrame, SceneBuilder, rot_x, rot_y, rot_z, surface_point, two_link_ik, unit

VERSION = 1
KEYPOINTS = ["paw1LH", "paw2LF", "paw3RF", "paw4RH", "tailBase", "tailMid", "nose"]
VIEWS = ["top", "bot"]
LIGHTING = {"ambient": 0.4, "diffuse": 0.7, "gain_drift": 0.08}
BACKGROUND = {"brightness": 0.18, "contrast": 0.3}  # config synthetic.background overrides

BODY_AXES = (38.0, 16.0, 14.0)
HEAD_AXES = (17.0, 10.5, 9.0)
FUR = (0.62, 0.6, 0.58)
SKIN = (0.78, 0.64, 0.6)
# paw name -> (side +1 left, front?, gait group phase)
PAWS = {
    "paw1LH": (1.0, False, np.pi),
    "paw2LF": (1.0, True, 0.0),
    "paw3RF": (-1.0, True, np.pi),
    "paw4RH": (-1.0, False, 0.0),
}

RIG_DEFAULTS = {
    "distance": 1100.0,
    "extent": 85.0,
    "target": [-15.0, 0.0, 18.0],
    "jitter_deg": 2.0,
}
MOTION_DEFAULTS = {"freq_hz": [3.0, 7.0], "stride": 28.0, "lift": 8.0, "flick_rate_hz": 0.3, "obstacle_rate_hz": 0.25}
# the room around the rig (render.room_backdrop): corners, wall tint, wave and tile scales
ROOM = {"lo": (-400.0, -400.0, -1500.0), "hi": (400.0, 1500.0, 400.0), "color": (1.0, 1.0, 1.0), "wave_scale": 0.03,
        "tile_amp": 0.12, "tile_size": 9.0}  # fmt: skip


def make_rig(cfg: SynthConfig, rng: np.random.Generator) -> list:
    """Side camera (first view) and bottom camera (second view); more views are placed around the side."""
    p = {**RIG_DEFAULTS, **cfg.rig}
    target = np.asarray(p["target"], dtype=float)
    jitter = np.deg2rad(p["jitter_deg"])
    base = distortion_vector(cfg.distortion)
    cameras = []
    for i, name in enumerate(cfg.views):
        if i == 1:
            direction, up = np.array([0.0, 0.0, -1.0]), np.array([0.0, -1.0, 0.0])
        else:
            az = -np.pi / 2 + (0 if i == 0 else np.pi * (i - 1) / max(cfg.n_views - 2, 1))
            direction, up = np.array([np.cos(az), np.sin(az), 0.0]), np.array([0.0, 0.0, 1.0])
        tilt = rot_z(rng.normal(0, jitter)) @ rot_y(rng.normal(0, jitter)) @ rot_x(rng.normal(0, jitter))
        position = target + p["distance"] * (tilt @ direction)
        dist = base * (1 + 0.2 * rng.standard_normal(5))
        cameras.append(make_camera(name, position, target, up, cfg.frame_size[::-1], p["extent"], dist=dist, roll=0.0))
    return cameras


def make_backdrop(cfg: SynthConfig, rng: np.random.Generator) -> Backdrop:
    """A dark room (infrared-lit rigs look like this)."""
    return room_backdrop(rng, {**BACKGROUND, **cfg.background}, **ROOM)


def _obstacle_x(rng: np.random.Generator, n_frames: int, fps: float, rate_hz: float) -> np.ndarray:
    """Obstacle bar position along x: enters at the front, travels back with the belt, then parks far away."""
    x = np.full(n_frames, 2000.0)
    t = int(rng.exponential(fps / rate_hz))
    while t < n_frames:
        speed = rng.uniform(150.0, 300.0) / fps  # mm per frame
        length = int(260.0 / speed)
        frames = np.arange(t, min(t + length, n_frames))
        x[frames] = 110.0 - speed * (frames - t)
        t += length + int(rng.exponential(fps / rate_hz))
    return x


class Gait(NamedTuple):
    """The trot in each frame: walking speed (0.15 at rest, 1 running) and step phase (rad)."""

    speed: Signal
    phase: Signal


def make_scene(cfg: SynthConfig, rng: np.random.Generator, n_frames: int) -> Scene:
    """Primitives and keypoints of one session of ``n_frames`` frames."""
    return build_scene(cfg, rng, n_frames, MOTION_DEFAULTS, roam=False)


def build_scene(cfg: SynthConfig, rng: np.random.Generator, n_frames: int, defaults: dict, roam: bool) -> Scene:
    """The mouse of one session; with ``roam`` (version 2) the whole mouse also moves along the treadmill.

    Roaming: the body, head, legs and tail move together by a slow forward/backward drift along the belt
    (std ``roam_mm``) with a little sideways drift (``roam_side_mm``) and turn about the vertical through
    the body's middle (std ``turn_deg``); the treadmill rim and the obstacle bar stay put.
    """
    m = {**defaults, **cfg.motion}
    fps, T = cfg.fps, n_frames
    run = activity_gate(rng, T, mean_bout=1.5 * fps, p_active=0.8, ramp=0.15 * fps)
    speed = 0.15 + 0.85 * run
    gait = Gait(speed, gait_phase(rng, T, fps, tuple(m["freq_hz"]), speed=speed))
    b = SceneBuilder(T)
    body = _add_body(b, rng, gait, fps)
    _add_paws(b, rng, body, gait, m, fps)
    _add_tail(b, rng, body, gait, m, fps)
    obstacle_x = _obstacle_x(rng, T, fps, m["obstacle_rate_hz"])
    if roam:
        drift = smooth_noise(rng, T, 3, 1.2 * fps)
        turn = np.deg2rad(m["turn_deg"]) * np.tanh(drift[:, 2])
        shift = np.stack([m["roam_mm"] * drift[:, 0], m["roam_side_mm"] * drift[:, 1], np.zeros(T)], axis=-1)
        b.move(rot_z(turn), shift, about=[0.0, 0.0, 0.0])
    _add_treadmill(b, obstacle_x, float(m.get("rim_top", 3.0)))
    return b.build(cfg.keypoints or KEYPOINTS)


def _add_body(b: SceneBuilder, rng: np.random.Generator, gait: Gait, fps: float) -> BodyFrame:
    """The body, bobbing with the steps and swaying, and the head (with ears) that nods a little; the ``nose``
    keypoint."""
    T = b.n_frames
    speed, phase = gait
    sway = smooth_noise(rng, T, 3, 0.3 * fps)
    body_c = np.stack([2.0 * sway[:, 0], 1.5 * sway[:, 1], 22.0 + 1.2 * speed * np.sin(2 * phase)], axis=-1)
    body_rot = rot_z(0.05 * sway[:, 1]) @ rot_y(0.04 * sway[:, 2]) @ rot_x(0.04 * np.sin(phase))
    b.ellipsoid(body_c, body_rot, BODY_AXES, FUR, kind=0, amp=0.05, freq=5.0)
    head_noise = smooth_noise(rng, T, 2, 0.2 * fps)
    head_rot = rot_y(0.2 + 0.03 * head_noise[:, 0]) @ rot_z(0.03 * head_noise[:, 1])
    head_c = np.broadcast_to([44.0, 0.0, 25.0], (T, 3))
    b.ellipsoid(head_c, head_rot, HEAD_AXES, FUR)
    for side in (1.0, -1.0):
        ear = head_c + np.einsum("tij,j->ti", head_rot, [-6.0, 7.0 * side, 8.0])
        b.ellipsoid(ear, head_rot, (3.5, 4.5, 5.0), SKIN)
    b.keypoint("nose", surface_point(head_c, head_rot, HEAD_AXES, (1.0, 0.0, -0.1), lift=0.5), 1.5)
    return BodyFrame(body_c, body_rot)


def _add_paws(b: SceneBuilder, rng: np.random.Generator, body: BodyFrame, gait: Gait, m: dict, fps: float) -> None:
    """The four legs trotting on the belt (paws kept above the floor, with jitter and fast flicks), each an
    upper and a lower segment found by inverse kinematics and a paw; the paw keypoints."""
    T = b.n_frames
    speed, phase = gait
    flick = fast_events(rng, T, m["flick_rate_hz"] / fps, 0.05 * fps, 12).reshape(T, 4, 3)
    for p_i, (name, (side, front, group)) in enumerate(PAWS.items()):
        local_root = np.array([24.0 if front else -22.0, (9.0 if front else 10.0) * side, -6.0])
        root = body.point(local_root)
        phi = phase + group
        rest_x = 30.0 if front else -16.0
        stride = m["stride"] * speed
        lift = m["lift"] * speed * np.maximum(0.0, -np.sin(phi)) ** 2
        radius = 2.0 if front else 2.3
        paw = np.stack(
            [rest_x + 0.5 * stride * np.cos(phi), np.full(T, (11.0 if front else 12.5) * side), radius + lift], axis=-1
        )
        paw = paw + 1.5 * smooth_noise(rng, T, 3, 0.2 * fps) * [1.0, 1.0, 0.3] + 6.0 * flick[:, p_i] * [1.0, 0.5, 0.8]
        paw[:, 2] = np.maximum(paw[:, 2], radius)
        half = (2.5 if front else 4.0) * unit(np.stack([np.ones(T), np.zeros(T), -0.2 + 0.06 * lift], axis=-1))
        wrist = paw - half
        l1, l2 = (11.0, 11.0) if front else (15.0, 15.0)
        bend = np.broadcast_to([-1.0 if front else 1.0, 0.3 * side, 0.3], (T, 3))
        elbow = two_link_ik(root, wrist, l1, l2, bend)
        wrist = elbow + l2 * unit(wrist - elbow)
        paw = wrist + half
        upper, lower = b.chain([root, elbow, wrist], [3.2 if front else 4.2, 2.2 if front else 2.6], FUR)
        paw_cap = b.capsule(wrist, paw + half, radius, SKIN)
        b.keypoint(name, paw, radius, (lower, paw_cap))


def _add_tail(b: SceneBuilder, rng: np.random.Generator, body: BodyFrame, gait: Gait, m: dict, fps: float) -> None:
    """The tail, a chain of segments drooping behind the body (kept above the floor) that swings slowly, with
    the steps and in fast flicks; ``tailBase`` and ``tailMid``."""
    T = b.n_frames
    base = surface_point(body.center, body.rotation, BODY_AXES, (-1.0, 0.0, 0.12), lift=-1.0)
    swing = 0.35 * smooth_noise(rng, T, 1, 0.25 * fps)[:, 0] + 0.1 * np.sin(gait.phase)
    swing = swing + 0.6 * fast_events(rng, T, m["flick_rate_hz"] / fps, 0.06 * fps, 1)[:, 0]
    n_seg, seg_len = 8, 10.5
    points = [base]
    for i in range(n_seg):
        yaw = np.pi + swing * (i + 1) / n_seg
        pitch = -0.45 + 0.05 * i
        heading = [np.cos(yaw) * np.cos(pitch), np.sin(yaw) * np.cos(pitch), np.full(T, np.sin(pitch))]
        step = seg_len * np.stack(heading, axis=-1)
        nxt = points[-1] + step
        nxt[:, 2] = np.maximum(nxt[:, 2], 1.5)
        points.append(nxt)
    radii = np.linspace(2.6, 1.0, n_seg)
    tail = b.chain(points, radii, (0.62, 0.52, 0.5), stripe_amp=0.05, stripe_freq=1.0)
    b.keypoint("tailBase", base, 2.6, tail[:1])
    b.keypoint("tailMid", points[n_seg // 2], 1.8, tail[n_seg // 2 - 1 : n_seg // 2 + 1])


def _add_treadmill(b: SceneBuilder, obstacle_x: Signal, rim_top: float) -> None:
    """The props that stay put: the treadmill rim between the side camera (at -y) and the mouse, holes along
    it, and the obstacle bar across the belt at ``obstacle_x``."""
    b.ellipsoid(
        [-20.0, -27.0, rim_top - 5.5], np.eye(3), (230.0, 2.5, 5.5), (0.55, 0.55, 0.58), kind=1, amp=0.35, freq=60.0
    )
    bar_a = np.stack([obstacle_x, np.full(b.n_frames, -24.0), np.full(b.n_frames, 4.0)], axis=-1)
    b.capsule(bar_a, bar_a + [0.0, 55.0, 0.0], 2.0, (0.85, 0.85, 0.8))
