"""Choose the top-down video box on validation data: the detector -> box -> crop-network pipeline run on the
full frames of a cropped dataset's labeled validation rows, one box side rule per row of the result.

    bench boxes dataset=synth-chickadee profile=cpu method=svt seed=0 [detector.side_scale=<another to try>]

The rows are the validation rows of the run's seeded split that the detector did not train on, so neither
network has seen them; the pose network is the finished run of ``method`` and ``seed`` (its ``best.ckpt``) and
the detector the cached one (`benchmark.network_run.topdown.train_or_reuse_detector`). Frames are scored one
at a time, so the box smoothing over video frames is left out (``window=1``). This is how ``detector.side_scale`` and
``detector.rig`` were chosen (`benchmark.core.schema.DetectorSection`); the videos are the report, never the choice.
"""

from __future__ import annotations

from typing import Any

from benchmark.core.config import to_plain
from benchmark.core.run_layout import RunFolder
from benchmark.network_run.boxes import DEFAULT_SCALES, validation_box_errors


def main(cfg: Any) -> list[dict]:
    """`bench boxes` (a `train.yaml` config, as for `bench train`): print the validation error of the finished run
    of ``method`` and ``seed`` at each of :data:`DEFAULT_SCALES` and the configured ``detector.side_scale``, for
    the configured ``detector.rig`` first, then (calibrated datasets) the other modes of
    `benchmark.network_run.topdown.RIG_MODES`."""
    # lazy: the loaders bring jaxtyping; `bench boxes --help` imports this module without it
    from benchmark.network_run.shared import load_or_make_dataset, run_dir_for

    scales = sorted({*DEFAULT_SCALES, float(cfg.detector.side_scale)})
    ds = load_or_make_dataset(cfg.dataset)
    checkpoint = RunFolder(run_dir_for(cfg, str(cfg.method.name), int(cfg.seed))).best_checkpoint
    if not checkpoint.is_file():
        raise SystemExit(f"{checkpoint}: no finished run of {cfg.method.name} seed {cfg.seed} (bench train it first)")
    # lazy: benchmark.network_run.topdown brings pandas and scipy, once a finished run is found
    from benchmark.network_run.topdown import RIG_MODES, check_detector_settings, detector_settings

    check_detector_settings(ds, cfg.dataset, detector_settings(cfg))
    rigs = [str(cfg.detector.rig), *(m for m in RIG_MODES if m != cfg.detector.rig)] if ds.calibrated else ["off"]
    rows = validation_box_errors(cfg, ds, checkpoint, int(cfg.seed), scales, rigs)
    settings = {k: v for k, v in to_plain(cfg.detector).items() if k not in ("side_scale", "rig")}
    print(f"[bench boxes] {cfg.method.name} seed {cfg.seed} on {ds.name}: {rows[0]['n_rows']} validation rows; "
          f"detector {rows[0]['detector_error']:.2f} px; other detector settings {settings}")  # fmt: skip
    first, *by_scale = rows
    print(f"[bench boxes]   the labeled crop images of these rows: {first['rendered_crops_error']:.2f} px; "
          f"their labeled boxes cut from the full frames (median side {first['side']:.0f} px): "
          f"{first['pixel_error']:.2f} px")  # fmt: skip
    for row in by_scale:
        print(f"[bench boxes]   rig {row['rig']}, side_scale {row['side_scale']:.2f} "
              f"(least side {row['side']:.0f} px): {row['pixel_error']:.2f} px; "
              f"{row['inside']:.3f} of predictions inside their box")  # fmt: skip
    return rows
