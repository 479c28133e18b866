"""Shared plotting helpers: style, saving PNG + PDF, the e.s.d. curve panel, Markdown summaries."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

__all__ = ["save", "esd_curve_panel", "write_summary", "method_order", "read_table", "TablesError"]

PALETTE = "colorblind"


class TablesError(ValueError):
    """A table a figure reads is damaged (empty, cut short, not CSV): the message names the file."""


def read_table(tables_dir: Path, name: str) -> pd.DataFrame | None:
    """Table ``name`` of an ablation, or None when it is not there.

    Raises:
        TablesError: the file is there but is not a readable table (naming it and why).
    """
    path = Path(tables_dir) / name
    if not path.exists():
        return None
    try:
        return pd.read_csv(path)
    except pd.errors.EmptyDataError:
        raise TablesError(f"{path}: empty (a partial write?); re-run the ablation to rewrite its tables") from None
    except (pd.errors.ParserError, UnicodeDecodeError) as err:
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise TablesError(f"{path}: not a readable CSV table ({reason})") from None


def method_order(frame: pd.DataFrame) -> list[str]:
    """Methods in the order they first appear (the ablation config's order)."""
    return list(dict.fromkeys(frame["method"]))


def save(fig, out_dir: Path, stem: str) -> list[Path]:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"{stem}.png", out_dir / f"{stem}.pdf"]
    for path in paths:
        fig.savefig(path, dpi=150, bbox_inches="tight")
    plt.close(fig)
    return paths


def esd_curve_panel(ax, curves: pd.DataFrame, order: list[str], title: str, kept_ax=None) -> None:
    """Mean pixel error over entries with e.s.d. > threshold, mean ± s.d. over seeds (paper Fig. 2c style)."""
    # lazy: seaborn, only for this panel; figures that never draw one do not load it
    import seaborn as sns

    colors = dict(zip(order, sns.color_palette(PALETTE, len(order))))
    for method in order:
        part = curves[curves["method"] == method]
        stats = part.groupby("esd_threshold")["mean_error"].agg(["mean", "std"]).reset_index()
        ax.plot(stats["esd_threshold"], stats["mean"], marker="o", color=colors[method], label=method)
        if part["seed"].nunique() > 1:
            ax.fill_between(
                stats["esd_threshold"],
                stats["mean"] - stats["std"],
                stats["mean"] + stats["std"],
                color=colors[method],
                alpha=0.2,
            )
    ax.set_xlabel("ensemble std dev threshold (px)")
    ax.set_ylabel("pixel error (px)")
    ax.set_title(title)
    if kept_ax is not None:
        kept = curves.groupby("esd_threshold")["fraction_kept"].mean()
        kept_ax.bar(kept.index.astype(str), kept.to_numpy(), color="0.6")
        kept_ax.set_ylabel("fraction kept")
        kept_ax.set_xlabel("e.s.d. threshold (px)")


def write_summary(name: str, tables_dir: Path, out_dir: Path) -> Path | None:
    """Markdown tables: method x dataset -> mean pixel error ± s.d. over seeds, all keypoints and hardest
    e.s.d. bin; one table for the labeled test frames and one for video frames, whichever were logged."""
    metrics = read_table(tables_dir, "metrics.csv")
    present = [m for m in ("pixel_error", "video_pixel_error") if metrics is not None and m in set(metrics["metric"])]
    if not present:
        return None
    curves = read_table(tables_dir, "curves.csv")  # e.s.d. curves of the first metric (test or video frames)
    lines = [f"# {name}", ""]
    for metric in present:
        overall = metrics[(metrics["metric"] == metric) & (metrics["view"] == "all") & (metrics["keypoint"] == "all")]
        what = "test" if metric == "pixel_error" else "video (against the renderer's ground truth)"
        prefix = "" if metric == "pixel_error" else "video_"
        floors = {m: _overall(metrics, f"{prefix}{m}") for m in ("mean_pose_error", "pose_ratio", "pose_slope")}
        lines += [
            f"Mean {what} pixel error (px), mean ± s.d. over seeds; hardest bin: entries above "
            "the highest e.s.d. threshold of the comparison. Mean pose: the training labels' mean pose scored on "
            "the same entries; error / mean pose below 0.5 beats it by 2x; slope: of (prediction − mean) on "
            "(truth − mean), the smallest view's (1 tracks the pose, 0 does not). ⚠: not 2x better than the mean pose; "
            "†: from runs made by other code (kept by reuse=any); in_domain: the backbone was pretrained on labels "
            "of this animal.",
            "",
            "| method | dataset | n_train | seeds | all keypoints | hardest e.s.d. bin | mean pose | error / mean pose "
            "| slope | |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for (method, dataset, n_train), part in overall.groupby(["method", "dataset", "n_train"], sort=False):
            values = part["value"].to_numpy()
            hard = ""
            if curves is not None and metric == present[0]:
                sub = curves[
                    (curves["method"] == method) & (curves["dataset"] == dataset) & (curves["n_train"] == n_train)
                ]
                if len(sub):
                    top = sub[sub["esd_threshold"] == sub["esd_threshold"].max()]["mean_error"].to_numpy()
                    hard = _pm(top)
            floor = [_pm(f.get((method, dataset, n_train), [])) if f else "" for f in floors.values()]
            ratio = floors["pose_ratio"].get((method, dataset, n_train)) if floors["pose_ratio"] else None
            flag = "⚠" if ratio is not None and np.nanmean(ratio) > 0.5 else ""
            if "code_current" in part and (part["code_current"].astype(str) == "False").any():
                flag += " †"  # kept by reuse=any from runs made by other code
            if "in_domain" in part and (part["in_domain"].astype(str) == "True").any():
                flag += " in_domain"  # its backbone saw labels of this animal (backbone.allow_in_domain=true)
            lines.append(
                f"| {method} | {dataset} | {n_train} | {len(values)} | {_pm(values)} | {hard} | "
                + " | ".join(floor)
                + f" | {flag} |"
            )
        lines.append("")
    lines += _validation_lines(read_table(tables_dir, "training.csv"), metrics)
    lines += _claims_lines(read_table(tables_dir, "claims.csv"))
    path = Path(out_dir) / f"{name}_summary.md"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines))
    return path


CLAIM_METRICS = {"pixel_error": "test frames", "video_pixel_error": "video"}  # what claims.csv's metric scores
VAL_ERROR, VAL_LOSS = "val/pixel_error", "val/loss"  # training.csv's columns (Lightning's logged names)


def validation_errors(training: pd.DataFrame | None, metrics: pd.DataFrame | None = None) -> pd.DataFrame:
    """Each run's validation pixel error at its best checkpoint: the validated step of lowest ``val/loss`` (the
    checkpoint rule of `methods.networks.training`), or, in a table that logged no validation loss, the last
    validated step.

    Args:
        training: ``training.csv`` (columns ``method, dataset, seed``, ``n_train`` when written by today's
            code, and the logged curves).
        metrics: ``metrics.csv``, for the ``n_train`` of tables written before ``training.csv`` had it: a
            (method, dataset) trained at one n_train gets it; one trained at several is left out.

    Returns:
        Columns method, dataset, n_train, seed, value (empty when no validation error was logged).
    """
    columns = ["method", "dataset", "n_train", "seed", "value"]
    if training is None or VAL_ERROR not in training.columns:
        return pd.DataFrame(columns=columns)
    rows = training.dropna(subset=[VAL_ERROR]).sort_values("step", kind="stable")
    if "n_train" not in rows.columns or rows["n_train"].isna().all():
        sizes = (
            metrics.groupby(["method", "dataset"])["n_train"].unique()
            if metrics is not None
            else pd.Series(dtype=object)
        )
        one = {key: values[0] for key, values in sizes.items() if len(values) == 1}
        rows = rows.assign(n_train=[one.get((m, d)) for m, d in zip(rows["method"], rows["dataset"])])
        rows = rows.dropna(subset=["n_train"])
    run = ["method", "dataset", "n_train", "seed"]
    if VAL_LOSS in rows.columns and rows[VAL_LOSS].notna().any():
        best = rows.loc[rows.dropna(subset=[VAL_LOSS]).groupby(run, sort=False)[VAL_LOSS].idxmin()]
    else:
        best = rows.groupby(run, sort=False).tail(1)
    return best.rename(columns={VAL_ERROR: "value"})[columns].reset_index(drop=True)


def _validation_lines(training: pd.DataFrame | None, metrics: pd.DataFrame | None) -> list[str]:
    """The validation errors (`validation_errors`) as a table: what a recipe is chosen on."""
    errors = validation_errors(training, metrics)
    if not len(errors):
        return []
    lines = [
        "Validation pixel error (px) at each run's best checkpoint (its lowest validation loss), mean ± s.d. over "
        "seeds: recipes and settings are chosen on these; the test tables above are the report.",
        "",
        "| method | dataset | n_train | seeds | validation |",
        "|---|---|---|---|---|",
    ]
    for (method, dataset, n_train), part in errors.groupby(["method", "dataset", "n_train"], sort=False):
        size = int(n_train) if float(n_train).is_integer() else n_train  # read back as float beside a NaN
        lines.append(f"| {method} | {dataset} | {size} | {len(part)} | {_pm(part['value'].to_numpy())} |")
    return lines + [""]


def _claims_lines(claims: pd.DataFrame | None) -> list[str]:
    """The paired differences of ``claims.csv`` (`benchmark.ablations.common.paired_claims`) as a table; rows
    without a ``metric`` are test-frame errors."""
    if claims is None or not len(claims):
        return []
    lines = [
        "Paired error differences by seed (method − baseline, px; negative: the method is better), mean with "
        "its 95% t interval over the paired seeds (none with one seed).",
        "",
        "| method − baseline | on | dataset | n_train | seeds | difference | 95% interval | per seed |",
        "|---|---|---|---|---|---|---|---|",
    ]
    metrics = claims["metric"] if "metric" in claims else pd.Series("pixel_error", index=claims.index)
    for row, metric in zip(claims.itertuples(), metrics):
        interval = f"[{row.ci_low:+.2f}, {row.ci_high:+.2f}]" if np.isfinite(row.ci_low) else "n/a"
        lines.append(
            f"| {row.method} − {row.baseline} | {CLAIM_METRICS.get(metric, metric)} | {row.dataset} | {row.n_train} "
            f"| {row.seeds} | {row.mean_diff:+.2f} | {interval} | {str(row.diffs).replace(';', ', ')} |"
        )
    return lines + [""]


def _overall(metrics: pd.DataFrame, metric: str) -> dict:
    """``{(method, dataset, n_train): values over seeds}`` of a metric's overall rows (empty when absent)."""
    rows = metrics[(metrics["metric"] == metric) & (metrics["view"] == "all") & (metrics["keypoint"] == "all")]
    return {key: part["value"].to_numpy() for key, part in rows.groupby(["method", "dataset", "n_train"], sort=False)}


def _pm(values: np.ndarray) -> str:
    values = np.asarray(values, float)
    values = values[np.isfinite(values)]
    if not len(values):
        return "n/a"
    return f"{values.mean():.2f} ± {values.std(ddof=1):.2f}" if len(values) > 1 else f"{values.mean():.2f}"


def overall_errors(metrics: pd.DataFrame, metric: str = "pixel_error") -> pd.DataFrame:
    """Per-run mean error over all views and keypoints: columns method, dataset, seed, n_train, value."""
    rows = metrics[(metrics["metric"] == metric) & (metrics["view"] == "all") & (metrics["keypoint"] == "all")]
    return rows[["method", "dataset", "seed", "n_train", "value"]]


def mean_curves(training: pd.DataFrame, column: str):
    """``(dataset, method, label, curve)`` per (dataset, method) of a ``training.csv`` column: the mean over
    seeds by step; the label names the dataset too when the table holds several."""
    several = training["dataset"].nunique() > 1
    for (dataset, method), part in training.dropna(subset=[column]).groupby(["dataset", "method"], sort=False):
        yield dataset, method, f"{method} ({dataset})" if several else method, part.groupby("step")[column].mean()


def bar_panel(ax, errors: pd.DataFrame, order: list[str], title: str) -> None:
    """Mean pixel error per method, one dot per seed."""
    # lazy: seaborn, only for this panel; figures that never draw one do not load it
    import seaborn as sns

    sns.barplot(
        data=errors,
        x="method",
        y="value",
        order=order,
        ax=ax,
        errorbar=None,
        palette=PALETTE,
        hue="method",
        hue_order=order,
        legend=False,
        alpha=0.8,
    )
    sns.stripplot(data=errors, x="method", y="value", order=order, ax=ax, color="k", size=4)
    ax.set_xlabel("")
    ax.set_ylabel("test pixel error (px)")
    ax.set_title(title)
    ax.tick_params(axis="x", rotation=30)
