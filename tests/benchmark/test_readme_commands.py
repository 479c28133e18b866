"""Every command line of the README's `## Commands` table, run as written (a new `bench` process each) at
profile=smoke into one temporary results folder: placeholders (`<name>`, `<dir>`, `...`, `a|b`) get small
concrete values, optional `[key=value]` parts are kept as written unless a value is given here, and the
keys a verb needs to stay small and inside the temporary folder are added. A new verb in the table fails
until it has a case below."""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import pytest

from tests.helpers.bench_process import bench_process

REPO_ROOT = Path(__file__).resolve().parents[2]
README = REPO_ROOT / "README.md"
ENSEMBLE = REPO_ROOT / "benchmark" / "sample_data" / "ensembles" / "mirror-mouse-separate"
SLEAP_SESSION = REPO_ROOT / "benchmark" / "sample_data" / "sleap-minimal-session" / "min_session.slp"
# profile=smoke's synthetic sizes (conf/profile/smoke.yaml): `bench data make` has no profile group
SMOKE_SYNTHETIC = {
    "dataset.synthetic.n_labeled_sessions": "2",
    "dataset.synthetic.n_test_sessions": "1",
    "dataset.synthetic.n_labeled": "24",
    "dataset.synthetic.n_test": "6",
    "dataset.synthetic.session_frames": "200",
    "dataset.synthetic.n_videos": "1",
    "dataset.synthetic.video_frames": "40",
    "dataset.synthetic.supersample": "1",
}
ABLATION = "smoothing"  # one ablation (a few seconds at smoke); it also reads the shipped mirror-mouse ensemble


def readme_commands(text: str) -> list[str]:
    """The first cell (the backticked command) of each row of the table under `## Commands`."""
    section = text.split("\n## Commands\n", 1)[1]
    section = re.split(r"\n#{1,3} ", section, maxsplit=1)[0]
    commands = []
    for line in section.splitlines():
        match = re.match(r"\| `([^`]+)` \|", line.replace(r"\|", "\x00"))
        if match:
            commands.append(match.group(1).replace("\x00", "|"))
    return commands


def _is_placeholder(value: str) -> bool:
    return "<" in value or "..." in value or "|" in value


def concrete(command: str, values: dict[str, str]) -> list[str]:
    """`bench` arguments for a README command line.

    Args:
        command: e.g. ``bench data make dataset=<name> [data_root=datasets] [seed=0]``.
        values: ``key -> value`` for the placeholders and for optional parts to change; keys the line
            does not mention are appended (``profile=smoke``, ``results_dir=...``).

    Returns:
        The arguments after ``bench``; an optional part with a placeholder and no value is left out.
    """
    words = command.split()
    assert words[0] == "bench", command
    args, used = [], set()
    for word in words[1:]:
        optional = word.startswith("[") and word.endswith("]") and "=" in word  # "[seeds=[0,1,2]]"
        key, eq, value = (word[1:-1] if optional else word).partition("=")
        if not eq:
            args.append(word)  # the verb: list, data make, ...
        elif key in values:
            args.append(f"{key}={values[key]}")
            used.add(key)
        elif not _is_placeholder(value):
            args.append(f"{key}={value}")
        elif not optional:
            raise AssertionError(f"{command!r}: give {key}= a value in this test")
    return args + [f"{k}={v}" for k, v in values.items() if k not in used]


def _cases(tmp: Path) -> dict[str, tuple[dict[str, str], list[str], list[Path]]]:
    """verb -> (values for `concrete`, text the output must hold, files the command must write)."""
    results, data = tmp / "results", tmp / "data"
    smoke = {"profile": "smoke", "results_dir": str(results)}
    return {
        "list": ({}, ["datasets:", "mirror-mouse-example", "ablations:", ABLATION], []),
        "data make": (
            {"dataset": "synth-mouse", "data_root": str(data), **SMOKE_SYNTHETIC},
            ["synth-mouse"],
            [data / "synth-mouse" / "CollectedData_top.csv"],
        ),
        # the real frames shipped in benchmark/sample_data/, found from any working directory
        "data show": ({"dataset": "mirror-mouse-example"}, ["'mirror-mouse-example'", "90 frames"], []),
        # a cropped dataset, so `bench boxes` (after it in the table) has a finished top-down run to study
        "train": (
            {"method": "mvt", "dataset": "synth-chickadee", "seeds": "[0]", "n_train": "8", **smoke},
            ["[bench train] mvt seed 0"],
            [results / "networks" / "synth-chickadee" / "mvt"],
        ),
        "boxes": (
            {"dataset": "synth-chickadee", "method": "mvt", **smoke},
            ["[bench boxes] mvt seed 0 on synth-chickadee", "side_scale 1.00"],
            [],
        ),
        "pretrain": (
            {"pretrain.objective": "mae", **smoke},
            ["[bench pretrain]", "backbone.safetensors"],
            [results / "pretrained"],
        ),
        "run": (
            {"ablation": ABLATION, "dataset": "synth-mouse", "seeds": "[0]", **smoke},
            ["mirror-mouse ensemble", f"[bench run] {ABLATION}:"],
            [results / "figures" / f"{ABLATION}.png", results / "tables" / ABLATION / "metrics.csv"],
        ),
        "figures": ({"ablation": ABLATION, "results_dir": str(results)}, [f"[bench figures] {ABLATION}:"], []),
        "smooth": (
            {
                "input_dir": str(ENSEMBLE),
                "postprocess": "eks_linear",
                "out_dir": str(tmp / "smooth"),
                "postprocess.smooth_param": "10.0",
                "jax_cache_dir": str(tmp / "jax-cache"),
                "results_dir": str(results),
            },
            ["paw1LH", "wrote"],
            [tmp / "smooth" / "top.csv", tmp / "smooth" / "bot.csv"],
        ),
        # the shipped SLEAP session (8 cameras, two mice): one mouse's predictions and the embedded rig
        "convert": (
            {
                "input": str(SLEAP_SESSION),
                "out_dir": str(tmp / "convert"),
                "individual": "track_0",
                "results_dir": str(results),
            },
            ["bench convert:", "8 views", "dropped: other individuals ['track_1']"],
            [tmp / "convert" / "calibration.toml", tmp / "convert" / "predictions" / "min_session_top.csv"],
        ),
        # one benchmark of the table, once: the full set takes minutes
        "perf": (
            {"benchmarks": "[linear_mirror_mouse]", "repeats": "1", "results_dir": str(results)},
            ["linear mvEKS"],
            [results / "perf" / "perf.csv"],
        ),
    }


COMMANDS = readme_commands(README.read_text(encoding="utf-8"))


def _verb(command: str) -> str:
    words = command.split()
    return " ".join(words[1:3]) if words[1] == "data" else words[1]


def test_readme_has_a_commands_table():
    verbs = [_verb(c) for c in COMMANDS]
    assert {"list", "data make", "data show", "train", "pretrain", "run", "figures", "smooth", "perf"} <= set(verbs)


@pytest.fixture(scope="module")
def ran(tmp_path_factory) -> dict[str, tuple[list[str], subprocess.CompletedProcess, tuple]]:
    """Each README command, run once in table order (`bench figures` reads what `bench run` wrote)."""
    tmp = tmp_path_factory.mktemp("readme")
    cases = _cases(tmp)
    env = os.environ.copy()
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO_ROOT), env.get("PYTHONPATH")]))
    env.pop("MLFLOW_TRACKING_URI", None)  # the store goes to <results_dir>/mlflow.db
    out = {}
    for command in COMMANDS:
        case = cases.get(_verb(command))
        if case is None:
            continue  # test_command_ran reports it
        args = concrete(command, case[0])
        proc = bench_process(args, env=env, cwd=tmp)  # not the checkout: nothing may rely on the working directory
        out[command] = (args, proc, case)
    return out


@pytest.mark.parametrize("command", COMMANDS)
def test_command_ran(command, ran):
    assert command in ran, f"{command!r}: add a case for `{_verb(command)}` to {Path(__file__).name}"
    args, proc, (_, expected, files) = ran[command]
    shown = f"bench {' '.join(args)}\n--- stdout\n{proc.stdout[-3000:]}\n--- stderr\n{proc.stderr[-3000:]}"
    assert proc.returncode == 0, shown
    for text in expected:
        assert text in proc.stdout, f"{text!r} not printed by\n{shown}"
    for path in files:
        assert path.exists(), f"{path} not written by\n{shown}"


def test_placeholders_are_filled():
    line = "bench x key=<name> [a=1] [b=<dir>] [c=p\\|q] [seeds=[0,1,2]] [d=...]"
    args = concrete(line.replace("\\|", "|"), {"key": "k", "c": "q", "extra": "1"})
    assert args == ["x", "key=k", "a=1", "c=q", "seeds=[0,1,2]", "extra=1"]
    with pytest.raises(AssertionError, match="give key= a value"):
        concrete("bench x key=<name>", {})
