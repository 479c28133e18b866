"""Config plumbing every harness module shares: the config folder, the registry it forms, Hydra composing,
the ``${repo_root:}`` resolver and reading OmegaConf nodes as plain Python.

The config group folders under ``benchmark/conf/`` are the registry: ``registered("method")``
lists ``conf/method/*.yaml``. Runners compose their per-run configs through :func:`compose`, never
through the command line module.
"""

from __future__ import annotations

import logging
import warnings
from pathlib import Path
from typing import Any

__all__ = [
    "CONF_DIR",
    "REPO_ROOT",
    "REGISTRY_GROUPS",
    "compose",
    "registered",
    "register_resolvers",
    "quiet_dependencies",
    "to_plain",
]

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"
REPO_ROOT = Path(__file__).resolve().parents[2]
# `bench list` kinds -> config group folders
REGISTRY_GROUPS = {
    "datasets": "dataset",
    "methods": "method",
    "backbones": "backbone",
    "post-processors": "postprocess",
    "ablations": "ablation",
}


def registered(group: str) -> list[str]:
    """Names of a config group: the yaml files in `benchmark/conf/<group>/`."""
    folder = CONF_DIR / group
    return sorted(p.stem for p in folder.glob("*.yaml")) if folder.is_dir() else []


def register_resolvers() -> None:
    """``${repo_root:}`` (the checkout's root, so default paths work from any working directory) and the
    structured-config schemas the root configs start from (`benchmark.core.schema`)."""
    # lazy: OmegaConf; the CLI imports this module at start and `bench --help` never composes
    from omegaconf import OmegaConf

    # lazy: the schemas build their dataclasses at import; only composing needs them
    from benchmark.core.schema import register_schemas

    if not OmegaConf.has_resolver("repo_root"):
        OmegaConf.register_new_resolver("repo_root", lambda: str(REPO_ROOT))
    register_schemas()


# Lightning's advertising and chatter (info lines on its rank-zero loggers); the suite's own messages stay.
_LIGHTNING_CHATTER = (
    "💡 Tip:",
    "was configured so 100% of the batches",
    "GPU available:",
    "TPU available:",
    "HPU available:",
    "IPU available:",
    "LOCAL_RANK:",
    "`weights_only` was not set",
    "`Trainer.fit` stopped:",
)
# warnings about the run's own folders and files that say nothing a user acts on: a run folder is reused by
# design (its key names it), and the suite loads only checkpoints it wrote itself
_NOISE_WARNINGS = (
    r".*exists and is not empty.*",
    r".*weights_only.*",
    r".*Previous log files in this directory will be deleted.*",
)
# loggers whose INFO lines are a dependency's bookkeeping (MLflow's SQLite store and its migrations)
_QUIET_LOGGERS = ("alembic", "mlflow.store.db.utils", "mlflow.tracking.fluent")
_RANK_ZERO_LOGGERS = (
    "lightning.pytorch.utilities.rank_zero",
    "lightning.fabric.utilities.rank_zero",
    "lightning_utilities.core.rank_zero",
    "lightning.pytorch.trainer.connectors.checkpoint_connector",
)


def _not_chatter(record) -> bool:
    return not any(part in record.getMessage() for part in _LIGHTNING_CHATTER)


def quiet_dependencies() -> None:
    """Silence what dependencies print that is not about the run: Lightning's tips (litlogger, litmodels) and
    device lines, its warnings about reused run folders, torch's ``weights_only`` notice, MLflow's database INFO
    lines and the deprecation warnings raised from inside dependencies (those from this suite's own modules stay).
    Progress bars and the suite's messages are untouched. Idempotent."""
    for name in _RANK_ZERO_LOGGERS:
        logger = logging.getLogger(name)
        if _not_chatter not in logger.filters:
            logger.addFilter(_not_chatter)
    for category in (DeprecationWarning, PendingDeprecationWarning, FutureWarning):
        warnings.filterwarnings("ignore", category=category, module=r"(?!benchmark\.|methods\.|figures\.)")
    for message in _NOISE_WARNINGS:
        warnings.filterwarnings("ignore", message=message)
    for name in _QUIET_LOGGERS:
        logging.getLogger(name).setLevel(logging.WARNING)


def compose(config_name: str, overrides: list[str]):
    """Compose `conf/<config_name>.yaml` with ``key=value`` Hydra overrides (Hydra's compose API).

    Inside a running Hydra app (`bench run`) the app's own config folder is reused.
    """
    # lazy: Hydra; the CLI imports this module at start and `bench --help` never composes
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    register_resolvers()
    if GlobalHydra.instance().is_initialized():
        return hydra_compose(config_name=config_name, overrides=list(overrides))
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        return hydra_compose(config_name=config_name, overrides=list(overrides))


def to_plain(value: Any) -> Any:
    """An OmegaConf node (DictConfig / ListConfig) as resolved dicts and lists; anything else unchanged."""
    # lazy: OmegaConf; the CLI imports this module at start and `bench --help` never composes
    from omegaconf import DictConfig, ListConfig, OmegaConf

    if isinstance(value, (DictConfig, ListConfig)):
        return OmegaConf.to_container(value, resolve=True)
    return value
