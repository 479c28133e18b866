"""A `group=<name>` override checked against the registry before Hydra composes (its error is longer)."""

from __future__ import annotations

import difflib

from benchmark.core.config import registered

__all__ = ["CHOICES", "check_choices"]

# groups whose `group=<name>` choice each verb checks against the registry before composing
CHOICES = {
    "data": ("dataset",),
    "run": ("dataset", "ablation", "profile", "backbone"),
    "train": ("dataset", "method", "profile", "backbone"),
    "pretrain": ("profile", "backbone"),
    "boxes": ("dataset", "method", "profile", "backbone"),
    "figures": ("ablation",),
    "smooth": ("postprocess",),
    "perf": (),
    "compare-eks": (),
    "convert": (),
}


def check_choices(overrides: list[str], groups: tuple[str, ...]) -> None:
    """Refuse an unknown `group=<name>` with the closest registered names (before Hydra's longer error)."""
    for item in overrides:
        key, _, value = item.partition("=")
        group = key.lstrip("+~")
        if group in groups and value:
            names = registered(group)
            if value not in names:
                close = difflib.get_close_matches(value, names, n=3) or names
                raise SystemExit(f"unknown {group} {value!r}; did you mean {close}?")
