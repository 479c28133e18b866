"""Fly-Anipose-like preset: a head-fixed fly walking on an air-supported ball, six cameras around it.

Units are millimetres; body frame x forward, y left, z up, thorax at the origin (the fly is glued, so
the body stays put while the legs move and the ball turns under them). 30 keypoints: five joints
(A body-coxa, B coxa-femur, C femur-tibia, D tibia-tarsus, E tarsus tip) on each of six legs
(L/R, 1 front, 2 middle, 3 hind). Left and right legs share shape and color.

Behaviour, all smooth: walking bouts with a tripod gait (L1, R2, L3 against R1, L2, R3) whose step
frequency drifts between 6 and 12 Hz, front-leg grooming bouts with fast rubbing, occasional fast leg
flicks (raised-cosine bumps of ~40 ms), small head and abdomen movements. The ball's textured surface
rotates with the stance legs; it and the body are what hide the legs from the cameras.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from jaxtyping import Float

from benchmark.synthetic.motion import Signal, activity_gate, fast_events, gait_phase, smooth_noise
from benchmark.synthetic.presets import SynthConfig
from benchmark.synthetic.primitives import Scene
from benchmark.synthetic.render import Backdrop, room_backdrop
from benchmark.synthetic.rigs import aimed_cameras, ring_positions
from benchmark.synthetic.skeleton import (
    SceneBuilder,
    rot_x,
    rot_y,
    rot_z,
    soft_min_distance,
    surface_point,
    two_link_ik,
    unit,
)

VERSION = 1
LEGS = ("L1", "L2", "L3", "R1", "R2", "R3")
KEYPOINTS = [f"{leg}{joint}" for leg in LEGS for joint in "ABCDE"]
VIEWS = ["Cam-A", "Cam-B", "Cam-C", "Cam-D", "Cam-E", "Cam-F"]
LIGHTING = {"ambient": 0.35, "diffuse": 0.75, "gain_drift": 0.12}
BACKGROUND = {"brightness": 0.25, "contrast": 0.25}  # config synthetic.background overrides

THORAX = (np.array([0.25, 0.0, 0.05]), (0.6, 0.45, 0.45))
HEAD = (np.array([0.95, 0.0, 0.12]), (0.3, 0.42, 0.38))
ABDOMEN = (np.array([-0.8, 0.0, -0.1]), (0.75, 0.42, 0.38))
BALL_RADIUS = 4.0
BALL_CENTER = np.array([0.05, 0.0, -0.62 - BALL_RADIUS])
# per leg number: coxa root direction on the thorax (local, y for the left side), foot rest (x, y)
COXA_DIR = {1: (0.6, 0.55, -0.6), 2: (0.05, 0.75, -0.65), 3: (-0.45, 0.65, -0.6)}
FOOT_REST = {1: (1.45, 0.95), 2: (0.3, 1.55), 3: (-1.05, 1.3)}
SEGMENTS = {1: (0.4, 0.7, 0.65, 0.55), 2: (0.3, 0.75, 0.7, 0.55), 3: (0.3, 0.8, 0.75, 0.6)}
RADII = (0.085, 0.075, 0.06, 0.045)
JOINT_RADII = (0.09, 0.08, 0.07, 0.06, 0.05)
LEG_COLOR = (0.55, 0.42, 0.3)
BODY_COLOR = (0.42, 0.36, 0.3)

RIG_DEFAULTS = {
    "distance": 12.0,
    "extent": 3.9,
    "target": [0.2, 0.0, -0.2],
    "elevation_deg": [28.0, 6.0, -4.0],
    "azimuth_offset_deg": -150.0,
    "jitter_deg": 10.0,
    "roll_deg": 5.0,
}
MOTION_DEFAULTS = {"freq_hz": [6.0, 12.0], "stride": 0.7, "lift": 0.35, "flick_rate_hz": 0.4, "flick_amp": 0.35}
# the room around the rig (render.room_backdrop): corners, wall tint, wave and tile scales
ROOM = {"lo": (-40.0, -40.0, -30.0), "hi": (40.0, 40.0, 40.0), "color": (0.95, 1.0, 1.05), "wave_scale": 0.35,
        "tile_amp": 0.06, "tile_size": 7.0}  # fmt: skip


def make_rig(cfg: SynthConfig, rng: np.random.Generator, defaults: dict = RIG_DEFAULTS) -> list:
    """Cameras on a ring around the fly at alternating elevations, with mild per-camera distortion."""
    p = {**defaults, **cfg.rig}
    n = cfg.n_views
    azimuth = p["azimuth_offset_deg"] + 360.0 * np.arange(n) / n + rng.uniform(-1, 1, n) * p["jitter_deg"]
    elevation = np.resize(np.asarray(p["elevation_deg"], dtype=float), n) + rng.uniform(-1, 1, n) * p["jitter_deg"] / 2
    target = np.asarray(p["target"], dtype=float)
    positions = ring_positions(target, p["distance"], azimuth, elevation)
    return aimed_cameras(
        cfg, positions, target, rng, jitter_default=0.2, aim_std=0.1, roll_deg=p["roll_deg"], extent=p["extent"]
    )


def make_backdrop(cfg: SynthConfig, rng: np.random.Generator) -> Backdrop:
    """A dim enclosure around the rig."""
    return room_backdrop(rng, {**BACKGROUND, **cfg.background}, **ROOM)


def _ball_z(xy: np.ndarray, foot_radius: float) -> np.ndarray:
    dx, dy = xy[..., 0] - BALL_CENTER[0], xy[..., 1] - BALL_CENTER[1]
    return BALL_CENTER[2] + np.sqrt(np.maximum(BALL_RADIUS**2 - dx**2 - dy**2, 0.0)) + foot_radius


def make_scene(cfg: SynthConfig, rng: np.random.Generator, n_frames: int) -> Scene:
    """Primitives and keypoints of one session of ``n_frames`` frames."""
    return build_scene(cfg, rng, n_frames, MOTION_DEFAULTS, arcs=False)


def build_scene(cfg: SynthConfig, rng: np.random.Generator, n_frames: int, defaults: dict, arcs: bool) -> Scene:
    """The fly of one session; ``arcs`` (version 2) swings each foot on an arc about its coxa.

    Version 1 moves each foot back and forth along x by ``stride`` (scaled by the walking speed, so a
    resting fly keeps its rest pose). Version 2 swings it through ``sweep_deg`` about the coxa root with a
    reach that grows and shrinks through the step, keeps the phase a stopped fly had (legs freeze mid-step
    instead of returning to one rest pose) and rubs the front legs with ``groom_amp``.
    """
    m = {**defaults, **cfg.motion}
    fps = cfg.fps
    gait, grooming = _behaviour(rng, n_frames, fps, m)
    b = SceneBuilder(n_frames)
    _add_body(b, rng, fps)
    _add_ball(b, gait, m, fps)
    for leg in LEGS:
        root = _coxa_root(leg, n_frames)
        foot = _stepping_foot(rng, leg, root, gait, m, fps=fps, arcs=arcs)
        if leg[1] == "1":
            foot = _grooming_foot(foot, leg, grooming, m)
        foot = foot + m["flick_amp"] * fast_events(rng, n_frames, m["flick_rate_hz"] / fps, 0.04 * fps, 3)
        _add_leg(b, leg, _leg_joints(root, foot, leg, arcs))
    return b.build(cfg.keypoints or KEYPOINTS)


class Gait(NamedTuple):
    """The walking in each frame: the walking gate in [0, 1], walking speed, step phase (rad) and turning rate."""

    walk: Signal
    speed: Signal
    phase: Signal
    turn: Signal


class Grooming(NamedTuple):
    """The front legs' grooming in each frame: the grooming gate in [0, 1] and the phase of their rubbing (rad)."""

    groom: Signal
    rub: Signal


def _behaviour(rng: np.random.Generator, n_frames: int, fps: float, m: dict) -> tuple[Gait, Grooming]:
    """Walking bouts (``p_walk`` of the time) at a drifting speed and step frequency, grooming bouts between
    them, slow turning and a 7 Hz rubbing phase."""
    T = n_frames
    walk = activity_gate(rng, T, mean_bout=1.0 * fps, p_active=float(m.get("p_walk", 0.65)), ramp=0.08 * fps)
    groom = activity_gate(rng, T, mean_bout=0.8 * fps, p_active=0.35, ramp=0.06 * fps) * (1 - walk)
    speed = walk * (0.6 + 0.4 / (1 + np.exp(-smooth_noise(rng, T, 1, 0.4 * fps)[:, 0])))
    phase = gait_phase(rng, T, fps, tuple(m["freq_hz"]), speed=np.maximum(speed, 0.05))
    turn = 0.25 * smooth_noise(rng, T, 1, 0.5 * fps)[:, 0]
    rub = 2 * np.pi * np.cumsum(np.full(T, 7.0)) / fps + rng.uniform(0, 2 * np.pi)
    return Gait(walk, speed, phase, turn), Grooming(groom, rub)


def _add_body(b: SceneBuilder, rng: np.random.Generator, fps: float) -> None:
    """The glued body: a still thorax, a head (with eyes) that turns a little, an abdomen that pitches a little
    and the wings folded on it."""
    T = b.n_frames
    eye3 = np.broadcast_to(np.eye(3), (T, 3, 3))
    b.ellipsoid(THORAX[0], eye3, THORAX[1], BODY_COLOR)
    head_noise = smooth_noise(rng, T, 2, 0.3 * fps)
    head_rot = rot_z(0.08 * head_noise[:, 0]) @ rot_y(0.06 * head_noise[:, 1])
    neck = np.array([0.75, 0.0, 0.1])
    head_c = neck + np.einsum("tij,j->ti", head_rot, HEAD[0] - neck)
    b.ellipsoid(head_c, head_rot, HEAD[1], (0.5, 0.33, 0.28))
    for side in (1.0, -1.0):
        eye_c = neck + np.einsum("tij,j->ti", head_rot, np.array([1.0, 0.3 * side, 0.18]) - neck)
        b.ellipsoid(eye_c, head_rot, (0.2, 0.14, 0.25), (0.62, 0.2, 0.15), kind=1, amp=0.15, freq=25.0)
    abd_pitch = 0.25 + 0.08 * smooth_noise(rng, T, 1, 0.6 * fps)[:, 0]
    abd_rot = rot_y(abd_pitch)
    hinge = np.array([-0.2, 0.0, 0.0])
    abd_c = hinge + np.einsum("tij,j->ti", abd_rot, ABDOMEN[0] - hinge)
    b.ellipsoid(abd_c, abd_rot, ABDOMEN[1], BODY_COLOR, kind=0, amp=0.3, freq=3.0)
    for side in (1.0, -1.0):
        wing_rot = abd_rot @ rot_z(-0.3 * side) @ rot_x(0.12 * side)
        wing_c = hinge + np.einsum("tij,j->ti", abd_rot, np.array([-0.55, 0.22 * side, 0.36]) - hinge)
        b.ellipsoid(wing_c, wing_rot, (0.85, 0.32, 0.03), (0.72, 0.72, 0.78), kind=0, amp=0.1, freq=4.0)


def _add_ball(b: SceneBuilder, gait: Gait, m: dict, fps: float) -> None:
    """The ball, rolling backwards under the stance legs (at the mean step frequency) and turning with the fly."""
    ball_angle = -np.cumsum(m["stride"] * gait.speed * 2 * (m["freq_hz"][0] + m["freq_hz"][1]) / 2 / fps) / BALL_RADIUS
    ball_rot = rot_y(ball_angle) @ rot_z(np.cumsum(gait.turn) / fps)
    b.ellipsoid(BALL_CENTER, ball_rot, (BALL_RADIUS,) * 3, (0.66, 0.6, 0.48), kind=1, amp=0.15, freq=9.0)


def _coxa_root(leg: str, n_frames: int) -> Float[np.ndarray, "time 3"]:
    """Where the leg (``L1`` ... ``R3``) leaves the thorax, in every frame (joint A)."""
    side = 1.0 if leg[0] == "L" else -1.0
    cx, cy, cz = COXA_DIR[int(leg[1])]
    eye3 = np.broadcast_to(np.eye(3), (n_frames, 3, 3))
    return surface_point(np.broadcast_to(THORAX[0], (n_frames, 3)), eye3, THORAX[1], (cx, cy * side, cz))


def _stepping_foot(
    rng: np.random.Generator, leg: str, root: np.ndarray, gait: Gait, m: dict, *, fps: float, arcs: bool
) -> Float[np.ndarray, "time 3"]:
    """The foot stepping on the ball in its tripod group (L1, R2, L3 against R1, L2, R3), lifted in the swing,
    with a little jitter; ``arcs`` (version 2) swings it on an arc about the coxa root (`_arc_foot`)."""
    T = root.shape[0]
    side = 1.0 if leg[0] == "L" else -1.0
    num = int(leg[1])
    group = 0.0 if leg in ("L1", "R2", "L3") else np.pi
    phi = gait.phase + group
    rest = np.array([FOOT_REST[num][0], FOOT_REST[num][1] * side])
    if arcs:
        sweep = np.deg2rad(m["sweep_deg"][num - 1])
        foot_xy = _arc_foot(root[:, :2], rest, phi, side, sweep, turn=gait.turn, walk=gait.walk)
    else:
        stride = m["stride"] * gait.speed
        foot_xy = np.stack(
            [rest[0] + 0.5 * stride * np.cos(phi), rest[1] + 0.15 * gait.turn * np.cos(phi) * side], axis=-1
        )
    foot_xy += 0.08 * smooth_noise(rng, T, 2, 0.3 * fps)
    lift = m["lift"] * (gait.walk if arcs else gait.speed) * np.maximum(0.0, -np.sin(phi)) ** 2
    return np.concatenate([foot_xy, (_ball_z(foot_xy, RADII[3]) + lift)[:, None]], axis=-1)


def _grooming_foot(foot: np.ndarray, leg: str, grooming: Grooming, m: dict) -> Float[np.ndarray, "time 3"]:
    """A front leg's foot, moved in grooming bouts to rub in front of the head (by ``groom_amp``)."""
    side = 1.0 if leg[0] == "L" else -1.0
    amp = float(m.get("groom_amp", 1.0))
    rub = grooming.rub
    groom_pos = np.stack(
        [
            1.45 + 0.1 * amp * np.sin(rub),
            0.12 * side + 0.1 * amp * np.sin(rub + 1.0) * side,
            0.05 + 0.12 * amp * np.cos(rub),
        ],
        axis=-1,
    )
    return (1 - grooming.groom[:, None]) * foot + grooming.groom[:, None] * groom_pos


def _add_leg(b: SceneBuilder, leg: str, joints: list[np.ndarray]) -> None:
    """A leg's four segments through its joints and its five keypoints ``<leg>A`` ... ``<leg>E``."""
    segs = b.chain(joints, RADII, LEG_COLOR, stripe_amp=0.08, stripe_freq=2.0)
    owners = [segs[:1], segs[:2], segs[1:3], segs[2:4], segs[3:]]
    for letter, pos, radius, own in zip("ABCDE", joints, JOINT_RADII, owners):
        b.keypoint(f"{leg}{letter}", pos, radius, own)


def _leg_joints(root: np.ndarray, foot: np.ndarray, leg: str, arcs: bool) -> list[np.ndarray]:
    """Joints A-E of a leg (coxa root, coxa-femur, femur-tibia, tibia-tarsus, foot) reaching ``foot``: the coxa
    points down and out, the tarsus back to the foot, and the femur-tibia pair bends by inverse kinematics
    (``arcs``: keeping each knee on its side from frame to frame)."""
    T = root.shape[0]
    side = 1.0 if leg[0] == "L" else -1.0
    num = int(leg[1])
    l_cox, l_fem, l_tib, l_tar = SEGMENTS[num]
    outward = foot - root
    outward[:, 2] = 0.0
    outward = unit(outward)
    coxa = root + l_cox * unit(0.35 * outward + np.array([0.0, 0.0, -0.9]))
    tarsus = l_tar * unit(-0.95 * outward + np.array([0.0, 0.0, 0.3]))
    # keep the femur-tibia pair away from full folding, where the knee would swing wildly
    tarsus_top = soft_min_distance(coxa, foot + tarsus, 0.5 * (l_fem + l_tib), 0.05)
    foot = tarsus_top - tarsus
    bend = np.array([0.0, 0.6 * side, 1.0]) if num == 1 else 0.3 * outward + np.array([0.0, 0.0, 1.0])
    knee = two_link_ik(coxa, tarsus_top, l_fem, l_tib, np.broadcast_to(bend, (T, 3)), memory=5.0 if arcs else 0.0)
    tarsus_top = knee + l_tib * unit(tarsus_top - knee)  # where the tibia really ends when out of reach
    foot = tarsus_top + l_tar * unit(foot - tarsus_top)
    return [root, coxa, knee, tarsus_top, foot]


def _arc_foot(root_xy, rest, phi, side: float, sweep: float, *, turn, walk) -> np.ndarray:
    """Foot (x, y) on an arc about the coxa root: angle ``rest + sweep cos(phi)`` (forward at cos = 1), reach
    ``|rest - root| (1 + 0.15 sin(phi))``; the sweep shrinks to 60% at rest, so a stopped leg stays mid-step."""
    offset = rest - root_xy
    reach = np.linalg.norm(offset, axis=-1) * (1.0 + 0.15 * np.sin(phi))
    amplitude = sweep * (0.6 + 0.4 * walk) * (1.0 + 0.3 * turn * side)
    angle = np.arctan2(offset[:, 1], offset[:, 0]) - side * amplitude * np.cos(phi)
    return root_xy + reach[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=-1)
