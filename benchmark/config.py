"""Config values as plain Python: the one helper every harness module uses to read Hydra/OmegaConf nodes."""

from __future__ import annotations

from typing import Any

__all__ = ["to_plain"]


def to_plain(value: Any) -> Any:
    """An OmegaConf node (DictConfig / ListConfig) as resolved dicts and lists; anything else unchanged."""
    from omegaconf import DictConfig, ListConfig, OmegaConf

    if isinstance(value, (DictConfig, ListConfig)):
        return OmegaConf.to_container(value, resolve=True)
    return value
