"""What distinguishes the network methods: architecture plus training options (one `MethodSpec`).

A method config (``benchmark/conf/method/<name>.yaml``) instantiates one of these through its
factory (``methods.networks.svt.make_method`` or ``methods.networks.mvt.make_method``). Iteration
numbers in a spec are those of the paper's 5000-iteration recipe; training scales them to the
profile's iteration count (:meth:`MethodSpec.scaled`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from methods.errors import BenchUserError

__all__ = ["MethodSettingError", "PatchMaskSpec", "ViewMaskSpec", "Augment3DSpec", "MethodSpec", "RECIPE_ITERATIONS"]


class MethodSettingError(BenchUserError, ValueError):
    """A method setting out of range (a bad `method.*` or `train.mvt_calibrated_augment` override)."""


RECIPE_ITERATIONS = 5000


@dataclass(frozen=True)
class PatchMaskSpec:
    """Patch masking curriculum: none before ``start``, then ``ratio[0] -> ratio[1]`` linearly by ``end``."""

    start: int = 700
    end: int = 5000
    ratio: tuple[float, float] = (0.1, 0.5)
    patch: int | None = None  # mask patch side in network pixels; None = the backbone's patch size


@dataclass(frozen=True)
class ViewMaskSpec:
    """View masking curriculum: one random view from ``one_from``, two from ``two_from`` (when V > 2)."""

    one_from: int = 800
    two_from: int = 2900


@dataclass(frozen=True)
class Augment3DSpec:
    """3D augmentation: scale by U(scale) about the median, translate by U(-t, t) x extent per axis.

    ``labels``: ``affine`` (default) moves each label with its view's image warp, so heatmap targets
    match the warped pixels exactly; ``reprojected`` uses the reprojections of the augmented 3D pose
    (exactly consistent in 3D, but a
    similarity warp cannot follow perspective exactly: on synth-fly at 64x64 they sit a median 0.2 px,
    95th percentile 0.8 px, worst 2.6 px away from where the warped image shows the keypoint). Under
    either rule the 3D loss's ground truth is the augmented 3D pose itself (`augment_3d`), where two
    views still see the keypoint.
    """

    scale: tuple[float, float] = (0.8, 1.2)
    translate: float = 0.25
    labels: str = "affine"

    def __post_init__(self) -> None:
        if self.labels not in ("affine", "reprojected"):
            raise MethodSettingError(f"augment_3d.labels must be 'affine' or 'reprojected', got {self.labels!r}")


@dataclass(frozen=True)
class MethodSpec:
    """A network method.

    Attributes:
        name: the method's registered name (its config file's stem).
        architecture: ``svt`` (views independent) or ``mvt`` (all views' tokens in one sequence).
        geometric_augment: per-view geometric augmentation (rotation, elastic, crop-and-pad); the
            paper applies it to single-view models only.
        photometric_augment: the Appendix's photometric set, per view.
        patch_mask, view_mask: masking curricula (None = off).
        augment_3d: 3D augmentation (None = off); needs calibration.
        augment_3d_if_calibrated: the 3D augmentation runs where the data is calibrated and is left out where
            it is not, so the method also trains on uncalibrated data (MVT and MVT + patch masking: paper
            Appendix C gives calibrated multi-view models the 3D augmentation, uncalibrated ones none).
        calibrated_augment: how a method with ``augment_3d`` augments calibrated data: ``3d``, the 3D
            augmentation (the paper's rule), or ``per_view``, the per-view geometric augmentation in its place,
            the 3D loss then triangulating each view's predictions mapped back through that view's warp
            (profile=cpu, measured on v2 synth-fly: README and ``benchmark/conf/profile/cpu.yaml``).
        loss_3d_log_weight: log of the 3D loss weight (paper: 0.3, i.e. weight e^0.3); None = no 3D loss.
        loss_3d_cap: a camera pair's squared 3D error (in pose extents², `loss3d.triangulation_loss`) above
            which the pair adds this constant and no gradient; None = no cap. Ignored under ``loss_3d="paper"``.
        loss_3d: ``suite``: the 3D error in pose extents², capped per pair at ``loss_3d_cap`` (this suite's
            additions); ``paper``: the paper's plain mean squared error in the calibration's units, no
            normalisation, no cap (Appendix "3D loss").
        head_channels: width of the heatmap head's upsampling blocks (None = the profile's).
    """

    name: str
    architecture: Literal["svt", "mvt"]
    geometric_augment: bool = False
    photometric_augment: bool = True
    patch_mask: PatchMaskSpec | None = None
    view_mask: ViewMaskSpec | None = None
    augment_3d: Augment3DSpec | None = None
    augment_3d_if_calibrated: bool = False
    calibrated_augment: Literal["3d", "per_view"] = "3d"
    loss_3d_log_weight: float | None = None
    loss_3d_cap: float | None = None
    loss_3d: Literal["suite", "paper"] = "suite"
    head_channels: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.architecture not in ("svt", "mvt"):
            raise MethodSettingError(
                f"method {self.name!r}: architecture must be 'svt' or 'mvt', got {self.architecture!r}"
            )
        if self.architecture == "svt" and (self.patch_mask or self.view_mask):
            raise MethodSettingError(f"method {self.name!r}: masking needs the multi-view architecture (mvt)")
        if self.calibrated_augment not in ("3d", "per_view"):
            raise MethodSettingError(
                f"method {self.name!r}: calibrated_augment (train.mvt_calibrated_augment) must be '3d' or "
                f"'per_view', got {self.calibrated_augment!r}"
            )
        if self.loss_3d not in ("suite", "paper"):
            raise MethodSettingError(f"method {self.name!r}: loss_3d must be 'suite' or 'paper', got {self.loss_3d!r}")
        if self.geometric_augment and self.augment_3d is not None:
            raise MethodSettingError(
                f"method {self.name!r}: per-view geometric augmentation and the 3D augmentation both warp the views; "
                f"turn one of them off (calibrated_augment chooses between them)"
            )

    @property
    def needs_calibration(self) -> bool:
        return (
            self.augment_3d is not None and not self.augment_3d_if_calibrated
        ) or self.loss_3d_log_weight is not None

    def for_data(self, calibrated: bool) -> MethodSpec:
        """The spec that trains on calibrated (or uncalibrated) data: an optional 3D augmentation
        (``augment_3d_if_calibrated``) is dropped where there is no calibration; with
        ``calibrated_augment="per_view"`` the 3D augmentation gives way to the per-view geometric one where
        there is (the 3D loss then triangulates each view's points mapped back through its warp)."""
        if self.augment_3d is None:
            return self
        if not calibrated:
            return dataclasses.replace(self, augment_3d=None) if self.augment_3d_if_calibrated else self
        if self.calibrated_augment == "per_view":
            return dataclasses.replace(self, augment_3d=None, geometric_augment=True)
        return self

    @property
    def loss_3d_weight(self) -> float:
        return 0.0 if self.loss_3d_log_weight is None else math.exp(self.loss_3d_log_weight)

    def scaled(self, iterations: int) -> MethodSpec:
        """The spec with every curriculum iteration scaled by ``iterations / 5000``."""
        f = iterations / RECIPE_ITERATIONS
        pm, vm = self.patch_mask, self.view_mask
        return dataclasses.replace(
            self,
            patch_mask=None
            if pm is None
            else dataclasses.replace(pm, start=round(pm.start * f), end=round(pm.end * f)),
            view_mask=None if vm is None else ViewMaskSpec(round(vm.one_from * f), round(vm.two_from * f)),
        )

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> MethodSpec:
        d = dict(d)
        for key, sub in (("patch_mask", PatchMaskSpec), ("view_mask", ViewMaskSpec), ("augment_3d", Augment3DSpec)):
            if d.get(key) is not None and not isinstance(d[key], sub):
                value = dict(d[key])
                for k in ("ratio", "scale"):
                    if k in value:
                        value[k] = tuple(float(x) for x in value[k])
                d[key] = sub(**value)
        return cls(**d)


def build_spec(name: str, architecture: str, **options: Any) -> MethodSpec:
    """Shared body of the factories: config mappings -> spec dataclasses."""
    return MethodSpec.from_dict({"name": name, "architecture": architecture, **options})
