"""The results page (docs/results.md) agrees number for number with the committed evidence under docs/results/."""

from __future__ import annotations

import csv
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]
RESULTS = (ROOT / "docs" / "results.md").read_text()


def _table(header: str) -> list[list[str]]:
    """The results page's Markdown table that starts with the line ``header`` (separator row dropped)."""
    start = RESULTS.index(header)
    lines = []
    for line in RESULTS[start:].splitlines():
        if not line.startswith("|"):
            break
        lines.append(line)
    return [[c.strip() for c in line.strip("|").split("|")] for line in lines if not set(line) <= set("|-")]


def test_the_verdict_table_is_docs_results_verdicts_csv():
    with open(ROOT / "docs" / "results" / "verdicts.csv", newline="") as f:
        assert _table("| claim (paper) | paper's effect |") == list(csv.reader(f))


@pytest.mark.parametrize("arm", ["leave_target_out", "generic"])
def test_the_backbone_choice_table_is_arms_csv(arm):
    arms = pd.read_csv(ROOT / "docs" / "results" / "backbone_choice" / "arms.csv").set_index("arm")
    rows = {r[0]: r for r in _table("| arm | validation px | validation mean pose px |")[1:]}
    row, want = rows[arm], arms.loc[arm]
    assert [float(c.strip("*")) for c in row[1:8]] == [
        round(want["val_error"], 2),
        round(want["val_mean_pose"], 2),
        round(want["val_ratio"], 3),
        round(want["test_error"], 2),
        round(want["test_ratio"], 3),
        round(want["test_min_slope"], 2),
        round(want["train_seconds"]),
    ]
    choice = pd.read_csv(ROOT / "docs" / "results" / "backbone_choice" / "choice.csv").set_index("arm")
    assert bool(choice.loc["leave_target_out", "chosen"]) and choice["provisional"].all()
