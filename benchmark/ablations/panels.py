"""The tables behind the qualitative post-processing panels (issue 16): per-frame traces of one keypoint, the
Mahalanobis distances and inflation counts, and example frames chosen by rule. The figures
(`figures/inflation.py`, `figures/frames.py`) only draw these tables; they never run a model.

For one video session of an ensemble, the linear mvEKS runs without and with variance inflation (the
paper's Appendix "variance inflation resolves cross-view inconsistencies"). Then:

- **The keypoint**: the one given (the paper's paw1LH on the mirror-mouse data), else the keypoint whose
  entries the inflation touched most often in this session.
- **Traces** (``panel_traces.csv``): every frame and view of that keypoint for the ensemble median (± the
  ensemble variance), mvEKS and mvEKS + inflation (± the posterior predictive variance), with the truth and
  the renderer's visibility where they exist, the squared Mahalanobis distance before inflation and the
  number of doublings.
- **Example frames** (``panel_frames.csv``, paper Fig. 3c-e), one (frame, view) of that keypoint per case:

  - ``agree``: the frame whose largest distance over the views is smallest (every view observed);
  - ``corrected``: among inflated entries, the largest drop in error from the median to mvEKS + inflation
    (with truth), else the largest distance;
  - ``confident_wrong``: among entries whose ensemble s.d. is in the lowest quarter, the largest error of the
    median (with truth), else the largest distance.

  Each row names its rule and the numbers that chose it (``rule``, ``score``).
- **Smoothing traces** (``panel_s_traces.csv``, paper Fig. 3b): that keypoint from mvEKS + inflation at the
  chosen s and at that s divided by ``OVERSMOOTH`` (s is the random walk's step variance: a smaller s
  smooths more), beside the ensemble median, every frame and view.
- **Occlusion stretch** (``strip`` rows of ``panel_frames.csv``): the longest run of frames where the keypoint
  is hidden in one view (the renderer's visibility), else where its distance exceeds the threshold; five
  frames spread over it, for a frame strip.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from benchmark.evaluation.metrics import pixel_error

__all__ = ["PANEL_METHOD", "TRACE_METHODS", "OVERSMOOTH", "panel_tables", "longest_run"]

PANEL_METHOD = "panels"  # the `method` param of the run that logs these tables
TRACE_METHODS = ("ensemble median", "mvEKS", "mvEKS + inflation")
STRIP_FRAMES = 5
OVERSMOOTH = 1.0e4  # the oversmoothed trace of Fig. 3b: the chosen s divided by this


def longest_run(mask: np.ndarray) -> tuple[int, int] | None:
    """``(start, stop)`` of the longest run of True in a 1D mask (first one on ties), None without one."""
    best, start = None, None
    for i, flag in enumerate(np.append(np.asarray(mask, bool), False)):
        if flag and start is None:
            start = i
        elif not flag and start is not None:
            if best is None or i - start > best[1] - best[0]:
                best = (start, i)
            start = None
    return best


def _pick_keypoint(n_doublings: np.ndarray, keypoint_names: Sequence[str], keypoint: str | None) -> int:
    if keypoint is not None:
        if keypoint not in keypoint_names:
            raise ValueError(f"panel keypoint {keypoint!r} is not one of {list(keypoint_names)}")
        return list(keypoint_names).index(keypoint)
    return int(np.argmax((n_doublings > 0).sum(axis=(0, 1))))


@dataclass(frozen=True)
class _Focus:
    """The keypoint the panels draw, in one session: its name, the truth and visibility of it (None on real
    data), and the inflating smoother's squared Mahalanobis distances and doublings of it, all ``(T, V, ...)``."""

    dataset: str
    session: str
    view_names: Sequence[str]
    keypoint: str
    truth: np.ndarray | None  # (T, V, 2)
    visible: np.ndarray | None  # (T, V)
    d2: np.ndarray  # (T, V)
    doublings: np.ndarray  # (T, V)


def panel_tables(
    preds: np.ndarray,
    likelihood: np.ndarray,
    *,
    postprocess,
    dataset: str,
    session: str,
    view_names: Sequence[str],
    keypoint_names: Sequence[str],
    truth: np.ndarray | None = None,
    visible: np.ndarray | None = None,
    keypoint: str | None = None,
    threshold: float = 5.0,
    videos: dict[str, str] | None = None,
) -> dict[str, pd.DataFrame]:
    """``panel_traces``, ``panel_frames`` and ``panel_s_traces`` of one session (module docstring).

    Args:
        preds, likelihood: the ensemble ``(M, T, V, K, 2)`` and ``(M, T, V, K)``.
        postprocess: a linear mvEKS ``postprocess`` node; it runs with ``inflate`` false and true.
        truth, visible: the renderer's ``(T, V, K, 2)`` and ``(T, V, K)`` (None on real data).
        keypoint: the keypoint to draw (None: the most inflated one).
        threshold: the inflation's squared Mahalanobis threshold (the occlusion rule on real data).
        videos: ``{view: video path}`` of the session (written beside the example frames for the figures).
    """
    # lazy: benchmark.smooth brings OmegaConf; the eks and distillation ablations import this without it
    from benchmark.smooth import run_postprocessor

    plain = postprocess.copy()
    plain.inflate = False
    inflated = postprocess.copy()
    inflated.inflate = True
    base = run_postprocessor(plain, preds, likelihood)
    infl = run_postprocessor(inflated, preds, likelihood)
    k = _pick_keypoint(infl.n_doublings, keypoint_names, keypoint)
    focus = _Focus(
        dataset=dataset,
        session=session,
        view_names=view_names,
        keypoint=keypoint_names[k],
        truth=truth[:, :, k] if truth is not None else None,
        visible=visible[:, :, k] if visible is not None else None,
        d2=infl.mahalanobis[:, :, k],
        doublings=infl.n_doublings[:, :, k],
    )
    series = {
        TRACE_METHODS[0]: (base.ens_median[:, :, k], base.ens_var[:, :, k]),
        TRACE_METHODS[1]: (base.mean[:, :, k], base.var[:, :, k]),
        TRACE_METHODS[2]: (infl.mean[:, :, k], infl.var[:, :, k]),
    }
    chosen = _choose_frames(series, focus.d2, focus.doublings, focus.truth)
    strip = _strip(focus.d2, focus.visible, threshold)
    if strip is not None:
        chosen.extend(strip)
    over = inflated.copy()  # the same smoother, s divided by OVERSMOOTH: Fig. 3b's oversmoothed trace
    over.smooth_param = [float(v) for v in np.asarray(infl.s) / OVERSMOOTH]
    smoothed = run_postprocessor(over, preds, likelihood)
    s_series = (
        ("ensemble median", np.nan, base.ens_median[:, :, k]),
        ("chosen s", float(infl.s[k]), infl.mean[:, :, k]),
        (f"chosen s / {OVERSMOOTH:g}", float(infl.s[k]) / OVERSMOOTH, smoothed.mean[:, :, k]),
    )
    return {
        "panel_traces": _trace_table(focus, series),
        "panel_frames": _frame_table(focus, series, chosen, videos or {}),
        "panel_s_traces": _s_trace_table(focus, s_series),
    }


def _entry_columns(focus: _Focus) -> dict:
    """The columns every (frame, view) row of the focus keypoint shares, rows frame-major."""
    T, V = focus.d2.shape
    frame, view = np.meshgrid(np.arange(T), np.arange(V), indexing="ij")
    return {
        "dataset": focus.dataset,
        "session": focus.session,
        "frame": frame.ravel(),
        "view": np.asarray(focus.view_names)[view.ravel()],
        "keypoint": focus.keypoint,
        "truth_x": focus.truth[..., 0].ravel() if focus.truth is not None else np.nan,
        "truth_y": focus.truth[..., 1].ravel() if focus.truth is not None else np.nan,
        "visible": focus.visible.ravel().astype(float) if focus.visible is not None else np.nan,
        "mahalanobis": focus.d2.ravel(),
        "n_doublings": focus.doublings.ravel(),
    }


def _trace_table(focus: _Focus, series: dict) -> pd.DataFrame:
    """``panel_traces``: every frame and view of the focus keypoint for each of ``series`` (``{method: (xy, var)}``,
    ``(T, V, 2)`` each)."""
    shared = _entry_columns(focus)
    return pd.concat(
        [
            pd.DataFrame(
                {
                    **shared,
                    "method": method,
                    "x": xy[..., 0].ravel(),
                    "y": xy[..., 1].ravel(),
                    "var_x": var[..., 0].ravel(),
                    "var_y": var[..., 1].ravel(),
                }
            )
            for method, (xy, var) in series.items()
        ],
        ignore_index=True,
    )


def _frame_table(focus: _Focus, series: dict, chosen: list, videos: dict) -> pd.DataFrame:
    """``panel_frames``: each chosen ``(case, frame, view, rule, score)`` for every method of ``series``, with the
    view's video file."""
    rows = []
    for case, t, v, rule, score in chosen:
        for method, (xy, var) in series.items():
            rows.append(
                {
                    "dataset": focus.dataset,
                    "session": focus.session,
                    "case": case,
                    "frame": t,
                    "view": focus.view_names[v],
                    "keypoint": focus.keypoint,
                    "method": method,
                    "x": xy[t, v, 0],
                    "y": xy[t, v, 1],
                    "var_x": var[t, v, 0],
                    "var_y": var[t, v, 1],
                    "truth_x": focus.truth[t, v, 0] if focus.truth is not None else np.nan,
                    "truth_y": focus.truth[t, v, 1] if focus.truth is not None else np.nan,
                    "mahalanobis": focus.d2[t, v],
                    "n_doublings": focus.doublings[t, v],
                    "rule": rule,
                    "score": score,
                    "video": str(videos.get(focus.view_names[v], "")),
                }
            )
    return pd.DataFrame(rows)


def _s_trace_table(focus: _Focus, s_series) -> pd.DataFrame:
    """``panel_s_traces``: every frame and view of the focus keypoint for each ``(label, s, xy (T, V, 2))``."""
    shared = _entry_columns(focus)
    return pd.concat(
        [
            pd.DataFrame(
                {
                    **{c: shared[c] for c in ("dataset", "session", "frame", "view", "keypoint", "truth_x", "truth_y")},
                    "method": label,
                    "s": s_value,
                    "x": xy[..., 0].ravel(),
                    "y": xy[..., 1].ravel(),
                }
            )
            for label, s_value, xy in s_series
        ],
        ignore_index=True,
    )


def _choose_frames(series, d2, doublings, truth) -> list[tuple[str, int, int, str, float]]:
    """``(case, frame, view, rule, score)`` of the agree / corrected / confident-wrong examples."""
    median, median_var = series[TRACE_METHODS[0]]
    fixed, _ = series[TRACE_METHODS[2]]
    out = []
    finite = np.isfinite(d2)
    worst = np.where(finite.all(axis=1), np.where(finite, d2, -np.inf).max(axis=1), np.inf)
    if np.isfinite(worst).any():
        t = int(np.argmin(worst))
        v = int(np.nanargmax(d2[t]))
        out.append(("agree", t, v, "smallest largest-over-views Mahalanobis distance", float(worst[t])))
    inflated = doublings > 0
    if inflated.any():
        if truth is not None:
            drop = np.where(inflated, pixel_error(median, truth) - pixel_error(fixed, truth), -np.inf)
            rule = "inflated entry with the largest error drop, median to mvEKS + inflation (px)"
        else:
            drop = np.where(inflated, d2, -np.inf)
            rule = "inflated entry with the largest Mahalanobis distance"
        drop = np.where(np.isfinite(drop), drop, -np.inf)
        t, v = np.unravel_index(int(np.argmax(drop)), drop.shape)
        out.append(("corrected", int(t), int(v), rule, float(drop[t, v])))
    sd = np.sqrt(np.nanmean(median_var, axis=-1))
    if np.isfinite(sd).any():
        confident = sd <= np.nanquantile(sd, 0.25)
        if truth is not None:
            wrong = np.where(confident, pixel_error(median, truth), -np.inf)
            rule = "largest median error (px) among entries with ensemble s.d. in the lowest quarter"
        else:
            wrong = np.where(confident, d2, -np.inf)
            rule = "largest Mahalanobis distance among entries with ensemble s.d. in the lowest quarter"
        wrong = np.where(np.isfinite(wrong), wrong, -np.inf)
        if np.isfinite(wrong).any():
            t, v = np.unravel_index(int(np.argmax(wrong)), wrong.shape)
            out.append(("confident_wrong", int(t), int(v), rule, float(wrong[t, v])))
    return out


def _strip(d2, visible, threshold: float) -> list[tuple[str, int, int, str, float]] | None:
    """Frames spread over the longest occlusion of the keypoint in one view."""
    if visible is not None:
        hidden = ~np.asarray(visible, bool)
        rule = "longest run of frames hidden in one view (renderer visibility), frames"
    else:
        hidden = np.nan_to_num(d2, nan=0.0) > threshold
        rule = f"longest run of frames with Mahalanobis distance > {threshold:g} in one view, frames"
    runs = [longest_run(hidden[:, v]) for v in range(hidden.shape[1])]
    lengths = [r[1] - r[0] if r is not None else 0 for r in runs]
    if max(lengths) == 0:
        return None
    v = int(np.argmax(lengths))
    start, stop = runs[v]
    T = hidden.shape[0]
    margin = max(1, (stop - start) // 2)
    frames = np.unique(np.linspace(max(0, start - margin), min(T - 1, stop - 1 + margin), STRIP_FRAMES).round())
    return [("strip", int(t), v, rule, float(stop - start)) for t in frames.astype(int)]
