"""`bench figures [ablation=<name>] [results_dir=results]`: re-render every figure and summary from the logged
tables alone (`<results_dir>/tables/<ablation>/`), or the committed evidence in place with
``results_dir=docs/results``. One module per paper figure lives in `figures/`."""

from __future__ import annotations

from pathlib import Path

from figures import ablation_dirs, available, render_ablation


def main(cfg) -> list[Path]:
    """`bench figures [ablation=<name>] [results_dir=...]`: re-render from the logged tables alone."""
    results_dir = Path(cfg.results_dir)
    chosen = cfg.get("ablation")
    names = [chosen.name] if chosen else available(results_dir)
    if not names:
        raise SystemExit(f"no ablation tables under {results_dir / 'tables'}: run `bench run ablation=<name>` first")
    # lazy: figures.common brings pyplot and pandas; `bench figures --help` runs without them
    from figures.common import TablesError

    paths = []
    for name in names:
        try:
            rendered = render_ablation(str(name), results_dir)
        except (TablesError, FileNotFoundError) as err:  # a missing or damaged table: one line naming it
            raise SystemExit(f"ablation {name}: {err}") from None
        except KeyError as err:  # a table without a column its figure reads: partial, or written by older code
            tables_dir = ablation_dirs(str(name), results_dir)[0]
            raise SystemExit(
                f"ablation {name}: a table under {tables_dir} has no column {err}; re-run "
                f"`bench run ablation={name}` to rewrite its tables"
            ) from None
        print(f"[bench figures] {name}: " + ", ".join(str(p) for p in rendered))
        paths.extend(rendered)
    return paths
