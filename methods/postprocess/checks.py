"""Checks of the post-processors' settings, run first by each public entry point (`eks_linear`,
`eks_nonlinear`, `anipose_triangulation`), so a bad value fails at once, named, instead of deep inside the
smoother (or not at all: ``inflate="no"`` is truthy, a string ``smooth_param`` fails in numpy after the fit).

`check_settings` knows every setting of the smoothers; a caller with a config (``bench smooth``) runs it
on the configured values as soon as the ensemble's view and keypoint counts are known, and prefixes the
setting's config key to the message.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from numbers import Integral, Real
from typing import Any

import numpy as np

from methods.errors import BenchUserError
from methods.postprocess.s_rules import S_RULES

__all__ = ["ROBUST_LOSSES", "PostprocessSettingError", "check_settings"]

ROBUST_LOSSES = ("soft_l1", "huber", "linear")  # Anipose's reprojection losses (`methods.postprocess.anipose`)


class PostprocessSettingError(BenchUserError, ValueError):
    """A post-processor setting out of range or of the wrong type; ``setting`` names it (``adam.lr``)."""

    def __init__(self, setting: str, value: Any, reason: str):
        self.setting, self.value, self.reason = setting, value, reason
        shown = value if isinstance(value, str) else repr(value.tolist() if isinstance(value, np.ndarray) else value)
        super().__init__(f"{setting}={shown}: {reason}")


def _is_int(v: Any) -> bool:
    return isinstance(v, Integral) and not isinstance(v, (bool, np.bool_))


def _is_real(v: Any) -> bool:
    return isinstance(v, Real) and not isinstance(v, (bool, np.bool_)) and math.isfinite(float(v))


def _smooth_param(value: Any, n_keypoints: int | None) -> None:
    if value is None:
        return
    what = "null (choose s by Adam), a positive number or a list of positive numbers, one per keypoint"
    if isinstance(value, str) or isinstance(value, (bool, np.bool_)):
        raise PostprocessSettingError("smooth_param", value, f"must be {what}")
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise PostprocessSettingError("smooth_param", value, f"must be {what}") from None
    if array.ndim > 1 or np.asarray(value).dtype.kind not in "iuf":
        raise PostprocessSettingError("smooth_param", value, f"must be {what}")
    if not np.all(np.isfinite(array) & (array > 0)):
        raise PostprocessSettingError(
            "smooth_param", value, "s must be positive and finite (0 would freeze the latent)"
        )
    if array.ndim == 1 and n_keypoints is not None and array.size not in (1, n_keypoints):
        raise PostprocessSettingError(
            "smooth_param", value, f"a list needs one value per keypoint ({n_keypoints}), got {array.size}"
        )


def _adam(value: Any) -> None:
    fields = value._asdict() if hasattr(value, "_asdict") else dict(value) if isinstance(value, Mapping) else None
    if fields is None:
        raise PostprocessSettingError("adam", value, "must be an AdamConfig (lr, max_iter, tol)")
    for name, ok, reason in (
        ("lr", lambda v: _is_real(v) and v > 0, "must be a positive number"),
        ("max_iter", lambda v: _is_int(v) and v >= 1, "must be an integer >= 1"),
        ("tol", lambda v: _is_real(v) and v > 0, "must be a positive number"),
    ):
        if name in fields and not ok(fields[name]):
            raise PostprocessSettingError(f"adam.{name}", fields[name], reason)


def _pairs(name: str, value: Any, n_keypoints: int | None) -> None:
    try:
        pairs = [tuple(int(i) for i in pair) for pair in value]
    except (TypeError, ValueError):
        raise PostprocessSettingError(name, value, "must be a list of keypoint-index pairs [[a, b], ...]") from None
    for pair in pairs:
        out_of_range = n_keypoints is not None and not all(0 <= i < n_keypoints for i in pair)
        if len(pair) != 2 or pair[0] == pair[1] or out_of_range:
            keypoints = f" of {n_keypoints}" if n_keypoints is not None else ""
            raise PostprocessSettingError(name, value, f"{list(pair)} is not a pair of distinct keypoints{keypoints}")


def check_settings(settings: Mapping[str, Any], n_views: int | None = None, n_keypoints: int | None = None) -> None:
    """Refuse a smoother setting of the wrong type or out of range; names it are not looked at.

    Args:
        settings: setting name -> value (``n_latent``, ``smooth_param``, ``inflate``, ``threshold``,
            ``max_doublings``, ``pca_quantile``, ``s_fit_frames``, ``adam``, ``s_rule``, ``model_misfit``, and
            Anipose's ``constraints``, ``constraints_weak``, ``reproj_loss``, ``reproj_error_threshold``,
            ``scale_smooth``, ``scale_length``, ``scale_length_weak``, ``n_deriv_smooth``, ``score_threshold``).
        n_views: V, when known: ``n_latent`` must satisfy ``1 <= d < 2V``.
        n_keypoints: K, when known: a list ``smooth_param`` has 1 or K values; constraints index keypoints < K.

    Raises:
        PostprocessSettingError: the first bad setting, with its value and the rule.
    """
    for name, value in settings.items():
        if name == "n_latent":
            if not _is_int(value) or value < 1:
                raise PostprocessSettingError(name, value, "the latent dimension d must be an integer >= 1")
            if n_views is not None and value >= 2 * n_views:
                raise PostprocessSettingError(
                    name, value, f"must satisfy 1 <= n_latent < 2V = {2 * n_views} ({n_views} views)"
                )
        elif name == "smooth_param":
            _smooth_param(value, n_keypoints)
        elif name in ("inflate", "model_misfit") and not isinstance(value, (bool, np.bool_)):
            raise PostprocessSettingError(name, value, "must be true or false")
        elif name == "threshold" and not (_is_real(value) and value > 0):
            raise PostprocessSettingError(name, value, "the squared-Mahalanobis threshold must be a positive number")
        elif name == "max_doublings" and not (_is_int(value) and value >= 0):
            raise PostprocessSettingError(name, value, "must be an integer >= 0")
        elif name == "pca_quantile" and not (_is_real(value) and 0 < value <= 1):
            raise PostprocessSettingError(name, value, "must be a fraction in (0, 1]")
        elif name == "s_fit_frames" and not (value is None or (_is_int(value) and value >= 1)):
            raise PostprocessSettingError(name, value, "must be null (all frames) or an integer >= 1")
        elif name == "adam":
            _adam(value)
        elif name == "s_rule" and value not in S_RULES:
            raise PostprocessSettingError(name, value, f"must be one of {', '.join(S_RULES)}")
        elif name in ("constraints", "constraints_weak"):
            _pairs(name, value, n_keypoints)
        elif name == "reproj_loss" and value not in ROBUST_LOSSES:
            raise PostprocessSettingError(name, value, f"must be one of {', '.join(ROBUST_LOSSES)}")
        elif name == "reproj_error_threshold" and not (_is_real(value) and value > 0):
            raise PostprocessSettingError(name, value, "the robust loss's scale must be a positive number of pixels")
        elif name in ("scale_smooth", "scale_length", "scale_length_weak") and not (_is_real(value) and value >= 0):
            raise PostprocessSettingError(name, value, "must be a number >= 0")
        elif name == "n_deriv_smooth" and not (_is_int(value) and value >= 1):
            raise PostprocessSettingError(name, value, "must be an integer >= 1")
        elif name == "score_threshold" and not (_is_real(value) and 0 <= value <= 1):
            raise PostprocessSettingError(name, value, "must be a likelihood in [0, 1]")
