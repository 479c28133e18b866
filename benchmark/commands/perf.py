"""`bench perf`: speed benchmarks, timed in one process, printed as one table.

    bench perf [benchmarks=[linear_mirror_mouse,smooth_command,...]] [repeats=3]

Each benchmark is a named function in `BENCHMARKS` returning rows (work, size, compile time, run time,
target, per-keypoint s, NLL, note); later issues add their own. Compile time is the first call's time
minus the steady run time (XLA compilation plus tracing); run time is the median of ``repeats``
further calls with the same shapes. Rows are also written to ``<results_dir>/perf/perf.csv``.
"""

from __future__ import annotations

import csv
from pathlib import Path

from omegaconf import DictConfig

from benchmark.perf.suite import BENCHMARKS, PerfOptions, PerfSettingError


def _fmt_s(value) -> str:
    return "-" if value is None or value != value else f"{value:.3f}"


def _table(rows: list[dict]) -> str:
    head = (
        f"{'work':<52} {'size':<22} {'compile s':>9} {'run s':>8} {'target s':>8}  "
        f"{'s per keypoint':<40} {'NLL':>11}  note"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        s = r["s"] if len(r["s"]) <= 40 else r["s"][:37] + "..."
        lines.append(
            f"{r['work']:<52} {r['size']:<22} {_fmt_s(r['compile_s']):>9} {_fmt_s(r['run_s']):>8} "
            f"{_fmt_s(r['target_s']):>8}  {s:<40} {r['nll']:>11}  {r['note']}"
        )
    return "\n".join(lines)


def main(cfg: DictConfig) -> None:
    """Entry point of `bench perf`: run the configured benchmarks, print the table, write the CSV."""
    options = PerfOptions.from_config(cfg)  # a setting of the wrong kind: one line, before anything runs
    unknown = [b for b in cfg.benchmarks if b not in BENCHMARKS]
    if unknown:
        raise PerfSettingError(f"benchmarks: unknown {unknown}; available: {list(BENCHMARKS)}")
    # here, first: it turns on JAX's float64 before anything is traced; JAX is not loaded at import
    import methods.postprocess  # noqa: F401  (float64 before anything is traced)

    rows: list[dict] = []
    for name in cfg.benchmarks:
        print(f"[perf] {name} ...", flush=True)
        rows.extend(BENCHMARKS[name](options))
    print(_table(rows))
    out = Path(cfg.results_dir) / "perf" / "perf.csv"
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(f"wrote {out}")
