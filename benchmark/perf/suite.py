"""The post-processing, triangulation and peer benchmarks of `bench perf` (`benchmark.commands.perf` has the
verb's page), each a function of the config returning table rows (`BENCHMARKS`)."""

from __future__ import annotations

import dataclasses
import itertools
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from methods.errors import BenchUserError

__all__ = ["BENCHMARKS", "PerfOptions", "timed"]

MIRROR = "ensembles/mirror-mouse-separate"


@dataclasses.dataclass(frozen=True)
class PerfOptions:
    """`bench perf`'s settings, read once from the composed config by the verb. Their defaults live in one
    place, ``benchmark/conf/perf.yaml``."""

    sample_data: Path
    repeats: int
    nonlinear_frames: int
    long_frames: tuple[int, ...]
    long_full_fit: bool
    seed: int
    extreme_frames: int
    network_sizes: tuple[str, ...]
    network_threads: int | None
    device: str

    @classmethod
    def from_config(cls, cfg: DictConfig) -> PerfOptions:
        """The options of a composed ``perf`` config; a value of the wrong kind is one line naming its key."""
        values: dict = {}
        for f in dataclasses.fields(cls):
            value = cfg.get(f.name)
            read, kind = _READERS[f.type]
            try:
                values[f.name] = read(value)
            except (TypeError, ValueError):
                raise PerfSettingError(f"{f.name}={value!r}: expected {kind}") from None
        return cls(**values)


class PerfSettingError(BenchUserError, ValueError):
    """A `bench perf` setting of the wrong kind (the message names the key)."""


def _flag(value) -> bool:
    if not isinstance(value, bool):
        raise ValueError(value)
    return value


def _items(kind: type) -> Callable[[object], tuple]:
    return lambda value: tuple(kind(v) for v in ([value] if isinstance(value, (int, str)) else value))


# a field's annotation -> (how a config value is read, what the error says was expected)
_READERS: dict[str, tuple[Callable[[object], object], str]] = {
    "Path": (lambda value: Path(str(value)), "a path"),
    "int": (int, "int"),
    "str": (str, "str"),
    "bool": (_flag, "bool"),
    "int | None": (lambda value: None if value is None else int(value), "an int or null"),
    "tuple[int, ...]": (_items(int), "a list of int"),
    "tuple[str, ...]": (_items(str), "a list of str"),
}


def timed(fn: Callable[[], object], repeats: int) -> tuple[object, float, float]:
    """``(result, compile_s, run_s)``: first call minus the median of ``repeats`` later calls."""
    start = time.perf_counter()
    result = fn()
    first = time.perf_counter() - start
    runs = []
    for _ in range(max(int(repeats), 1)):
        start = time.perf_counter()
        result = fn()
        runs.append(time.perf_counter() - start)
    run = statistics.median(runs)
    return result, max(first - run, 0.0), run


def _row(work, size, compile_s, run_s, target, *, s=None, nll=None, note=""):
    """One table row: the timings (seconds), the target (seconds, or None) and, for a smoother, its fitted ``s``
    and NLL (summed over keypoints)."""
    return {
        "work": work,
        "size": size,
        "compile_s": compile_s,
        "run_s": run_s,
        "target_s": target,
        "s": "" if s is None else " ".join(f"{v:.3g}" for v in np.atleast_1d(s)),
        "nll": "" if nll is None else f"{float(np.sum(nll)):.2f}",
        "note": note,
    }


def _load_mirror(opts: PerfOptions):
    # lazy: the prediction loaders bring jaxtyping, only for the mirror-mouse rows
    from benchmark.loaders.predictions import discover_files, load_ensemble

    folder = opts.sample_data / MIRROR
    preds, likes, _, _ = load_ensemble(discover_files(folder, ["top", "bot"]), ["top", "bot"])
    return folder, preds, likes


def linear_mirror_mouse(opts: PerfOptions) -> list[dict]:
    """Linear mvEKS, automatic s and inflation, on the real 5-member mirror-mouse ensemble; the NLL
    at the chosen s is compared with the best of a dense grid in log s (spacing 0.01)."""
    # lazy: methods.postprocess (JAX, optax), only for these rows; `bench perf --help` imports this module
    import jax
    import jax.numpy as jnp

    import methods.postprocess as pp
    from methods.postprocess.kalman import kalman_nll
    from methods.postprocess.linear_eks import observations, padded_length, prepare_linear

    _, preds, likes = _load_mirror(opts)
    res, compile_s, run_s = timed(lambda: pp.eks_linear(preds, likes, inflate=True), opts.repeats)
    params, s0, x, r, _ = prepare_linear(pp.ensemble_stats(preds, likes), inflate=True)
    obs = observations(x, r, padded_length(x.shape[1]))
    grid = np.log(s0)[:, None] + np.linspace(-4.0, 4.0, 801)[None]
    values = np.asarray(
        jax.jit(jax.vmap(lambda p, o, g: jax.vmap(lambda v: kalman_nll(p, o, jnp.exp(v)))(g)))(
            params, obs, jnp.asarray(grid)
        )
    )
    gap = res.nll - values.min(axis=1)
    M, T, V, K, _ = preds.shape
    return [
        _row(
            "linear mvEKS auto-s + inflation (mirror-mouse)",
            f"{M}m x {T}f x {V}v x {K}kp",
            compile_s,
            run_s,
            1.5,
            s=res.s,
            nll=res.nll,
            note=f"NLL - grid best (per kp): {' '.join(f'{g:+.4f}' for g in gap)}; "
            f"inflated {' '.join(f'{f:.1%}' for f in res.inflated_fraction)}",
        )
    ]


def smooth_command(opts: PerfOptions) -> list[dict]:
    """`bench smooth` on the mirror-mouse ensemble as a whole command (new process each time):
    cold (no compilation cache) and warm (compiled smoothers cached on disk by the previous run)."""
    folder = opts.sample_data / MIRROR
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp) / "jax-cache"
        for label, cache_arg in (
            ("cold, no cache", "jax_cache_dir=null"),
            ("cold, cache filled", f"jax_cache_dir={cache}"),
            ("warm cache", f"jax_cache_dir={cache}"),
        ):
            cmd = [
                sys.executable,
                "-m",
                "benchmark.commands.cli",
                "smooth",
                f"input_dir={folder}",
                "views=[top,bot]",
                f"out_dir={tmp}/out",
                "postprocess=eks_linear",
                "postprocess.inflate=true",
                cache_arg,
            ]
            start = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True)
            wall = time.perf_counter() - start
            note = label if proc.returncode == 0 else f"{label}: FAILED {proc.stderr.strip().splitlines()[-1:]}"
            rows.append(
                _row(
                    "bench smooth eks_linear inflate=true (whole command)",
                    "5m x 501f x 2v x 4kp",
                    float("nan"),
                    wall,
                    8.0,
                    note=note,
                )
            )
    return rows


def nonlinear_synthetic(opts: PerfOptions) -> list[dict]:
    """Nonlinear mvEKS with automatic s and inflation: synth-fly rig, 6 cameras x 30 keypoints x 3 members
    x 1000 frames (per-member noise and confident outliers around the simulated truth)."""
    # lazy: methods.postprocess (JAX, optax), only for this benchmark's rows
    import methods.postprocess as pp

    truth, preds = _synthetic_ensemble(opts, "synth-fly", opts.nonlinear_frames, n_members=3, image_size=(256, 256))
    res, compile_s, run_s = timed(lambda: pp.eks_nonlinear(preds, None, truth.rig, inflate=True), opts.repeats)
    M, T, V, K, _ = preds.shape
    err = np.nanmean(np.linalg.norm(res.mean - truth.uv, axis=-1))
    med = np.nanmean(np.linalg.norm(res.ens_median - truth.uv, axis=-1))
    return [
        _row(
            "nonlinear mvEKS auto-s + inflation (synth-fly)",
            f"{M}m x {T}f x {V}v x {K}kp",
            compile_s,
            run_s,
            10.0,
            s=res.s,
            nll=res.nll,
            note=f"px error {err:.3f} (median {med:.3f})",
        )
    ]


def linear_long(opts: PerfOptions) -> list[dict]:
    """Linear mvEKS (automatic s, inflation) on long 2-view sessions (synth-mouse, 7 keypoints), at several
    lengths to show the growth with frames; the last row fits s on all frames instead of the first
    ``s_fit_frames``."""
    # lazy: methods.postprocess (JAX, optax), only for this benchmark's rows
    import methods.postprocess as pp

    lengths = list(opts.long_frames)
    truth, preds = _synthetic_ensemble(opts, "synth-mouse", max(lengths), n_members=5, image_size=(128, 256))
    rows = []
    for T in lengths:
        p = preds[:, :T]
        res, compile_s, run_s = timed(lambda p=p: pp.eks_linear(p, None, inflate=True), opts.repeats)
        note = f"{run_s / T * 1e6:.0f} us/frame; s fitted on the first {min(T, 10000)} frames"
        rows.append(_long_row(T, res, compile_s, run_s, target=10.0 if T == 30000 else None, note=note))
    if opts.long_full_fit:
        res, compile_s, run_s = timed(lambda: pp.eks_linear(preds, None, inflate=True, s_fit_frames=None), 1)
        note = "s fitted on all frames (s_fit_frames=null)"
        rows.append(_long_row(max(lengths), res, compile_s, run_s, target=None, note=note))
    return rows


def _long_row(T: int, res, compile_s: float, run_s: float, *, target: float | None, note: str) -> dict:
    """A `linear_long` row: the linear mvEKS fit ``res`` of the first ``T`` frames of the 5-member synth-mouse
    ensemble, its timings (`timed`), and the s and NLL it chose."""
    work, size = "linear mvEKS auto-s + inflation (synth-mouse)", f"5m x {T}f x 2v x 7kp"
    return _row(work, size, compile_s, run_s, target, s=res.s, nll=res.nll, note=note)


def pairwise_triangulation(opts: PerfOptions) -> list[dict]:
    """Anipose-style pairwise DLT + median over pairs of 30,000 points seen by 6 cameras (numpy)."""
    # lazy: the geometry brings jaxtyping, only for this benchmark's rows
    from methods.geometry import RigArrays, triangulate_pairwise

    truth, preds = _synthetic_ensemble(opts, "synth-fly", 1000, n_members=1, image_size=(256, 256))
    uv = np.swapaxes(preds[0], 1, 2).reshape(-1, 6, 2)  # (T*K, V, 2) = 30,000 points
    cams = RigArrays.from_rig(truth.rig)
    ours, compile_s, run_s = timed(lambda: triangulate_pairwise(uv, cams), opts.repeats)
    reference, _, ref_s = timed(lambda: opencv_pairwise(uv, cams), max(1, min(opts.repeats, 3)))
    gap = np.abs(reference - ours).max(-1)
    size = f"{uv.shape[0]} points x 6 cams"
    return [
        _row(
            "pairwise triangulation (methods.geometry, numpy)",
            size,
            compile_s,
            run_s,
            0.1,
            note=f"OpenCV on the same points (the row below) / this: {ref_s / run_s:.1f}x",
        ),
        _row(
            "pairwise triangulation, reference: cv2.triangulatePoints per pair + median",
            size,
            None,
            ref_s,
            None,
            note=f"|suite - OpenCV| median {np.median(gap):.1e}, 99.9% {np.quantile(gap, 0.999):.1e} (world units)",
        ),
    ]


def opencv_pairwise(uv: np.ndarray, cams) -> np.ndarray:
    """The same Anipose-style triangulation by OpenCV: undistort (the suite's, which matches
    `cv2.undistortPoints`), `cv2.triangulatePoints` (SVD per point) for every camera pair, median over pairs.
    A same-run reference for the suite's time on a host whose speed is not known. The same answer where every view
    is finite (the perf data); a NaN view is not left out here, as the suite leaves it out."""
    # lazy: OpenCV, and the geometry brings jaxtyping: only for the OpenCV reference row
    import cv2

    from methods.geometry import rodrigues, undistort_points

    xy = undistort_points(uv, cams)
    proj = [np.hstack([rodrigues(cams.rvec[v]), cams.tvec[v][:, None]]) for v in range(uv.shape[1])]
    points = []
    for i, j in itertools.combinations(range(uv.shape[1]), 2):
        h = cv2.triangulatePoints(proj[i], proj[j], np.ascontiguousarray(xy[:, i].T), np.ascontiguousarray(xy[:, j].T))
        points.append((h[:3] / h[3]).T)
    return np.nanmedian(np.stack(points), axis=0)


def _synthetic_ensemble(opts: PerfOptions, preset: str, n_frames: int, n_members: int, image_size):
    # lazy: the simulator brings OpenCV and scipy, only for the synthetic ensembles
    from benchmark.synthetic.simulate import simulate

    conf = OmegaConf.load(Path(__file__).resolve().parents[1] / "conf" / "dataset" / f"{preset}.yaml")
    conf.image_size = list(image_size)
    truth = simulate(conf, opts.seed, n_frames)
    rng = np.random.default_rng(opts.seed)
    T, V, K, _ = truth.uv.shape
    sigma = np.exp(rng.normal(0.0, 0.4, size=(T, V, K, 1)))
    preds = truth.uv[None] + rng.normal(size=(1, T, V, K, 2)) * sigma + rng.normal(size=(n_members, T, V, K, 2)) * sigma
    outlier = rng.uniform(size=(T, 1, K, 1)) < 0.02
    preds[:, :, :1] = np.where(outlier, preds[:, :, :1] + 8.0, preds[:, :, :1])
    return truth, preds


def networks(opts: PerfOptions) -> list[dict]:
    """Training seconds per step and inference fps of SVT, MVT and MVT++ next to the bare timm backbone."""
    # lazy: the network benchmarks bring torch, only for their rows
    from benchmark.perf.networks import benchmark_networks

    rows = benchmark_networks(sizes=list(opts.network_sizes), threads=opts.network_threads)
    return [
        _row(
            f"train step: {r['work']}",
            r["size"],
            None,
            r["seconds_per_step"],
            None,
            note=f"{r['ratio']:.2f}x bare backbone step (target for MVT++: <= 1.15x)"
            + (f"; inference {r['fps']:.1f} fps" if r.get("fps") else ""),
        )
        for r in rows
    ]


def device_throughput(opts: PerfOptions) -> list[dict]:
    """MVT++ training at the paper sizes with bf16 autocast on ``device=cuda`` (a tiny size on ``device=cpu``):
    step time, model-FLOPs utilisation and prediction fps (`benchmark.perf.device`)."""
    # lazy: the device benchmark brings torch, only for its rows
    from benchmark.perf.device import device_rows

    if opts.network_threads and opts.device == "cpu":
        # lazy: torch, only to set its threads for the CPU rows
        import torch

        torch.set_num_threads(opts.network_threads)
    return [
        _row(f"{r['work']} ({opts.device})", r["size"], None, r["seconds_per_step"], None, note=r["note"])
        for r in device_rows(opts.device)
    ]


def anipose_fit(opts: PerfOptions) -> list[dict]:
    """Anipose's triangulation (`methods.postprocess.anipose`) of the DANNCE rig's 81 frames x 22 keypoints x 6
    cameras (its 3D labels projected, 3 px noise, one camera's extrinsics perturbed), beside aniposelib's own
    ``triangulate_optim`` on the same points (its venv: `scripts/peer-anipose.sh setup`; never built here, so
    nothing is downloaded; without it the row says so). Note: the median 3D gap between the two."""
    # lazy: the readers, the peer driver and methods.postprocess (JAX, optax), only for the Anipose rows
    from benchmark.convert import read_session
    from benchmark.peer_anipose import peer_available, run_peer_anipose
    from methods.geometry import CameraRig
    from methods.postprocess.anipose import fit_anipose

    session = read_session(Path(opts.sample_data) / "dannce-markerless_mouse_1" / "label3d_dannce.mat")
    rig, truth = session.rig, session.points3d
    rng = np.random.default_rng(opts.seed)
    uv = rig.project(truth) + rng.normal(scale=3.0, size=(*truth.shape[:2], len(rig), 2))
    moved = dataclasses.replace(rig[2], rvec=rig[2].rvec + [0.02, -0.01, 0.015], tvec=rig[2].tvec + [3.0, -2.0, 1.0])
    rig = CameraRig(tuple(moved if i == 2 else c for i, c in enumerate(rig)))
    limbs = [[0, 1], [1, 2], [3, 4]]
    (ours, _), compile_s, run_s = timed(lambda: fit_anipose(uv, rig, limbs), opts.repeats)
    size = f"{uv.shape[0]}f x {uv.shape[1]}kp x {uv.shape[2]} cams"
    truth_gap = np.nanmedian(np.linalg.norm(ours - truth, axis=-1))
    rows = [
        _row(
            "Anipose's fit (methods.postprocess.anipose)",
            size,
            compile_s,
            run_s,
            None,
            note=f"median |fit - 3D label| {truth_gap:.2f} mm",
        )
    ]
    if not peer_available():
        rows.append(
            _row(
                "Anipose's fit, reference: aniposelib triangulate_optim",
                size,
                None,
                float("nan"),
                None,
                note="aniposelib venv not built (scripts/peer-anipose.sh setup)",
            )
        )
        return rows
    peer = run_peer_anipose(uv, rig, limbs)
    gap = np.nanmedian(np.linalg.norm(ours - peer["points3d"], axis=-1))
    rows[0]["note"] += f"; aniposelib / this: {peer['seconds'] / run_s:.1f}x"
    rows.append(
        _row(
            "Anipose's fit, reference: aniposelib triangulate_optim",
            size,
            None,
            peer["seconds"],
            None,
            note=f"median |suite - aniposelib| {gap:.3f} mm",
        )
    )
    return rows


def package_speedup(opts: PerfOptions) -> list[dict]:
    """This suite's `bench smooth` beside the EKS package's command on the same files, both whole commands
    (`benchmark.compare_eks.compare`, default s rule, with inflation): the linear mvEKS on the mirror-mouse
    ensemble and the nonlinear mvEKS on the telephoto case (`case=extreme`: 3 cameras at f = 1e5 px,
    12 keypoints, 3 members, 500 frames). Targets: >= 5x the package (warm and cold compile cache), and
    <= 10 s for the nonlinear command. Without the package's venv (`scripts/peer-eks.sh setup`; never built
    here, so nothing is downloaded) the rows say so and give this suite's times only."""
    # lazy: benchmark.compare_eks brings pandas, only for the package rows
    from benchmark.compare_eks import compare, write_case

    def one(table, key):  # the row of (implementation, smoother), None where it did not run
        return table.loc[[key]].iloc[0] if key in table.index else None

    rows = []
    with tempfile.TemporaryDirectory(prefix="perf-compare-") as tmp:
        inputs, views, calibration, _ = write_case("extreme", Path(tmp) / "extreme", opts.extreme_frames)
        cases = [
            ("eks_linear", "mirror-mouse (5m x 501f x 2v x 4kp)", opts.sample_data / MIRROR, ["top", "bot"], None),
            ("eks_nonlinear", f"extreme (3m x {opts.extreme_frames}f x 3v x 12kp)", inputs, views, calibration),
        ]
        for smoother, size, input_dir, views, calibration in cases:
            out = Path(tmp) / f"out-{smoother}"
            table = compare(input_dir, views, calibration, out, cold=True, build_peer=False)
            table = table.set_index(["implementation", "smoother"])
            suite, package = one(table, ("suite", smoother)), one(table, ("package", smoother))
            if package is None:
                note = f"cold {suite['time_cold_s']:.2f} s; EKS package not available (scripts/peer-eks.sh setup)"
            else:
                note = (
                    f"cold {suite['time_cold_s']:.2f} s; package {package['time_s']:.2f} s: "
                    f"{suite['speedup']:.1f}x warm, {suite['speedup_cold']:.1f}x cold (target >= 5x)"
                )
            rows.append(
                _row(
                    f"bench smooth {smoother} inflate=true vs the EKS package (whole commands)",
                    size,
                    float("nan"),
                    float(suite["time_s"]),
                    10.0 if smoother == "eks_nonlinear" else None,
                    note=note,
                )
            )
    return rows


BENCHMARKS: dict[str, Callable[[PerfOptions], list[dict]]] = {
    "linear_mirror_mouse": linear_mirror_mouse,
    "smooth_command": smooth_command,
    "nonlinear_synthetic": nonlinear_synthetic,
    "linear_long": linear_long,
    "pairwise_triangulation": pairwise_triangulation,
    "anipose_fit": anipose_fit,
    "networks": networks,
    "device_throughput": device_throughput,
    "package_speedup": package_speedup,
}
