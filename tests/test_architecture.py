"""The layers of docs/design.md §2 hold: no import cycle between folders, and the contestants (`methods/`) never
import the harness (`benchmark/`). Counted by scripts/house_metrics.py, imports inside functions included; each
import left inside a function says why in a comment, and no function runs over 80 lines or takes more than 6
positional arguments."""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _house_metrics():
    spec = importlib.util.spec_from_file_location("house_metrics", ROOT / "scripts" / "house_metrics.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_no_import_cycle_between_folders():
    assert _house_metrics().measure(ROOT)["folder_cycles"] == []


def test_the_folder_cycle_check_finds_a_planted_cycle(tmp_path):
    for package, text in (
        ("benchmark/a", "from benchmark.b import x\n"),
        ("benchmark/b", "def x():\n    from benchmark.a import y\n"),
    ):
        folder = tmp_path / package
        folder.mkdir(parents=True)
        (folder / "__init__.py").write_text("")
        (folder / "m.py").write_text(
            text.replace("benchmark.b", "benchmark.b.m").replace("benchmark.a", "benchmark.a.m")
        )
    (tmp_path / "benchmark" / "__init__.py").write_text("")
    assert _house_metrics().measure(tmp_path)["folder_cycles"] == [["benchmark.a", "benchmark.b"]]


def test_the_contestants_never_import_the_harness():
    found = []
    for path in sorted((ROOT / "methods").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            names += [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            found += [f"{path.relative_to(ROOT)}: {n}" for n in names if n.split(".")[0] == "benchmark"]
    assert found == []


def test_every_import_inside_a_function_says_why():
    assert _house_metrics().measure(ROOT)["uncommented_inside"] == []


def test_the_comment_check_finds_a_bare_import_inside_a_function(tmp_path):
    (tmp_path / "benchmark").mkdir()
    (tmp_path / "benchmark" / "__init__.py").write_text("")
    (tmp_path / "benchmark" / "m.py").write_text(
        "def a():\n    # lazy: torch, only here\n    import torch\n\n    import os\n\n\n"
        "def b():\n    x = 1\n    import json\n"
    )
    assert _house_metrics().measure(tmp_path)["uncommented_inside"] == ["benchmark/m.py:10"]


def test_no_function_over_80_lines_or_with_more_than_6_positional_arguments():
    metrics = _house_metrics().measure(ROOT)
    assert [f for n, f in metrics["longest"] if n > 80] == []
    assert [f for n, f in metrics["positional"] if n > 6] == []
