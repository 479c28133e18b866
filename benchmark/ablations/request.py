"""What one `bench run` asks of its ablation runner, read once from the composed config by the verb.

`benchmark.commands.run` makes an `AblationRequest` and hands it to the runner (``run(request, tracker)`` and
``write_tables(request, tracker, tables_dir, keys)``); below the verb nothing reads the composed config. A
runner composes each training's own config from ``request.overrides`` (`benchmark.network_run.spec`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from benchmark.core.config import to_plain

__all__ = ["AblationRequest"]


@dataclasses.dataclass(frozen=True)
class AblationRequest:
    """One ablation as asked for on the command line."""

    name: str  # ``ablation.name``: the MLflow experiment, the tables' and the figure's name
    settings: DictConfig  # the ``ablation:`` section: the runner's own keys (methods, claims, ensemble, ...)
    dataset: DictConfig  # the ``dataset:`` section, checked at the door (`benchmark.loaders.dataset_config`)
    overrides: tuple[str, ...]  # the user's overrides every training is composed with (`train_overrides`)
    reuse: str  # which finished runs stand (`benchmark.core.tracking.REUSE_RULES`)
    profile_name: str | None
    results_dir: Path
    seeds: tuple[int, ...] | None  # ``seeds=``, when given: else the ablation's or the profile's
    n_train: Any  # ``n_train=``, when given (an int or ``all``): else the ablation's or the profile's
    profile_run: dict[str, Any]  # the profile's ``run:`` section (its default seeds and n_train)

    @classmethod
    def from_config(cls, cfg: DictConfig, overrides: list[str]) -> AblationRequest:
        """The request of a composed ``run`` config and the user's training overrides."""
        seeds = cfg.get("seeds")
        return cls(
            name=str(cfg.ablation.name),
            settings=cfg.ablation,
            dataset=cfg.dataset,
            overrides=tuple(overrides),
            reuse=str(cfg.get("reuse", "code")),
            profile_name=str(cfg.profile_name) if cfg.get("profile_name") else None,
            results_dir=Path(str(cfg.results_dir)),
            seeds=tuple(int(s) for s in seeds) if seeds else None,
            n_train=cfg.get("n_train"),
            profile_run=dict(to_plain(cfg.get("run") or {})),
        )

    @property
    def default_seeds(self) -> list[int]:
        """``seeds=`` when given, else the profile's (seed 0 without one)."""
        return [int(s) for s in (self.seeds or self.profile_run.get("seeds") or [0])]

    @property
    def default_n_train(self) -> Any:
        """``n_train=`` when given, else the profile's (200 without one)."""
        return self.n_train or self.profile_run.get("n_train", 200)
