"""This suite's EKS beside the published EKS package on the same files, scored against the truth where there
is one: the library behind `bench compare-eks` (`benchmark.commands.compare_eks` has the verb's page) and the
peer checks of `bench perf`."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from methods.errors import BenchUserError

__all__ = ["compare", "peer_venv", "write_case", "read_eks_csv", "markdown_table", "CompareInputError"]

REPO_ROOT = Path(__file__).resolve().parents[1]
PEER_SCRIPT = REPO_ROOT / "scripts" / "peer-eks.sh"


class CompareInputError(BenchUserError, ValueError):
    """What `bench compare-eks` was given cannot be compared."""


def write_case(name: str, folder: Path, n_frames: int = 600) -> tuple[Path, list[str], Path, Path]:
    """A `network_like_case` as files: ``(input_dir, views, calibration, truth_dir)`` under ``folder``."""
    # lazy: the case writers bring jaxtyping, OpenCV and scipy; `input_dir=` runs make no case
    from benchmark.loaders.predictions import write_predictions
    from benchmark.synthetic.ensembles import network_like_case
    from methods.geometry import write_calibration

    truth, ens = network_like_case(name, n_frames=n_frames)
    views = list(truth.rig.names)
    keypoints = [f"kp{k}" for k in range(truth.uv.shape[2])]
    index = [f"frame{t:05d}" for t in range(truth.uv.shape[0])]
    inputs, truth_dir = folder / "inputs", folder / "truth"
    for path in (inputs, truth_dir):
        path.mkdir(parents=True, exist_ok=True)
    for m in range(ens.preds.shape[0]):
        for v, view in enumerate(views):
            write_predictions(
                inputs / f"m{m}.{view}.csv", index, keypoints, ens.preds[m, :, v], ens.likelihood[m, :, v]
            )
    for v, view in enumerate(views):
        write_predictions(
            truth_dir / f"{view}.csv", index, keypoints, truth.uv[:, v], truth.visible[:, v].astype(float)
        )
    calibration = folder / "calibration.toml"
    write_calibration(truth.rig, calibration)
    return inputs, views, calibration, truth_dir


def read_eks_csv(path: Path, keypoints: list[str]) -> tuple[np.ndarray, np.ndarray | None]:
    """``(mean (T, K, 2), var (T, K, 2) or None)`` from an EKS-format CSV (x, y, x/y_posterior_var)."""
    frame = pd.read_csv(path, header=[0, 1, 2], index_col=0)
    frame.columns = frame.columns.droplevel(0)
    mean = np.stack([frame[(k, c)].to_numpy(float) for k in keypoints for c in ("x", "y")], -1)
    mean = mean.reshape(len(frame), len(keypoints), 2)
    if all((k, "x_posterior_var") in frame.columns for k in keypoints):
        var = np.stack([frame[(k, f"{c}_posterior_var")].to_numpy(float) for k in keypoints for c in ("x", "y")], -1)
        return mean, var.reshape(len(frame), len(keypoints), 2)
    return mean, None


def _timed(command: list[str]) -> tuple[float, subprocess.CompletedProcess]:
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, cwd=REPO_ROOT)
    return time.perf_counter() - start, done


def _suite_runs(input_dir, views, calibration, out_dir, rules, cold: bool = True):
    """This suite's ``bench smooth`` per (smoother, rule): ``(label, smoother, rule, folder, seconds,
    cold seconds or NaN)``; with ``cold``, twice on a compile cache that starts empty (module docstring)."""
    smoothers = ["eks_linear"] + (["eks_nonlinear"] if calibration else [])
    for smoother in smoothers:
        for rule in rules:
            folder = out_dir / "suite" / f"{smoother}-{rule}"
            command = [sys.executable, "-m", "benchmark.commands.cli", "smooth", f"input_dir={input_dir}"]
            command += [f"views=[{','.join(views)}]", f"postprocess={smoother}", f"out_dir={folder}"]
            command += ["postprocess.inflate=true", f"postprocess.s_rule={rule}"]
            command += [f"calibration={calibration}"] if calibration else []
            with tempfile.TemporaryDirectory(prefix="jax-cache-") as cache:
                times = []
                for _ in range(2 if cold else 1):
                    seconds, done = _timed(command + ([f"jax_cache_dir={cache}"] if cold else []))
                    if done.returncode != 0:
                        raise RuntimeError(f"bench smooth failed ({smoother}, {rule}):\n{done.stderr[-2000:]}")
                    times.append(seconds)
            cold_s = times[0] if cold else float("nan")
            yield "suite", smoother, rule, {v: folder / f"{v}.csv" for v in views}, times[-1], cold_s


def peer_venv(name: str = "peer-eks", env: str = "PEER_EKS_VENV") -> Path:
    """Where a peer script keeps its venv: ``$<env>``, else ``<XDG cache>/mvpose-bench/<name>`` (the defaults:
    `scripts/peer-eks.sh`'s EKS package; `benchmark.peer_anipose` asks for aniposelib's)."""
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return Path(os.environ.get(env) or cache / "mvpose-bench" / name)


def _peer_runs(input_dir, views, calibration, out_dir, build: bool = True):
    """The package's runs, or one line saying why there are none; ``build`` False never builds its venv
    (no download), so an absent one means no package runs."""
    if not build and not (peer_venv() / "bin" / "python").exists():
        print(f"[bench compare-eks] the EKS package's venv is not built ({peer_venv()}); scripts/peer-eks.sh setup")
        return
    seconds, done = _timed(["bash", str(PEER_SCRIPT), "python"])
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        print(f"[bench compare-eks] the EKS package could not be set up ({last}); scoring this suite only")
        return
    smoothers = [("eks_linear", None)] + ([("eks_nonlinear", calibration)] if calibration else [])
    for smoother, calib in smoothers:
        folder = out_dir / "package" / smoother
        shutil.rmtree(folder, ignore_errors=True)
        command = ["bash", str(PEER_SCRIPT), "run", str(input_dir), str(folder), "--views", *views]
        command += ["--calibration", str(calib)] if calib else []
        seconds, done = _timed(command)
        if done.returncode != 0:
            print(f"[bench compare-eks] the EKS package failed on {smoother}: {done.stderr.strip()[-300:]}")
            continue
        files = {v: folder / f"multicam_{v}_results.csv" for v in views}
        yield "package", smoother, "package", files, seconds, seconds


def _score(runs, views, truth_dir) -> pd.DataFrame:
    # lazy: the readers and the synthetic truth bring jaxtyping, OpenCV and scipy, only for scores
    from benchmark.loaders.lp_csv import read_lp_csv
    from benchmark.synthetic.ensembles import Truth, scores

    truth = None
    if truth_dir is not None:
        tables = [read_lp_csv(Path(truth_dir) / f"{v}.csv") for v in views]
        uv = np.stack([t.xy for t in tables], axis=1)  # (T, V, K, 2)
        visible = np.stack([t.likelihood for t in tables], axis=1) > 0.5
        truth = Truth(None, None, uv, visible)
        keypoints = list(tables[0].keypoints)
    rows = []
    for implementation, smoother, rule, files, seconds, cold_s in runs:
        row = {"implementation": implementation, "smoother": smoother, "rule": rule, "time_s": seconds}
        row["time_cold_s"] = cold_s
        if truth is not None:
            outputs = [read_eks_csv(files[v], keypoints) for v in views]
            mean = np.stack([o[0] for o in outputs], axis=1)
            var = None if any(o[1] is None for o in outputs) else np.stack([o[1] for o in outputs], axis=1)
            row |= scores(mean, var, truth)
        rows.append(row)
    table = pd.DataFrame(rows)
    package = table[table["implementation"] == "package"].set_index("smoother")["time_s"]
    reference = table["smoother"].map(package)  # NaN where the package did not run
    table["speedup"] = reference / table["time_s"]
    table["speedup_cold"] = reference / table["time_cold_s"]
    return table


def compare(
    input_dir: Path,
    views: list[str],
    calibration: Path | None,
    out_dir: Path,
    truth_dir: Path | None = None,
    rules: list[str] | None = None,
    *,
    cold: bool = True,
    build_peer: bool = True,
) -> pd.DataFrame:
    """This suite's ``bench smooth`` (per smoother and s rule) and the package's command on the same files,
    timed as whole commands and scored where ``truth_dir`` is given: one row per implementation, smoother
    and rule, with ``time_s``, ``time_cold_s``, ``speedup`` and ``speedup_cold`` (the module docstring).
    ``rules`` None: the default s rule only; ``build_peer`` False uses the package's venv only if it is
    already built (`bench perf`'s ``package_speedup`` rows come from here that way: nothing is downloaded)."""
    # lazy: methods.postprocess (JAX, optax), only when the suite's smoothers run
    from methods.postprocess.s_rules import DEFAULT_S_RULE

    rules = list(rules or [DEFAULT_S_RULE])
    runs = list(_suite_runs(input_dir, views, calibration, out_dir, rules, cold=cold))
    runs += list(_peer_runs(input_dir, views, calibration, out_dir, build=build_peer))
    return _score(runs, views, truth_dir)


def markdown_table(table: pd.DataFrame) -> str:
    """A DataFrame as a GitHub markdown table, numbers to 3 decimals."""

    def cell(v):
        return f"{v:.3f}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(table.columns) + " |", "|" + "---|" * len(table.columns)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in table.itertuples(index=False)]
    return "\n".join(lines) + "\n"
