"""`bench pretrain`: make the profile's small backbone pretrained, once, and cache it by what made it.

    bench pretrain [profile=cpu] [backbone=...] [pretrain.objective=supervised|mae] [pretrain.iterations=...]

The corpus (``pretrain.datasets`` x ``pretrain.seeds``) is rendered by the synthetic presets at dataset
seeds no benchmark split uses, so its rigs, sessions and lighting are not the benchmark's (the benchmark's
datasets are generated with ``dataset.synthetic.seed``, 0 by default). With ``pretrain.leave_out_target``
the corpus drops every dataset of the run's own animal (`target_animal`): a synth-fly run's backbone then
never saw a fly label, as the paper's generic backbones never saw one. The arms (README, `ablation=backbones`):

    in_domain          supervised, leave_out_target=false: the target animal's labels at other seeds
    leave_target_out   supervised, leave_out_target=true: the other presets' labels only
    mae                masked autoencoding on every preset's images, no labels
    generic            supervised on synth-creatures: procedural creatures made for pretraining alone
    random             backbone.pretrained=false

A run whose backbone's corpus holds labels of its own animal stops (`check_in_domain`) unless
``backbone.allow_in_domain=true``; its summary and table rows are then marked ``in_domain``.

Every view of every labeled instant is one corpus image, at the size the profile's networks see that
dataset. `methods.networks.pretrain` trains the backbone; the result is

    <pretrain.cache_dir>/<backbone>-<objective>-<key>/backbone.safetensors   timm state dict (safetensors)
    <pretrain.cache_dir>/<backbone>-<objective>-<key>/provenance.json        corpus, steps, losses, config hash

where ``key`` hashes the backbone (name, size arguments), the ``pretrain:`` section (without the cache
folder), each corpus dataset's config and the code that makes it. The same request reuses the file; a run
with ``backbone.weights=bench-pretrain`` (profile=cpu's default) builds it on first use
(`resolve_backbone`). ``backbone.pretrained=false`` is the random-init arm.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmark.core.code_digest import code_digest
from benchmark.core.config import compose, to_plain
from benchmark.core.keyed_folder import build_once
from benchmark.core.tracking import config_hash
from methods.errors import BenchUserError

__all__ = [
    "BENCH_PRETRAIN",
    "PretrainRequest",
    "PretrainConfigError",
    "pretrain_key",
    "pretrained_dir",
    "ensure_pretrained",
    "resolve_backbone",
    "backbone_init",
    "corpus_config",
    "corpus_datasets",
    "target_animal",
    "check_in_domain",
    "check_run_backbone",
    "read_provenance",
    "request_of",
    "request_digests",
]

BENCH_PRETRAIN = "bench-pretrain"  # the backbone.weights value that means "this suite's pretrained file"
WEIGHTS_FILE = "backbone.safetensors"
# the package's own pretrained backbones (the profiles' defaults), used as they are when their key is asked for
SHIPPED_DIR = Path(__file__).resolve().parents[1] / "pretrained"
PROVENANCE_FILE = "provenance.json"
_CODE_ROOTS = ("benchmark.network_run.pretrain", "methods.networks.pretrain", "benchmark.synthetic.writer")


class PretrainConfigError(BenchUserError, ValueError):
    """A ``pretrain:`` section or backbone that cannot be pretrained here (the message names the key)."""


@dataclasses.dataclass(frozen=True)
class PretrainRequest:
    """The parts of a run's composed config a pretrained backbone depends on, read once (`from_config`) as plain
    values: every function below takes this, not the config."""

    backbone: dict[str, Any]  # the backbone group (name, kwargs, pretrained, weights, allow_in_domain)
    pretrain: dict[str, Any]  # the ``pretrain:`` section
    dataset: dict[str, Any]  # the run's dataset (its animal is the one left out)
    train: dict[str, Any]  # the ``train:`` section (the heads' settings, the input size)
    data_root: str
    results_dir: str
    profile_name: str | None

    @classmethod
    def from_config(cls, cfg: Any) -> PretrainRequest:
        """The request of a composed ``train`` config (`bench pretrain`, `bench train`, a network run's config)."""
        return cls(
            backbone=dict(to_plain(cfg.backbone)),
            pretrain=dict(to_plain(cfg.pretrain)),
            dataset=dict(to_plain(cfg.dataset)),
            train=dict(to_plain(cfg.train)),
            data_root=str(cfg.data_root),
            results_dir=str(cfg.results_dir),
            profile_name=str(cfg.profile_name) if cfg.get("profile_name") else None,
        )

    def with_backbone(self, backbone: dict[str, Any]) -> PretrainRequest:
        """The same request for another backbone model: its ``name``, and its ``kwargs`` over the request's."""
        merged = {**self.backbone, "name": str(backbone["name"])}
        if "kwargs" in backbone:
            kwargs = to_plain(backbone["kwargs"])  # a config node too: the key is made of plain values
            if isinstance(kwargs, dict) and isinstance(merged.get("kwargs"), dict):
                kwargs = {**merged["kwargs"], **kwargs}
            merged["kwargs"] = kwargs
        return dataclasses.replace(self, backbone=merged)


def _code() -> str:
    return code_digest(_CODE_ROOTS)


def corpus_config(req: PretrainRequest, name: str, seed: int) -> dict[str, Any]:
    """The dataset config of one corpus: dataset ``name`` under the run's profile, with ``pretrain.n_frames``
    labeled instants over enough sessions, no test split, no videos, rendered at dataset seed ``seed``."""
    overrides = [f"dataset={name}", f"data_root={req.data_root}", f"results_dir={req.results_dir}"]
    if req.profile_name:
        overrides.append(f"profile={req.profile_name}")
    dataset = dict(to_plain(compose("train", overrides).dataset))
    if dataset.get("kind") != "synthetic":
        raise PretrainConfigError(f"pretrain.datasets: {name!r} is not a synthetic dataset; the corpus is rendered")
    n = int(req.pretrain["n_frames"])
    synth = dict(dataset["synthetic"])
    sessions = max(2, min(24, n // 50))
    frames = max(int(synth.get("session_frames", 1000)), 2 * -(-n // sessions))
    synth.update(
        n_labeled=n,
        n_labeled_sessions=sessions,
        n_test=0,
        n_test_sessions=1,
        n_videos=0,
        session_frames=frames,
        seed=int(seed),
    )
    dataset["synthetic"] = synth
    return dataset


def target_animal(dataset: Any) -> str | None:
    """The animal a dataset config shows: its synthetic preset, else its ``animal:`` key (real datasets)."""
    synth = dataset.get("synthetic") or {}
    if synth.get("preset"):
        return str(synth["preset"])
    return str(dataset["animal"]) if dataset.get("animal") else None


def corpus_datasets(req: PretrainRequest) -> list[str]:
    """The corpus datasets of a run's ``pretrain:`` section: ``pretrain.datasets``, less those of the run's own
    animal under ``pretrain.leave_out_target``.

    Raises:
        PretrainConfigError: leaving the target out leaves no corpus.
    """
    names = [str(n) for n in req.pretrain["datasets"]]
    if not req.pretrain.get("leave_out_target"):
        return names
    target = target_animal(req.dataset)
    kept = [n for n in names if target is None or _corpus_animal(req, n) != target]
    if not kept:
        raise PretrainConfigError(
            f"pretrain.datasets: {names} are all of {target!r}, the animal of dataset {req.dataset['name']!r}, so "
            f"leaving the target out (pretrain.leave_out_target=true) leaves no corpus"
        )
    return kept


def _corpus_animal(req: PretrainRequest, name: str) -> str | None:
    """The animal of corpus dataset ``name`` (its config under the run's profile)."""
    return target_animal(corpus_config(req, name, int(req.pretrain["seeds"][0])))


def _allows_in_domain(req: PretrainRequest) -> bool:
    """``backbone.allow_in_domain`` of a run's config (the in_domain arm)."""
    return bool(req.backbone.get("allow_in_domain", False))


HEAD_SETTINGS = ("heatmap_stride", "heatmap_sigma", "heatmap_logit_scale")  # train.* the supervised heads use


def _head_settings(req: PretrainRequest) -> dict[str, Any]:
    """The ``train:`` settings the supervised pretraining heads share with the pose networks."""
    return {k: req.train[k] for k in HEAD_SETTINGS}


def request_of(req: PretrainRequest) -> dict[str, Any]:
    """Everything the pretrained file depends on."""
    backbone = req.backbone
    section = {k: v for k, v in req.pretrain.items() if k not in ("cache_dir", "ship")}
    section["datasets"] = corpus_datasets(req)
    section.pop("leave_out_target", None)  # what it leaves is in ``datasets``: one corpus, one key
    corpora = []
    for name in section["datasets"]:
        for seed in section["seeds"]:
            corpus = corpus_config(req, str(name), int(seed))
            corpora.append({k: v for k, v in corpus.items() if k != "root"})
    return {
        "backbone": {"name": backbone["name"], "kwargs": backbone.get("kwargs") or {}},
        "pretrain": section,
        "corpora": corpora,
        "image_sizes": [list(_input_size(req, c)) for c in corpora],
        "heads": _head_settings(req),
        "code": _code(),
    }


def _input_size(req: PretrainRequest, dataset: dict[str, Any]) -> tuple[int, int]:
    # lazy: the loaders bring OmegaConf and jaxtyping; `bench pretrain` imports this at start
    from benchmark.network_run.shared import resolve_image_size

    hw = tuple(dataset["image_size"])
    return resolve_image_size(dict(req.train), hw, hw)


def pretrain_key(req: PretrainRequest) -> str:
    """The cache key of the pretrained backbone a request asks for (16 hex digits)."""
    return config_hash(request_of(req))


def pretrained_dir(req: PretrainRequest, request: dict[str, Any] | None = None) -> Path:
    """``<cache_dir>/<backbone>-<objective>-<key>`` (``request``: the `request_of`, when already made)."""
    name = str(req.backbone["name"]).replace("/", "_")
    key = config_hash(request) if request is not None else pretrain_key(req)
    return Path(str(req.pretrain["cache_dir"])) / f"{name}-{req.pretrain['objective']}-{key}"


def _check(req: PretrainRequest) -> None:
    # lazy: methods.networks (torch, Lightning); `bench pretrain` imports this at start
    from methods.networks.backbones import registered_as_vit

    section = req.pretrain
    if str(section["objective"]) not in ("supervised", "mae"):
        raise PretrainConfigError(f"pretrain.objective: {section['objective']!r} is not one of supervised, mae")
    if not section["datasets"] or not section["seeds"]:
        raise PretrainConfigError("pretrain.datasets and pretrain.seeds must each name at least one")
    if int(section["n_frames"]) < 1 or int(section["iterations"]) < 1 or int(section["batch_size"]) < 1:
        raise PretrainConfigError("pretrain.n_frames, pretrain.iterations and pretrain.batch_size must be >= 1")
    if not registered_as_vit(str(req.backbone["name"])):
        raise PretrainConfigError(
            f"backbone.name: {req.backbone['name']!r} is not a timm VisionTransformer; bench pretrain makes ViTs"
        )
    for seed in section["seeds"]:
        if int(seed) < 100:
            raise PretrainConfigError(
                f"pretrain.seeds: {seed} is a benchmark dataset seed (0-99 are kept for benchmark data); "
                f"use seeds >= 100 so the corpus stays apart from every benchmark split"
            )


def _options(req: PretrainRequest):
    """The `PretrainOptions` of the ``pretrain:`` section; a value they refuse is a `PretrainConfigError`."""
    # lazy: methods.networks (torch, Lightning), only when a backbone is pretrained
    from methods.networks.pretrain import PretrainOptions

    section = req.pretrain
    try:
        return PretrainOptions(
            objective=section["objective"],
            iterations=int(section["iterations"]),
            batch_size=int(section["batch_size"]),
            lr=float(section["lr"]),
            weight_decay=float(section["weight_decay"]),
            **_head_settings(req),
            mask_ratio=float(section["mask_ratio"]),
            multiview_fraction=float(section["multiview_fraction"]),
            log_every=max(1, int(section["iterations"]) // 20),
        )
    except ValueError as err:
        raise PretrainConfigError(str(err)) from None


def _corpus(req: PretrainRequest, name: str, seed: int, progress: bool):
    """Render (or reuse) one corpus dataset and return it as a `methods.networks.pretrain.Corpus`."""
    # lazy: OpenCV, the generator and methods.networks (torch, Lightning), only to render a corpus
    import cv2

    from benchmark.loaders import load_dataset
    from benchmark.network_run.shared import dataset_lock
    from benchmark.synthetic import make_dataset
    from benchmark.synthetic.record import DatasetMismatchError, check_synthetic_dataset
    from methods.networks.data import resize_matrix
    from methods.networks.pretrain import Corpus

    dataset = corpus_config(req, name, seed)
    key = config_hash({k: v for k, v in dataset.items() if k != "root"})
    root = Path(str(req.pretrain["cache_dir"])) / "corpora" / f"{name}-seed{seed}-{key}"
    dataset["root"] = str(root)
    with dataset_lock(root):
        try:
            check_synthetic_dataset(dataset, root, seed)
        except DatasetMismatchError:
            make_dataset(dataset, root, seed=seed, progress=progress)
    ds = load_dataset(dataset)
    size = _input_size(req, dataset)
    images, keypoints = [], []
    for sample in ds:
        for v in range(len(sample.view_names)):
            image = sample.images[v]
            m = resize_matrix(image.shape[:2], size)
            images.append(cv2.resize(image, size[::-1], interpolation=cv2.INTER_AREA))
            xy = sample.labels[v]
            keypoints.append(xy * m[[0, 1], [0, 1]] + m[:2, 2])
    images, keypoints = np.stack(images), np.stack(keypoints).astype(np.float32)
    return Corpus(f"{name}@seed{seed}", images, keypoints, views=len(ds.view_names))


def ensure_pretrained(req: PretrainRequest, progress: bool = True) -> Path:
    """The pretrained weights file a request asks for, built first when the cache lacks it (cached by key:
    `benchmark.core.keyed_folder.build_once`).

    Raises:
        PretrainConfigError: a bad ``pretrain:`` section or a backbone that is not a ViT.
    """
    # lazy: benchmark.synthetic brings OpenCV and scipy, only when a backbone is pretrained
    from benchmark.synthetic.presets import SynthConfigError

    _check(req)
    options = _options(req)
    try:
        request = request_of(req)  # composes every corpus's config: made once here
    except SynthConfigError as err:
        raise PretrainConfigError(f"pretrain.datasets: {err}") from None
    out = pretrained_dir(req, request)
    weights = out / WEIGHTS_FILE
    if weights.is_file():
        return _shipped_if_asked(req, weights, request)
    shipped = SHIPPED_DIR / out.name / WEIGHTS_FILE
    if shipped.is_file():  # the package's own copy (the default backbones): nothing to pretrain
        return _shipped_if_asked(req, shipped, request)
    _say_why_not_shipped(out.name, request)
    build_once(out, WEIGHTS_FILE, lambda tmp: _pretrain_into(tmp, req, request, options, out=out, progress=progress))
    return _shipped_if_asked(req, weights, request)


def _pretrain_into(
    tmp: Path, req: PretrainRequest, request: dict[str, Any], options, *, out: Path, progress: bool
) -> None:
    """Render the corpus, pretrain the backbone and write its weights and `provenance.json` into ``tmp`` (the
    folder that becomes ``out``)."""
    # lazy: the loaders and methods.networks (torch, Lightning), only when a backbone is pretrained
    from benchmark.network_run.shared import model_backbone
    from methods.networks.backbones import BackboneSpec, save_vit_weights
    from methods.networks.pretrain import describe, pretrain_backbone

    name = out.name
    started = time.perf_counter()
    section = request["pretrain"]
    print(
        f"[bench pretrain] {name}: rendering the corpus ({section['datasets']} at seeds {section['seeds']})", flush=True
    )
    corpora = [_corpus(req, n, int(s), progress) for n in section["datasets"] for s in section["seeds"]]
    render_seconds = time.perf_counter() - started
    for c in corpora:
        print(f"[bench pretrain]   {c.name}: {len(c.images)} images of {c.images.shape[1]}x{c.images.shape[2]}")
    spec = BackboneSpec.from_config({**model_backbone(req.backbone), "pretrained": False, "weights": None})
    show = bool(progress and req.train.get("progress", True))

    def report(step: int, corpus: str, loss: float) -> None:
        if show:
            print(f"[bench pretrain]   step {step}/{options.iterations} {corpus}: loss {loss:.4g}", flush=True)

    result = pretrain_backbone(spec, corpora, options, seed=int(section["seed"]), progress=report)
    provenance = {
        "key": config_hash(request),
        "objective": options.objective,
        "backbone": request["backbone"],
        "pretrain": request["pretrain"],
        "corpora": [
            {
                "name": c.name,
                "images": int(len(c.images)),
                "size_hw": list(c.images.shape[1:3]),
                "keypoints": int(c.keypoints.shape[1]),
            }
            for c in corpora
        ],
        "corpus": _corpus_record(req, request, corpora, options.objective),
        "request_digests": request_digests(request),
        "code": request["code"],
        "render_seconds": round(render_seconds, 1),
        "train": describe(result),
        "loss_log": [{"step": s, "corpus": n, "loss": v} for s, n, v in result.log],
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    save_vit_weights(tmp / WEIGHTS_FILE, result.state_dict, result.grid, {"key": provenance["key"]})
    (tmp / PROVENANCE_FILE).write_text(json.dumps(provenance, indent=2))
    total = time.perf_counter() - started
    losses = ", ".join(f"{k} {v:.4g}" for k, v in result.final_loss.items())
    print(
        f"[bench pretrain] {name}: {options.iterations} steps in {result.seconds:.0f} s (corpus "
        f"{render_seconds:.0f} s, total {total:.0f} s); final loss {losses} -> {out / WEIGHTS_FILE}",
        flush=True,
    )


def request_digests(request: dict[str, Any]) -> dict[str, str]:
    """One hash per part of a `request_of` request, so a shipped file can say which part it was made without."""
    return {part: config_hash({part: value}) for part, value in request.items()}


def _shipped_alike(name: str, datasets: list[str]) -> list[Path]:
    """The shipped folders of the same backbone and objective as folder ``name``, made from corpus ``datasets``
    (under any key)."""
    prefix = name.rsplit("-", 1)[0]
    return [
        folder
        for folder in sorted(SHIPPED_DIR.glob(f"{prefix}-*"))
        if ((read_provenance(folder / WEIGHTS_FILE) or {}).get("corpus") or {}).get("datasets") == datasets
    ]


def _say_why_not_shipped(name: str, request: dict[str, Any]) -> None:
    """When the package ships a backbone of the same backbone, objective and corpus datasets under another key
    (the pretraining code or schedule changed since it was made), say so and what differs before rebuilding."""
    asked = request_digests(request)
    for folder in _shipped_alike(name, request["pretrain"]["datasets"]):
        had = (read_provenance(folder / WEIGHTS_FILE) or {}).get("request_digests") or {}
        differs = sorted(k for k in asked if had.get(k) != asked[k])
        print(
            f"[bench pretrain] the shipped backbone {folder.name} was made by another request (it differs in: "
            f"{', '.join(differs) or 'its key'}): pretraining {name} here once; `bench pretrain "
            f"pretrain.ship=true` refreshes the shipped file",
            flush=True,
        )
        return


def _shipped_if_asked(req: PretrainRequest, weights: Path, request: dict[str, Any]) -> Path:
    """With ``pretrain.ship=true``, copy the backbone's folder into the package (:data:`SHIPPED_DIR`), replacing
    any shipped folder of the same backbone, objective and corpus datasets; returns ``weights`` either way."""
    if not req.pretrain.get("ship") or weights.parent.parent == SHIPPED_DIR:
        return weights
    for folder in _shipped_alike(weights.parent.name, request["pretrain"]["datasets"]):
        shutil.rmtree(folder)
    target = SHIPPED_DIR / weights.parent.name
    SHIPPED_DIR.mkdir(exist_ok=True)
    shutil.copytree(weights.parent, target, dirs_exist_ok=True)
    print(f"[bench pretrain] shipped: {target} (commit it)", flush=True)
    return weights


def _corpus_record(req: PretrainRequest, request: dict, corpora: list, objective: str) -> dict[str, Any]:
    """What a backbone saw, for ``provenance.json``: presets, seeds, whether labels were used and how many."""
    supervised = objective == "supervised"
    presets = sorted({str(c["synthetic"]["preset"]) for c in request["corpora"]})
    instants = sum(len(c.images) // c.views for c in corpora)
    return {
        "datasets": list(request["pretrain"]["datasets"]),
        "presets": presets,
        "seeds": [int(s) for s in request["pretrain"]["seeds"]],
        "labels_used": supervised,
        "labeled_presets": presets if supervised else [],
        "labeled_instants": instants if supervised else 0,
        "labeled_views": sum(len(c.images) for c in corpora) if supervised else 0,
        "images": sum(len(c.images) for c in corpora),
        "left_out": target_animal(req.dataset) if req.pretrain.get("leave_out_target") else None,
        "multiview": False,  # every image is encoded on its own (multiview_fraction 0), as the paper's backbones
    }


def read_provenance(weights: str | Path) -> dict[str, Any] | None:
    """The ``provenance.json`` beside a weights file, or None when there is none."""
    path = Path(str(weights)).with_name(PROVENANCE_FILE)
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise PretrainConfigError(f"{path}: not valid JSON ({err.msg} at line {err.lineno})") from None


def labeled_presets(provenance: dict[str, Any]) -> list[str]:
    """The presets whose labels a backbone was trained on (older files: every corpus of a supervised one)."""
    corpus = provenance.get("corpus")
    if corpus is not None:
        return list(corpus.get("labeled_presets") or [])
    if provenance.get("objective") != "supervised":
        return []
    return sorted({str(c["name"]).split("@")[0].removeprefix("synth-") for c in provenance.get("corpora", [])})


def check_in_domain(dataset: Any, weights: str | Path | None, allow: bool) -> bool:
    """Whether a run's backbone was pretrained on labels of the run's own animal (in domain).

    Raises:
        PretrainConfigError: it was, and ``allow`` (``backbone.allow_in_domain``) is false.
    """
    if not weights:
        return False
    provenance = read_provenance(weights)
    target = target_animal(dataset)
    if provenance is None or target is None or target not in labeled_presets(provenance):
        return False
    if not allow:
        raise PretrainConfigError(
            f"backbone.weights: {weights} was pretrained on labels of {target!r}, the animal of dataset "
            f"{dataset['name']!r} (its provenance.json); the paper's backbones never saw the animal's labels. Use "
            f"pretrain.leave_out_target=true, another corpus, or backbone.allow_in_domain=true for the in_domain arm"
        )
    return True


def check_run_backbone(req: PretrainRequest, backbone: dict[str, Any]) -> None:
    """Refuse, before any data is made or any pretraining runs, a run whose backbone would be in domain
    (`check_in_domain`) without ``backbone.allow_in_domain``: for `bench pretrain`'s file from what its
    corpus will hold, for any other weights file from the ``provenance.json`` beside it. ``backbone``: the
    run's backbone before its weights are resolved (`benchmark.network_run.shared.run_backbone`).

    Raises:
        PretrainConfigError: naming the animal and the way out.
    """
    allow = _allows_in_domain(req)
    if allow or not backbone.get("pretrained", True) or not backbone.get("weights"):
        return
    if backbone["weights"] != BENCH_PRETRAIN:
        check_in_domain(req.dataset, backbone["weights"], allow)
        return
    target = target_animal(req.dataset)
    if target is None or str(req.pretrain["objective"]) != "supervised":
        return
    held = [n for n in corpus_datasets(req) if _corpus_animal(req, n) == target]
    if held:
        raise PretrainConfigError(
            f"pretrain.datasets: the backbone's corpus {held} holds labels of {target!r}, the animal of dataset "
            f"{req.dataset['name']!r}; the paper's backbones never saw the animal's labels. Use "
            f"pretrain.leave_out_target=true, another corpus, or backbone.allow_in_domain=true for the in_domain arm"
        )


def resolve_backbone(req: PretrainRequest, backbone: dict[str, Any]) -> dict[str, Any]:
    """The backbone config a run builds: ``weights=bench-pretrain`` becomes this suite's pretrained file (made
    on first use) for a ViT, random init for any other model (e.g. the resnet50 method's own backbone);
    ``pretrained=false`` drops any weights (the random-init arm). ``backbone.allow_in_domain`` is the
    harness's (`check_in_domain`); the returned config has no such key.

    Raises:
        PretrainConfigError: the weights' corpus holds labels of the run's animal and in-domain is not allowed.
    """
    # lazy: the loaders bring OmegaConf and jaxtyping; `bench pretrain` imports this at start
    from benchmark.network_run.shared import model_backbone, without_pretrain_for_non_vit

    backbone = model_backbone(without_pretrain_for_non_vit(backbone))
    allow = _allows_in_domain(req)
    if not backbone.get("pretrained", True):
        backbone["weights"] = None
        return backbone
    if backbone.get("weights") == BENCH_PRETRAIN:
        backbone = {**backbone, "weights": str(ensure_pretrained(req.with_backbone(backbone)))}
    check_in_domain(req.dataset, backbone.get("weights"), allow)
    return backbone


def backbone_init(backbone: dict[str, Any]) -> str:
    """What a (resolved) backbone starts from, for summaries: ``random init``, ``timm hub`` or the weights
    file (a `bench pretrain` file is named by its folder: ``<backbone>-<objective>-<key>``)."""
    if not backbone.get("pretrained", True):
        return "random init"
    weights = backbone.get("weights")
    if not weights:
        return "timm hub"
    path = Path(str(weights))
    return path.parent.name if path.name == WEIGHTS_FILE else str(path)
