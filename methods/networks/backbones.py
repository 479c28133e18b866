"""Backbones through timm: any timm model name, at the views' input size, with weights from the
timm hub (online), from a local file (offline labs), or random init.

A backbone maps images ``(N, 3, H, W)`` (already normalized) to a feature grid ``(N, C, h, w)`` at a
fixed stride. ViT-family models (timm ``VisionTransformer``: DINO, MAE, DeiT, ...) additionally expose
their token pipeline (:meth:`Backbone.embed`, :meth:`Backbone.encode`) so the multi-view transformer can
run every view's patch tokens as one sequence (``methods.networks.mvt``).

Weights, in order of precedence:
    * ``weights=<path>``: a safetensors file or a torch state dict (optionally wrapped in ``state_dict``
      or ``model``), loaded through timm's own pretrained-loading path, so position embeddings are
      resampled to the input size and classifier weights are dropped exactly as for hub weights. timm
      takes a saved position embedding for a square token grid; a ViT safetensors file written by
      :func:`save_vit_weights` records its grid (``pos_embed_grid`` metadata, e.g. ``8x12``), and is
      resampled from that grid to the input's instead (a grid that is not square and not recorded is
      refused, naming the file);
    * ``pretrained=True``: the timm hub (Hugging Face); weights already in the local hub cache load
      offline. Without network and without a cached copy this fails at once with
      :class:`BackboneWeightsError`, naming both ways out;
    * ``pretrained=False``: random init (the CPU and smoke profiles).
"""

from __future__ import annotations

import contextlib
import math
import os
import socket
import threading
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from jaxtyping import Float
from torch import nn

from methods.errors import BenchUserError

__all__ = [
    "BackboneSpec",
    "Backbone",
    "BackboneWeightsError",
    "build_backbone",
    "hub_reachable",
    "registered_as_vit",
    "save_vit_weights",
    "POS_EMBED_GRID",
]

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
HUB_HOST = ("huggingface.co", 443)
POS_EMBED_GRID = "pos_embed_grid"  # safetensors metadata key: the saved position embedding's token grid "HxW"


class BackboneWeightsError(BenchUserError, RuntimeError):
    """Pretrained weights were asked for but cannot be obtained (offline, no local file)."""


@dataclass
class BackboneSpec:
    """What to build.

    Attributes:
        name: timm model name, e.g. ``vit_small_patch16_224.dino`` or ``resnet50``.
        pretrained: load pretrained weights (hub or ``weights``).
        weights: path of a local checkpoint (safetensors or torch state dict); implies pretrained.
        kwargs: extra ``timm.create_model`` arguments (e.g. ``embed_dim``, ``depth``, ``num_heads``,
            ``patch_size`` for a small ViT); applied to ViT-family models only when ``vit_only_kwargs``.
        vit_only_kwargs: drop ``kwargs`` for non-ViT models (profiles shrink ViTs through ``kwargs``).
        resnet_kwargs: extra ``timm.create_model`` arguments for timm ResNet-family models only (the smoke
            profile shrinks ResNet-50 with ``layers`` and ``channels``).
    """

    name: str = "vit_small_patch16_224.dino"
    pretrained: bool = True
    weights: str | None = None
    kwargs: dict[str, Any] = field(default_factory=dict)
    vit_only_kwargs: bool = True
    resnet_kwargs: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> BackboneSpec:
        cfg = dict(cfg)
        unknown = set(cfg) - {"name", "pretrained", "weights", "kwargs", "vit_only_kwargs", "resnet_kwargs"}
        if unknown:
            raise ValueError(f"backbone config: unknown keys {sorted(unknown)}")
        return cls(
            name=str(cfg.get("name", cls.name)),
            pretrained=bool(cfg.get("pretrained", True)),
            weights=None if cfg.get("weights") in (None, "") else str(cfg["weights"]),
            kwargs=dict(cfg.get("kwargs") or {}),
            vit_only_kwargs=bool(cfg.get("vit_only_kwargs", True)),
            resnet_kwargs=dict(cfg.get("resnet_kwargs") or {}),
        )


def hub_reachable(timeout: float = 2.0) -> bool:
    """Whether the timm hub answers a TCP connection within ``timeout`` seconds.

    ``HF_HUB_OFFLINE=1`` (the Hugging Face switch) answers False without trying. The probe runs in
    a thread so a hanging DNS lookup cannot stall the caller past ``timeout``.
    """
    if os.environ.get("HF_HUB_OFFLINE", "").lower() in ("1", "true", "yes"):
        return False
    result: list[bool] = []

    def probe() -> None:
        try:
            with socket.create_connection(HUB_HOST, timeout=timeout):
                result.append(True)
        except OSError:
            result.append(False)

    thread = threading.Thread(target=probe, daemon=True)
    thread.start()
    thread.join(timeout + 0.5)
    return bool(result and result[0])


def _cached_on_disk(name: str) -> bool:
    """Whether the hub weights of ``name`` are already in the local Hugging Face cache."""
    # lazy: timm (on top of torch), only where a backbone is built or looked up
    import timm

    try:
        hub_id = timm.models.get_pretrained_cfg(name).hf_hub_id
        # lazy: huggingface_hub, only to look in its cache (in the try: no hub client, not cached)
        from huggingface_hub import try_to_load_from_cache
    except Exception:  # noqa: BLE001 - no pretrained cfg or no hub client: not cached
        return False
    if not hub_id:
        return False
    for filename in ("model.safetensors", "pytorch_model.bin", "open_clip_pytorch_model.bin"):
        if isinstance(try_to_load_from_cache(hub_id, filename), str):
            return True
    return False


@contextlib.contextmanager
def _hub_offline():
    old = os.environ.get("HF_HUB_OFFLINE")
    os.environ["HF_HUB_OFFLINE"] = "1"
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("HF_HUB_OFFLINE", None)
        else:
            os.environ["HF_HUB_OFFLINE"] = old


def _offline_error(name: str) -> BackboneWeightsError:
    return BackboneWeightsError(
        f"backbone {name!r}: pretrained=true but the timm hub cannot be reached and no cached copy exists. "
        f"Either give a local checkpoint with `backbone.weights=<path to .safetensors or torch state dict>`, "
        f"or train from random init with `backbone.pretrained=false`."
    )


def _create(name: str, pretrained: bool, overlay: dict | None, kwargs: dict) -> nn.Module:
    # lazy: timm (on top of torch), only where a backbone is built
    import timm

    try:
        return timm.create_model(name, pretrained=pretrained, pretrained_cfg_overlay=overlay, num_classes=0, **kwargs)
    except TypeError as error:  # e.g. img_size for a CNN
        if "img_size" in kwargs and "img_size" in str(error):
            kwargs = {k: v for k, v in kwargs.items() if k != "img_size"}
            return timm.create_model(
                name, pretrained=pretrained, pretrained_cfg_overlay=overlay, num_classes=0, **kwargs
            )
        raise


def _is_vit(model: nn.Module) -> bool:
    # lazy: timm (on top of torch), only where a backbone is built
    from timm.models.vision_transformer import VisionTransformer

    return isinstance(model, VisionTransformer)


def _create_timm(spec: BackboneSpec, image_size: tuple[int, int]) -> nn.Module:
    """``timm.create_model`` with the weights policy of the module docstring."""
    # lazy: timm (on top of torch), only where a backbone is built
    import timm

    if not timm.is_model(spec.name.split(".")[0]):
        # kept here: this module's syntax tree is hashed into the shipped pretrained backbone's key
        import difflib

        close = difflib.get_close_matches(spec.name.split(".")[0], timm.list_models(), n=3)
        raise ValueError(f"backbone {spec.name!r} is not a timm model; closest timm names: {close}")
    kwargs = dict(spec.kwargs)
    if spec.vit_only_kwargs and not registered_as_vit(spec.name):
        kwargs = {}
    if spec.resnet_kwargs and _entry_module(spec.name) == "timm.models.resnet":
        kwargs.update(spec.resnet_kwargs)
    kwargs["img_size"] = tuple(int(s) for s in image_size)
    if spec.weights is not None:
        path = Path(spec.weights).expanduser()
        if not path.is_file():
            raise FileNotFoundError(f"backbone {spec.name!r}: weights file {path} does not exist")
        grid = _recorded_grid(path)
        if grid is not None:
            return _create_from_gridded_file(spec.name, path, grid, kwargs)
        _refuse_unrecorded_non_square(path)
        return _create(spec.name, True, {"file": str(path)}, kwargs)
    if not spec.pretrained:
        return _create(spec.name, False, None, kwargs)
    if _cached_on_disk(spec.name):
        with _hub_offline():
            return _create(spec.name, True, None, kwargs)
    if not hub_reachable():
        raise _offline_error(spec.name)
    try:
        return _create(spec.name, True, None, kwargs)
    except (OSError, ConnectionError) as error:  # the hub went away mid-download
        raise _offline_error(spec.name) from error


def save_vit_weights(
    path: str | Path, state_dict: Mapping[str, torch.Tensor], grid: tuple[int, int], metadata: Mapping[str, str] = {}
) -> None:
    """Write a ViT's timm state dict as safetensors with its position embedding's token ``grid`` (rows, columns)
    recorded, so :class:`Backbone` resamples it from that grid to any input's (timm alone assumes a square one)."""
    # kept here: this module's syntax tree is hashed into the shipped pretrained backbone's key
    from safetensors.torch import save

    # kept here: this module's syntax tree is hashed into the shipped pretrained backbone's key
    from methods.fsutil import atomic_write_bytes

    tensors = {k: v.detach().contiguous() for k, v in state_dict.items()}
    data = save(tensors, metadata={**dict(metadata), POS_EMBED_GRID: f"{int(grid[0])}x{int(grid[1])}"})
    atomic_write_bytes(path, data)  # mode 0644 less the umask, as every file the suite writes (safetensors: 0600)


def _recorded_grid(path: Path) -> tuple[int, int] | None:
    """The token grid a safetensors file records (:func:`save_vit_weights`); None for any other file."""
    if path.suffix != ".safetensors":
        return None
    # kept here: this module's syntax tree is hashed into the shipped pretrained backbone's key
    from safetensors import safe_open

    with safe_open(str(path), framework="pt") as f:
        value = (f.metadata() or {}).get(POS_EMBED_GRID)
    if value is None:
        return None
    try:
        rows, cols = (int(v) for v in value.lower().split("x"))
    except ValueError:
        raise BackboneWeightsError(f"{path}: metadata {POS_EMBED_GRID}={value!r} is not <rows>x<columns>") from None
    return rows, cols


def _refuse_unrecorded_non_square(path: Path) -> None:
    """A safetensors position embedding timm cannot place: neither its token count nor that count less one
    class token is a square, and no grid is recorded (timm would stop deep in its resampling)."""
    if path.suffix != ".safetensors":
        return
    # kept here: this module's syntax tree is hashed into the shipped pretrained backbone's key
    from safetensors import safe_open

    with safe_open(str(path), framework="pt") as f:
        if "pos_embed" not in f.keys():
            return
        tokens = int(f.get_slice("pos_embed").get_shape()[1])
    if not any(n > 0 and math.isqrt(n) ** 2 == n for n in (tokens, tokens - 1)):
        raise BackboneWeightsError(
            f"{path}: its position embedding of {tokens} tokens is not square and the file records no "
            f"{POS_EMBED_GRID} metadata, so it cannot be resampled; write it with "
            f"methods.networks.backbones.save_vit_weights(path, state_dict, grid)"
        )


def _create_from_gridded_file(name: str, path: Path, grid: tuple[int, int], kwargs: dict) -> nn.Module:
    """A random-init timm ViT at the asked size, then the file's weights, its position embedding resampled from
    the recorded ``grid`` to the model's own (bicubic, as timm resamples hub weights)."""
    # lazy: timm (on top of torch), only for a gridded weights file
    from safetensors.torch import load_file
    from timm.layers import resample_abs_pos_embed

    model = _create(name, False, None, kwargs)
    state = load_file(str(path))
    if "pos_embed" in state and getattr(model, "pos_embed", None) is not None:
        prefix = 0 if getattr(model, "no_embed_class", False) else int(getattr(model, "num_prefix_tokens", 0))
        saved = state["pos_embed"]
        if saved.shape[1] - prefix != grid[0] * grid[1]:
            raise BackboneWeightsError(
                f"{path}: pos_embed holds {saved.shape[1] - prefix} patch tokens, not the recorded grid "
                f"{grid[0]}x{grid[1]}"
            )
        target = tuple(int(g) for g in model.patch_embed.grid_size)
        if target != tuple(grid):
            saved = resample_abs_pos_embed(saved, list(target), list(grid), num_prefix_tokens=prefix)
        state["pos_embed"] = saved
    own = model.state_dict()
    state = {k: v for k, v in state.items() if not k.startswith("head.") or k in own}
    missing, unexpected = model.load_state_dict(state, strict=False)
    if unexpected or [k for k in missing if not k.startswith("head")]:
        raise BackboneWeightsError(
            f"{path}: does not fit backbone {name!r} with {kwargs}: missing {sorted(missing)[:4]}, "
            f"unexpected {sorted(unexpected)[:4]}"
        )
    return model


def _entry_module(name: str) -> str:
    # lazy: timm (on top of torch), only where a backbone is looked up
    import timm

    return timm.models.model_entrypoint(name.split(".")[0]).__module__


def registered_as_vit(name: str) -> bool:
    """Whether timm builds ``name`` with its ``VisionTransformer`` class (without building it)."""
    return _entry_module(name) == "timm.models.vision_transformer"


class Backbone(nn.Module):
    """A timm model as a feature extractor ``(N, 3, H, W) -> (N, C, H / stride, W / stride)``.

    Attributes:
        model: the timm model (classifier removed).
        is_vit: True for timm ``VisionTransformer`` models (token pipeline available).
        channels: C of the feature grid.
        stride: input pixels per feature cell.
        patch_size: ViT patch size (None for other models).
        mean, std: the normalization of the pretrained weights (ImageNet for random init).
    """

    def __init__(self, spec: BackboneSpec, image_size: tuple[int, int]) -> None:
        super().__init__()
        self.spec = spec
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.model = _create_timm(spec, self.image_size)
        self.is_vit = _is_vit(self.model)
        cfg = getattr(self.model, "pretrained_cfg", None) or {}
        mean, std = cfg.get("mean", IMAGENET_MEAN), cfg.get("std", IMAGENET_STD)
        self.register_buffer("mean", torch.tensor(mean, dtype=torch.float32).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(std, dtype=torch.float32).view(1, 3, 1, 1), persistent=False)
        self.patch_size = None
        if self.is_vit:
            self.patch_size = int(self.model.patch_embed.patch_size[0])
            h, w = self.image_size
            if h % self.patch_size or w % self.patch_size:
                raise ValueError(
                    f"backbone {spec.name!r}: image size {self.image_size} is not a multiple of the patch size "
                    f"{self.patch_size}; pick a profile image_size divisible by it"
                )
            self.channels, self.stride = int(self.model.embed_dim), self.patch_size
        else:
            with torch.no_grad():
                was_training = self.model.training
                self.model.eval()
                out = self.features(torch.zeros(1, 3, *self.image_size))
                self.model.train(was_training)
            self.channels = int(out.shape[1])
            self.stride = int(round(self.image_size[0] / out.shape[2]))

    @property
    def grid_size(self) -> tuple[int, int]:
        return (self.image_size[0] // self.stride, self.image_size[1] // self.stride)

    def normalize(self, images: Float[torch.Tensor, "N 3 H W"]) -> Float[torch.Tensor, "N 3 H W"]:
        """``(x - mean) / std`` for images in [0, 1]."""
        return (images - self.mean) / self.std

    # --- ViT token pipeline -----------------------------------------------------------------------
    def embed(self, images: Float[torch.Tensor, "N 3 H W"]) -> tuple[torch.Tensor, torch.Tensor]:
        """Patch tokens with position encoding: ``z_i = W x_i + b + p_i``.

        Returns:
            ``(prefix, patches)``: prefix tokens ``(N, P, D)`` (class / register tokens with their
            position encoding; P may be 0) and patch tokens ``(N, h*w, D)``.
        """
        if not self.is_vit:
            raise TypeError(f"backbone {self.spec.name!r} is not a ViT: it has no patch-token pipeline")
        m = self.model
        tokens = m._pos_embed(m.patch_embed(images))
        n_prefix = int(getattr(m, "num_prefix_tokens", 0))
        return tokens[:, :n_prefix], tokens[:, n_prefix:]

    def encode(self, tokens: Float[torch.Tensor, "N L D"]) -> Float[torch.Tensor, "N L D"]:
        """The ViT encoder (patch dropout, pre-norm, blocks, final norm) on any token sequence."""
        m = self.model
        x = m.norm_pre(m.patch_drop(tokens))
        x = m.blocks(x)
        return m.norm(x)

    # --- generic path --------------------------------------------------------------------------------
    def features(self, images: Float[torch.Tensor, "N 3 H W"]) -> Float[torch.Tensor, "N C h w"]:
        """Feature grid of normalized images (any timm model)."""
        if self.is_vit:
            prefix, patches = self.embed(images)
            n_prefix = prefix.shape[1]
            tokens = self.encode(torch.cat([prefix, patches], dim=1))[:, n_prefix:]
            h, w = self.grid_size
            return tokens.transpose(1, 2).reshape(images.shape[0], -1, h, w)
        out = self.model.forward_features(images)
        if out.ndim == 3:  # tokens of a non-VisionTransformer ViT-like model: drop prefix, make a grid
            n_prefix = int(getattr(self.model, "num_prefix_tokens", 0))
            out = out[:, n_prefix:]
            side = int(math.isqrt(out.shape[1]))
            out = out.transpose(1, 2).reshape(out.shape[0], -1, side, out.shape[1] // side)
        if out.ndim != 4:
            raise TypeError(f"backbone {self.spec.name!r}: forward_features gave shape {tuple(out.shape)}")
        return out


def build_backbone(spec: BackboneSpec | Mapping[str, Any], image_size: tuple[int, int]) -> Backbone:
    """A :class:`Backbone` for a spec or backbone config mapping, at input size ``(H, W)``."""
    if not isinstance(spec, BackboneSpec):
        spec = BackboneSpec.from_config(spec)
    return Backbone(spec, image_size)
