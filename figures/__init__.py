"""Figures: one module per paper figure, each `plot(tables_dir) -> Figure` (the open figure, whose
Axes tests read) and `render(tables_dir, out_dir) -> list[Path]` (`plot`, saved as PNG + PDF).

A figure reads only the ablation's tidy tables under ``<results_dir>/tables/<ablation>/`` (written by
`bench run`), never the MLflow store or the networks, so `bench figures` re-renders everything
without retraining. The module for ablation ``<name>`` is ``figures.<name>``.

The committed evidence (``docs/results/<ablation>/``: the tables, their summary and figures side by side,
`scripts/publish_results.py`) is the other layout: a ``results_dir`` without ``tables/`` whose sub-folders
hold an ablation's ``metrics.csv``, named ``<ablation>`` or ``<ablation>@<what>`` (e.g. ``mvt@synth-mouse``);
`bench figures results_dir=docs/results` re-renders each in its folder.
"""

from __future__ import annotations

import importlib
from pathlib import Path

__all__ = ["render_ablation", "available", "ablation_dirs"]


def _evidence_layout(results_dir: Path) -> bool:
    """``docs/results``-style: ablation folders holding their tables directly, no ``tables/``."""
    return not (results_dir / "tables").is_dir() and any(results_dir.glob("*/metrics.csv"))


def ablation_dirs(name: str, results_dir: Path) -> tuple[Path, Path]:
    """Where ablation ``name``'s tables are read and its figures written, in either layout."""
    if _evidence_layout(results_dir):
        return results_dir / name, results_dir / name
    return results_dir / "tables" / name, results_dir / "figures"


def available(results_dir: Path) -> list[str]:
    """Ablations with tables under ``<results_dir>/tables/`` (or, in the evidence layout, ablation folders)."""
    results_dir = Path(results_dir)
    if _evidence_layout(results_dir):
        found = (p.parent.name for p in results_dir.glob("*/metrics.csv"))
        return sorted(n for n in found if n.split("@")[0] in _modules())
    tables = results_dir / "tables"
    return sorted(p.name for p in tables.iterdir() if p.is_dir()) if tables.is_dir() else []


def _modules() -> set[str]:
    """The ablations that have a figure module."""
    return {p.stem for p in Path(__file__).resolve().parent.glob("*.py") if not p.stem.startswith("_")}


def render_ablation(name: str, results_dir: Path) -> list[Path]:
    """Render ablation `name`'s figure (PNG + PDF) and its Markdown summary from its tables."""
    # lazy: matplotlib, set to Agg before pyplot loads; `bench figures --help` runs without it
    import matplotlib

    matplotlib.use("Agg")
    # lazy: figures.common loads pyplot and pandas, after the Agg backend is chosen (above)
    from figures.common import write_summary

    results_dir = Path(results_dir)
    tables_dir, out_dir = ablation_dirs(name, results_dir)
    if not tables_dir.is_dir():
        raise FileNotFoundError(f"no tables for ablation {name!r} under {tables_dir}: run `bench run ablation={name}`")
    module = importlib.import_module(f"figures.{name.split('@')[0]}")
    paths = module.render(tables_dir, out_dir)
    summary = write_summary(name, tables_dir, out_dir)
    return [*paths, *([summary] if summary else [])]
