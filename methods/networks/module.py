"""Lightning module: one training step of every network method, delegating the math to the
augmentation, masking, heatmap and 3D-loss modules.

Training step (paper Appendix "Pose estimation training"):
    images (B, V, 3, H, W) uint8 -> [0, 1]
    -> per-view geometric augmentation (single-view methods; multi-view ones with
       ``calibrated_augment=per_view`` on calibrated data) -> per-view photometric augmentation
    -> patch masking / view masking (curricula of the global step) -> network -> logits (B, V, K, h, w)
    loss = heatmap MSE (softmax heatmaps vs Gaussian targets)
         + e^{log w} * 3D loss (soft-argmax -> back through the view's geometric warp, if any -> original
           pixels -> pairwise triangulation)  [3D methods]
Adam, lr 1e-3 halved at the (scaled) milestones 2000 / 3000 / 4000; the backbone is frozen for the
first (scaled) 400 iterations. Validation: no augmentation or masking; ``val/loss`` (the same
objective) picks the best checkpoint, ``val/pixel_error`` is logged in original pixels.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import lightning as L
import torch

from methods.networks import augment, masking
from methods.networks.heads import gaussian_targets, heatmap_loss, soft_argmax
from methods.networks.loss3d import rig_from_batch, to_original, triangulation_loss
from methods.networks.method import RECIPE_ITERATIONS, MethodSpec
from methods.networks.model import NetworkSpec, PoseNetwork

__all__ = ["Schedule", "PoseModule"]


@dataclass
class Schedule:
    """Optimization schedule at the paper's recipe; :meth:`scaled` maps it to ``iterations``."""

    iterations: int = RECIPE_ITERATIONS
    lr: float = 1e-3
    milestones: list[int] = field(default_factory=lambda: [2000, 3000, 4000])
    gamma: float = 0.5
    freeze_backbone: int = 400
    heatmap_sigma: float = 1.25

    def scaled(self, iterations: int) -> Schedule:
        f = iterations / RECIPE_ITERATIONS
        return dataclasses.replace(
            self,
            iterations=int(iterations),
            milestones=[max(1, round(m * f)) for m in self.milestones],
            freeze_backbone=round(self.freeze_backbone * f),
        )


class PoseModule(L.LightningModule):
    """Heatmap pose estimation for one :class:`MethodSpec` (already scaled to the schedule)."""

    def __init__(self, network: dict[str, Any], method: dict[str, Any], schedule: dict[str, Any]) -> None:
        super().__init__()
        self.save_hyperparameters()
        self.network_spec = NetworkSpec.from_dict(network)
        self.method = MethodSpec.from_dict(method)
        self.schedule = Schedule(**schedule)
        self.net = PoseNetwork(self.network_spec)
        patch = self.method.patch_mask.patch if self.method.patch_mask else None
        self.mask_patch = int(patch or self.net.backbone.patch_size or 16)
        self._frozen: bool | None = None

    # --- inference ---------------------------------------------------------------------------------
    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """Logits ``(B, V, K, h, w)`` of images ``(B, V, 3, H, W)`` (uint8 or float in [0, 1])."""
        if images.dtype == torch.uint8:
            images = images.float() / 255.0
        return self.net(images)

    def decode(
        self, logits: torch.Tensor, orig_from_net: torch.Tensor, confidence: bool = True
    ) -> dict[str, torch.Tensor]:
        """Soft argmax in original pixels ``xy (B, V, K, 2)``, ``confidence (B, V, K)`` (None with
        ``confidence=False``: the losses do not use it), network px."""
        with torch.autocast(self.device.type, enabled=False):
            xy_net, confidence, prob = soft_argmax(
                logits.float(), self.network_spec.heatmap_stride, self.network_spec.decode_window, confidence
            )
            xy = to_original(xy_net.double(), orig_from_net)
        return {"xy": xy, "xy_net": xy_net, "confidence": confidence, "prob": prob}

    @torch.no_grad()
    def predict_batch(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        out = self.decode(self(batch["images"]), batch["orig_from_net"])
        return {"xy": out["xy"], "confidence": out["confidence"]}

    # --- training ------------------------------------------------------------------------------------
    def _augment(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor, augment.Warp | None]:
        """Augmented images and labels, and the per-view geometric warp (None without one) as ``(B*V, ...)``.

        In full precision under any autocast (augmentation prepares the data; under bf16 autocast the
        photometric convolutions would write bf16 into the float32 batch).
        """
        with torch.autocast(self.device.type, enabled=False):
            if "augmented" in batch:  # a loader's workers did the geometric and photometric part (`LoaderAugment`)
                images, keypoints, warp = batch["images"], batch["keypoints"].float(), augment.warp_of_batch(batch)
            else:
                images, keypoints, warp = augment.augment_views(
                    batch["images"], batch["keypoints"], self.method.geometric_augment, self.method.photometric_augment
                )
            v = images.shape[1]
            step = int(self.global_step)
            ratio = masking.patch_mask_ratio(step, self.method.patch_mask)
            if ratio > 0:
                images, _ = masking.mask_patches(images, ratio, self.mask_patch)
            n_views = masking.views_to_mask(step, v, self.method.view_mask)
            if n_views > 0:
                images, _ = masking.mask_views(images, n_views)
            return images, keypoints, warp

    def _losses(
        self,
        logits: torch.Tensor,
        keypoints: torch.Tensor,
        batch: dict[str, torch.Tensor],
        warp: augment.Warp | None = None,
    ) -> dict:
        """Heatmap loss (and the 3D loss); ``warp``: the per-view augmentation's, whose inverse takes the
        predictions back to the frames the cameras saw before they are triangulated."""
        decoded = self.decode(logits, batch["orig_from_net"], confidence=False)
        with torch.autocast(self.device.type, enabled=False):
            target, valid = gaussian_targets(
                keypoints, logits.shape[-2:], self.network_spec.heatmap_stride, self.schedule.heatmap_sigma
            )
            losses = {"heatmap": heatmap_loss(decoded["prob"], target, valid)}
            total = losses["heatmap"]
            if self.method.loss_3d_log_weight is not None:
                xy = decoded["xy"]
                if warp is not None:
                    xy_net = decoded["xy_net"]
                    unwarped = warp.to_source(xy_net.reshape(-1, *xy_net.shape[2:])).reshape(xy_net.shape)
                    xy = to_original(unwarped.double(), batch["orig_from_net"])
                losses["3d"] = triangulation_loss(
                    xy,
                    batch["points3d"],
                    rig_from_batch(batch),
                    batch["has_rig"],
                    view_valid=torch.isfinite(keypoints).all(-1),
                    cap=None if self.method.loss_3d == "paper" else self.method.loss_3d_cap,
                    normalize=self.method.loss_3d != "paper",
                )
                total = total + self.method.loss_3d_weight * losses["3d"].float()
            losses["loss"] = total
        losses["decoded"] = decoded
        return losses

    def _set_backbone_frozen(self, frozen: bool) -> None:
        if frozen != self._frozen:
            for p in self.net.backbone.parameters():
                p.requires_grad_(not frozen)
            self._frozen = frozen

    def on_train_batch_start(self, batch: Any, batch_idx: int) -> None:
        self._set_backbone_frozen(self.global_step < self.schedule.freeze_backbone)

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        images, keypoints, warp = self._augment(batch)
        losses = self._losses(self(images), keypoints, batch, warp)
        n = images.shape[0]
        self.log("train/loss", losses["loss"], batch_size=n, prog_bar=True)
        self.log("train/heatmap_loss", losses["heatmap"], batch_size=n)
        if "3d" in losses:
            self.log("train/loss_3d", losses["3d"], batch_size=n)
        return losses["loss"]

    def validation_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        keypoints = batch["keypoints"].float()
        losses = self._losses(self(batch["images"]), keypoints, batch)
        true = to_original(keypoints.double(), batch["orig_from_net"])
        err = torch.linalg.vector_norm(losses["decoded"]["xy"] - true, dim=-1)
        finite = torch.isfinite(err)
        n = keypoints.shape[0]
        # sync_dist: under DDP every rank sees the same validation loss, so the best checkpoint is chosen on all
        # of the validation data (one device: no cost)
        self.log("val/loss", losses["loss"], batch_size=n, prog_bar=True, sync_dist=True)
        if bool(finite.any()):
            self.log("val/pixel_error", err[finite].mean(), batch_size=int(finite.sum()), sync_dist=True)

    def configure_optimizers(self):
        optimizer = torch.optim.Adam(self.parameters(), lr=self.schedule.lr)
        scheduler = torch.optim.lr_scheduler.MultiStepLR(optimizer, self.schedule.milestones, self.schedule.gamma)
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": scheduler, "interval": "step"}}
