"""MLflow bookkeeping: finished runs are found by config hash; failed ones never count."""

import pandas as pd
import pytest

from benchmark.core.tracking import LONG_COLUMNS, RunKey, Tracker, config_hash, write_table_atomic


def _table(value: float) -> pd.DataFrame:
    return pd.DataFrame([["mvt", "synth-fly", 0, 100, "cam0", "kp0", "pixel_error", value]], columns=LONG_COLUMNS)


def test_config_hash_is_order_independent_and_sensitive():
    assert config_hash({"a": 1, "b": [1, 2]}) == config_hash({"b": [1, 2], "a": 1})
    assert config_hash({"a": 1}) != config_hash({"a": 2})


def test_finished_run_is_reused_and_failed_run_is_not(tmp_path, monkeypatch):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    tracker = Tracker(tmp_path)
    assert tracker.tracking_uri.endswith("mlflow.db")
    k1, k2, k3 = (RunKey(f"c{i}", "code") for i in (1, 2, 3))
    with tracker.run("abl", "mvt-seed0", k1, {"seed": 0}) as log:
        log.metrics({"pixel_error": 3.5})
        log.table(_table(3.5))
    with pytest.raises(RuntimeError):
        with tracker.run("abl", "mvt-seed1", k2, {"seed": 1}):
            raise RuntimeError("training crashed")
    assert tracker.finished_run("abl", k2.full) is None
    run = tracker.finished_run("abl", k1.full)
    assert run is not None and run.data.metrics["pixel_error"] == 3.5
    assert run.data.tags["config_hash"] == k1.full and run.data.tags["git_sha"]
    assert (run.data.tags["config_key"], run.data.tags["code_digest"]) == ("c1", "code")
    assert len(tracker.finished_runs("abl")) == 1
    assert tracker.load_table(run)["value"].tolist() == [3.5]
    with pytest.raises(ValueError, match="lacks columns"):
        with tracker.run("abl", "bad", k3, {}) as log:
            log.table(pd.DataFrame({"value": [1.0]}))


def test_atomic_table_write(tmp_path):
    path = write_table_atomic(_table(1.0), tmp_path / "tables" / "mvt.csv")
    assert pd.read_csv(path)["value"].tolist() == [1.0]
    assert [p.name for p in path.parent.iterdir()] == ["mvt.csv"]


def test_lookup_tells_reused_stale_and_other_code(tmp_path, monkeypatch):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    tracker = Tracker(tmp_path)
    made = RunKey("same-config", "old-code")
    with tracker.run("abl", "r", made, {}) as log:
        log.table(_table(1.0))
    assert tracker.lookup("abl", made)[1] == "reused"
    now = RunKey("same-config", "new-code")
    assert tracker.lookup("abl", now) == (None, "stale")
    run, status = tracker.lookup("abl", now, reuse="any")
    assert status == "other-code" and run.data.tags["config_hash"] == made.full
    assert tracker.lookup("abl", RunKey("other-config", "new-code")) == (None, "new")
    with pytest.raises(ValueError, match="reuse"):
        tracker.lookup("abl", now, reuse="sometimes")
