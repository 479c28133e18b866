"""Appendix figure "Automatic smoothing for mvEKS": (a) NLL of the filter versus log s for each
keypoint, relative to its minimum, with the s chosen by Adam marked; (b) the chosen s per keypoint.

With the synthetic s study (``s_curve.csv``, ``s_rules.csv``; issue 15), one more row per (case,
smoother): (c) the error against the truth versus a fixed s, with each rule's choice drawn at its
(geometric-mean) s and its error; (d) the total NLL versus the same s. Both mark the error minimum
(dashed) and the NLL minimum (dotted)."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from figures import inflation, s_traces
from figures.common import read_table, save

RULE_MARKERS = {"paper": "s", "constant_r": "v", "heldout": "^", "lomo": "D", "cv_min": "*"}


def _study_rows(axes, curve: pd.DataFrame, rules: pd.DataFrame) -> None:
    """Rows (c)/(d) of the module docstring, one per (case, smoother)."""
    pairs = list(dict.fromkeys(zip(curve["source"], curve["smoother"])))
    for (source, smoother), (ax_err, ax_nll) in zip(pairs, axes, strict=True):
        part = curve[(curve["source"] == source) & (curve["smoother"] == smoother)].sort_values("s")
        picks = rules[(rules["source"] == source) & (rules["smoother"] == smoother)]
        s_err, s_nll = part["s"].iloc[part["error"].argmin()], part["s"].iloc[part["nll"].argmin()]
        ax_err.plot(part["s"], part["error"], color="k", lw=1.2, label="fixed s")
        for _, pick in picks.iterrows():
            marker = RULE_MARKERS.get(pick["rule"], "o")
            ax_err.plot([pick["s"]], [pick["error"]], marker, ms=9, ls="none", label=f"{pick['rule']}")
        ax_nll.plot(part["s"], part["nll"] - part["nll"].min(), color="k", lw=1.2)
        for ax in (ax_err, ax_nll):
            ax.axvline(s_err, color="tab:green", ls="--", lw=1, label="error minimum")
            ax.axvline(s_nll, color="tab:red", ls=":", lw=1, label="NLL minimum")
            ax.set_xscale("log")
            ax.set_xlabel("s (fixed, all keypoints)")
        ax_err.set_ylabel("error vs truth (px)")
        ax_err.set_title(f"{source} {smoother}: error vs s (markers: each rule's s)")
        ax_err.legend(fontsize=7)
        ax_nll.set_yscale("symlog", linthresh=1.0)
        ax_nll.set_ylim(bottom=0)
        ax_nll.set_ylabel("NLL − minimum")
        ax_nll.set_title(f"{source} {smoother}: NLL vs s")


def plot(tables_dir: Path) -> Figure:
    """The figure, from the tidy tables in ``tables_dir`` (see the module docstring)."""
    grid = read_table(tables_dir, "nll_grid.csv")
    chosen = read_table(tables_dir, "chosen_s.csv")
    curve = read_table(tables_dir, "s_curve.csv")
    rules = read_table(tables_dir, "s_rules.csv")
    study = curve is not None and rules is not None
    if (grid is None or chosen is None) and not study:
        raise FileNotFoundError(
            f"{tables_dir}: nll_grid.csv and chosen_s.csv (or s_curve.csv and s_rules.csv) are needed"
        )
    sources = [] if grid is None or chosen is None else list(dict.fromkeys(grid["source"]))
    n_study = len(set(zip(curve["source"], curve["smoother"]))) if study else 0
    fig, axes = plt.subplots(len(sources) + n_study, 2, figsize=(11, 4 * (len(sources) + n_study)), squeeze=False)
    if study:
        _study_rows(axes[len(sources) :], curve, rules)
    for row, source in enumerate(sources):
        part, pick = grid[grid["source"] == source], chosen[chosen["source"] == source]
        ax = axes[row, 0]
        for keypoint, curve in part.groupby("keypoint", sort=False):
            best = pick[pick["keypoint"] == keypoint]
            base = min(curve["nll"].min(), best["nll"].min())
            (line,) = ax.plot(curve["log_s"], curve["nll"] - base, lw=1)
            ax.plot(np.log(best["s"]), best["nll"] - base, "o", color=line.get_color())
        ax.set_yscale("symlog", linthresh=1.0)
        ax.set_xlabel("log s")
        ax.set_ylabel("NLL − minimum")
        ax.set_title(f"{source}: NLL vs smoothing (dots: chosen s)")
        ax = axes[row, 1]
        ax.bar(pick["keypoint"].astype(str), pick["s"], color="tab:blue", alpha=0.7)
        ax.set_yscale("log")
        ax.set_ylabel("chosen s (px² per frame)")
        ax.tick_params(axis="x", rotation=60, labelsize=7)
        ax.set_title("chosen smoothing per keypoint")
    fig.tight_layout()
    return fig


def render(tables_dir: Path, out_dir: Path) -> list[Path]:
    """smoothing.png and smoothing.pdf in ``out_dir``; smoothing_inflation (`figures.inflation`: the real
    ensemble's traces and Mahalanobis panels) and smoothing_s_traces (`figures.s_traces`: Fig. 3b) when the run
    wrote its panel tables."""
    paths = save(plot(tables_dir), out_dir, "smoothing")
    if read_table(tables_dir, "panel_traces.csv") is not None:
        paths += inflation.render(tables_dir, out_dir, "smoothing_inflation")
    if read_table(tables_dir, "panel_s_traces.csv") is not None:
        paths += s_traces.render(tables_dir, out_dir, "smoothing_s_traces")
    return paths
