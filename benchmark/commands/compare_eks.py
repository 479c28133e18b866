"""`bench compare-eks`: this suite's EKS post-processors beside the published EKS package, same files.

    bench compare-eks input_dir=<dir> views=[cam0,cam1,...] out_dir=<dir> [calibration=<toml>] [truth=<dir>]
    bench compare-eks case=<name> out_dir=<dir>          # a network-like synthetic case, written first

Both sides run as whole commands in subprocesses, timed from start to exit (imports and compiles
included): this suite's ``bench smooth`` (linear EKS, and nonlinear EKS where calibration is given,
both with variance inflation; with the default s rule and with ``s_rule=paper``), and the package
(``ensemble-kalman-smoother`` 4.6.2, through ``scripts/peer-eks.sh``, which builds its own venv). If
the package's venv cannot be built, one line says so and this suite's side is still scored.
Each of this suite's commands runs twice on a JAX compile cache of its own that starts empty:
``time_cold_s`` is the first run (every smoother compiled, as on a new machine or new shapes),
``time_s`` the second (compiled smoothers read from the cache); ``cold: false`` runs it once, on the
user's cache. The package keeps no compile cache, so its one run is both. ``speedup`` and
``speedup_cold`` are the package's time over this suite's, per smoother.

``case=<name>`` (`benchmark.synthetic.ensembles.CASES`) writes ``<out_dir>/inputs/`` (one CSV per
member and view, ``calibration.toml``) and ``<out_dir>/truth/`` (``<view>.csv``, true positions; the
likelihood column is 1 where the keypoint is visible, 0 where occluded) and compares on them.

Where ``truth`` is given, every output is scored (`benchmark.synthetic.ensembles.scores`): error
overall, on occluded and on visible entries, p99, coverage of the 50/90/95% intervals, and the
whole-command time. Written: ``<out_dir>/compare_eks.csv`` and ``.md`` (one row per implementation,
smoother and rule) and ``compare_eks.png``.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
from omegaconf import DictConfig, OmegaConf

from benchmark.compare_eks import (
    CompareInputError,
    compare,
    markdown_table,
    write_case,
)


def _figure(table: pd.DataFrame, path: Path) -> None:
    # lazy: matplotlib and pyplot, only for the figure; Agg is chosen before pyplot loads
    import matplotlib

    matplotlib.use("Agg")
    # lazy: pyplot, after the Agg backend is chosen (above)
    import matplotlib.pyplot as plt

    labels = table["implementation"] + "\n" + table["smoother"] + "\n" + table["rule"]
    metrics = [m for m in ("error", "coverage_90", "time_s") if m in table]
    fig, axes = plt.subplots(1, len(metrics), figsize=(5 * len(metrics), 4.5), squeeze=False)
    for ax, metric in zip(axes[0], metrics, strict=True):
        colors = ["tab:orange" if i == "package" else "tab:blue" for i in table["implementation"]]
        ax.bar(range(len(table)), table[metric], color=colors)
        ax.set_xticks(range(len(table)), labels, fontsize=7)
        ax.set_title(metric)
        if metric == "coverage_90":
            ax.axhspan(0.85, 0.95, color="tab:green", alpha=0.15)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(cfg: DictConfig) -> None:
    """Entry point of `bench compare-eks` (see the module docstring)."""
    if OmegaConf.is_missing(cfg, "out_dir") or not cfg.get("out_dir"):
        raise CompareInputError("out_dir=... is required")
    # lazy: methods.postprocess (JAX, optax); `bench compare-eks --help` imports this module
    from methods.postprocess.s_rules import DEFAULT_S_RULE, S_RULES

    given = [str(r) for r in (cfg.get("rules") if cfg.get("rules") is not None else ["paper"])]
    unknown = [r for r in given if r not in S_RULES]
    if unknown:
        raise CompareInputError(f"rules={unknown}: not s rules (the rules: {list(S_RULES)})")
    rules = list(dict.fromkeys([DEFAULT_S_RULE, *given]))
    if cfg.get("case"):
        # lazy: the synthetic cases bring OpenCV and scipy, only for case=
        from benchmark.synthetic.ensembles import CASES

        if str(cfg.case) not in CASES:
            raise CompareInputError(f"case={cfg.case}: not a case (the cases: {list(CASES)})")

    out_dir = Path(cfg.out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    if cfg.get("case"):
        input_dir, views, calibration, truth_dir = write_case(str(cfg.case), out_dir, int(cfg.n_frames))
    else:
        if not cfg.get("input_dir") or not cfg.get("views"):
            raise CompareInputError("input_dir=... and views=[...] (or case=<name>) are required")
        input_dir, views = Path(cfg.input_dir).resolve(), [str(v) for v in cfg.views]
        calibration = Path(cfg.calibration).resolve() if cfg.get("calibration") else None
        truth_dir = Path(cfg.truth).resolve() if cfg.get("truth") else None
    table = compare(input_dir, views, calibration, out_dir, truth_dir, rules, cold=bool(cfg.get("cold", True)))
    table.to_csv(out_dir / "compare_eks.csv", index=False)
    (out_dir / "compare_eks.md").write_text(markdown_table(table))
    _figure(table, out_dir / "compare_eks.png")
    (out_dir / "compare_eks.json").write_text(json.dumps({"input_dir": str(input_dir), "views": views}))
    print(table.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    print(f"[bench compare-eks] wrote {out_dir / 'compare_eks.csv'}, .md and .png")
