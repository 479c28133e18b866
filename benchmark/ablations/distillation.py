"""`ablation=distillation` (Fig. 4b and the frame-selection figure): EKS distillation end to end.

Stage 0: the ensemble (M members of MVT++ on calibrated data, MVT otherwise; shared with the eks
ablation) predicts the videos; the post-processor (nonlinear EKS + inflation when calibrated, linear
EKS + inflation otherwise) smooths them. Stages 1-2 (`methods.distill`): per pseudo-label video the
N_f frames with the lowest sigma2_max stay, k-means on their 3D poses picks N_v, and the EKS 2D means
become pseudo-labels, written with their frames as a Lightning Pose folder
(`benchmark.loaders.pseudo_labels`). The distilled model is the ensemble's method retrained with the
same recipe on the ground-truth split plus those frames (`bench train pseudo_labels.root=...`).

Baselines: the same count of random frames (EKS labels), pseudo-labels from the ensemble median
ranked by the ensemble variance, and ResNet-50 with Anipose-style triangulation (calibrated data).
"distilled + triangulation" triangulates the distilled model's views and reprojects (calibrated).

Scoring: every method on the held-out video(s) against the renderer's ground truth
(``video_pixel_error``; synthetic data), and the network methods on the labeled test frames
(``pixel_error``). By default the last video session is held out for scoring and the others are the
pseudo-label source; with a single video both roles fall on it (a notice says so).
"""

from __future__ import annotations

import functools
import json
import re
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd

from benchmark.ablations.common import log_csv, paired_claims, write_run_tables
from benchmark.ablations.eks import postprocess_config
from benchmark.ablations.ensemble import ensure_ensemble, member_predictions
from benchmark.ablations.request import AblationRequest
from benchmark.core.code_digest import target_module
from benchmark.core.config import compose
from benchmark.core.tracking import LONG_COLUMNS, Tally, Tracker, claim_run, config_hash, keyed_run, write_table_atomic
from benchmark.evaluation.entries import entry_table, long_rows, pose_floor_rows, video_truth
from benchmark.evaluation.metrics import pixel_error
from benchmark.loaders.splits import split_datasets, split_for_dataset
from benchmark.network_run.shared import labels_in_original, mean_pose_of
from benchmark.network_run.spec import RunSpec, execute_run
from benchmark.smooth import run_postprocessor
from methods.distill import default_n_keep, frame_uncertainty, geometric_consistency, pseudo_labels

__all__ = ["run", "write_tables", "Variant", "DISTILLATION_CODE"]

TABLES = ("curve.csv", "selection.csv", "frames.csv")
# The code the scoring run depends on besides its post-processors' modules (its key's code part: a change to
# the scoring makes older scoring runs stale).
DISTILLATION_CODE = ("benchmark.ablations.distillation",)


@dataclass(frozen=True)
class Variant:
    """One pseudo-label set: who labels (EKS or the median), how frames are picked, how many per video."""

    label: str  # method label of the model trained on it
    selector: str  # selection.csv's name for it
    source: str  # "eks" | "median"
    pick: str  # "kmeans" | "random"
    n_per_video: int


def _fixed_test(ds):
    """The dataset's fixed labeled test set (seed-independent: the ``_new`` rows or the hash-chosen ones)."""
    return split_datasets(ds, split_for_dataset(ds, ds.meta, 0, "all"))[2]


def _video_roles(spec, sessions: list[str], ds) -> tuple[list[str], list[str]]:
    """(pseudo-label source sessions, scoring sessions). Videos of sessions with labeled test frames are
    never pseudo-labeled (their frames would leak into training); without video ground truth nothing is
    held out for scoring, so every other video is a pseudo-label source."""
    pseudo = list(spec.get("pseudo_videos") or [])
    held = list(spec.get("eval_videos") or [])
    unknown = [s for s in pseudo + held if s not in sessions]
    if unknown:
        raise SystemExit(f"[bench run] distillation: video sessions {unknown} not in the dataset ({sessions})")
    leaking = sorted({s for s in _fixed_test(ds).sessions if s} & set(sessions))
    if set(pseudo) & set(leaking):
        raise SystemExit(
            f"[bench run] distillation: pseudo_videos {sorted(set(pseudo) & set(leaking))} hold labeled "
            "test frames; pseudo-labeling them would train on the test set"
        )
    eligible = [s for s in sessions if s not in leaking]
    if leaking and not pseudo:
        print(f"[bench run] notice: videos {leaking} hold labeled test frames: not pseudo-labeled", flush=True)
    has_truth = any(video_truth(ds.root, s, 1) is not None for s in sessions)
    if not held:
        held = ([eligible[-1]] if len(eligible) > 1 else list(eligible or sessions)) if has_truth else []
    if not pseudo:
        pseudo = [s for s in eligible if s not in held] or list(eligible)
    if not pseudo:
        raise SystemExit(f"[bench run] distillation: no video of {ds.name} can be pseudo-labeled ({sessions})")
    if set(pseudo) & set(held):
        print(
            f"[bench run] notice: video(s) {sorted(set(pseudo) & set(held))} are both the pseudo-label source "
            "and the scoring video (the dataset has one video): scores there are not held out",
            flush=True,
        )
    return pseudo, held


def _labeled_instants(ds, session: str, n_frames: int) -> np.ndarray:
    """``(T,)`` bool: video frames of ``session`` that are already labeled rows (train/val or test), by the
    frame number in their image name (``img000123.png``), so they are never pseudo-labeled twice."""
    out = np.zeros(n_frames, bool)
    for source in (ds, ds.test):
        if source is None:
            continue
        for frame_id, row_session in zip(source.frame_ids, source.sessions):
            digits = re.findall(r"\d+", frame_id.rsplit("/", 1)[-1])
            if row_session == session and digits and int(digits[-1]) < n_frames:
                out[int(digits[-1])] = True
    return out


def _postprocessor(spec, calibrated: bool) -> dict:
    chosen = spec.get("postprocessor") or ("eks_nonlinear" if calibrated else "eks_linear")
    return {"label": "EKS", "postprocess": chosen, "inflate": bool(spec.get("inflate", True))}


def _n_keep(spec, n_frames: int, meta) -> int:
    """N_f of a video: ``n_keep``, else ``keep_fraction`` of its frames, else the dataset's
    ``distill_keep_fraction`` (the Appendix's ratios: fly 450/600, mouse 21k/30k, chickadee 1.2k/1.8k), else 0.75."""
    if spec.get("n_keep"):
        return min(int(spec.n_keep), n_frames)
    return default_n_keep(n_frames, float(spec.get("keep_fraction") or meta.get("distill_keep_fraction") or 0.75))


def _variants(spec) -> list[Variant]:
    default = int(spec.n_per_video)
    out = [
        Variant("distilled", "EKS k-means", "eks", "kmeans", n)
        for n in sorted({default, *[int(n) for n in spec.get("curve") or []]})
    ]
    base = spec.get("baselines") or {}
    if base.get("random", True):
        out.append(Variant("random selection", "random", "eks", "random", default))
    if base.get("median", True):
        out.append(Variant("median pseudo-labels", "median k-means", "median", "kmeans", default))
    return out


def _picks(variant: Variant, results: dict, spec, rigs: dict, *, latent_dim: int, seed: int, ds):
    out = {}
    for session, result in results[variant.source].items():
        out[session] = pseudo_labels(
            result,
            n_keep=_n_keep(spec, len(result.mean), ds.meta),
            n_clusters=variant.n_per_video,
            rig=rigs.get(session),
            n_latent=latent_dim,
            selector=variant.pick,
            uncertainty="posterior" if variant.source == "eks" else "ensemble",
            seed=seed,
            exclude=_labeled_instants(ds, session, len(result.mean)),
        )
    return out


def _write_pseudo_set(root: Path, ds, picks: dict, variant: Variant, members: list[str]) -> tuple[Path, str]:
    """The variant's pseudo-labeled folder (reused when its digest matches) and that digest."""
    # lazy: the pseudo-label writer brings OpenCV, only when a pseudo-labeled set is written
    from benchmark.loaders.pseudo_labels import write_pseudo_labeled

    digest = config_hash(
        {
            "members": members,
            "variant": variant.__dict__,
            "dataset": ds.name,
            "picks": {s: [p.frames.tolist(), np.round(p.xy, 4).tolist()] for s, p in picks.items()},
        }
    )
    folder = root / digest
    record = folder / "pseudo_labels.json"
    if record.exists() and json.loads(record.read_text()).get("digest") == digest:
        return folder, digest
    cropped = ds.bboxes is not None
    crop = (ds.meta.get("crop") or (ds.meta.get("synthetic") or {}).get("crop")) if cropped else None
    if cropped and not crop:
        print(
            f"[bench run] notice: {ds.name} has no `crop:` rule (margin, min_size) in its config: pseudo-label "
            "crops use margin 0.2, min_size 12 px, which may not match how its labeled crops were cut",
            flush=True,
        )
        crop = {}
    write_pseudo_labeled(
        folder,
        ds,
        {s: (p.frames, p.xy) for s, p in picks.items()},
        crop=crop,
        crop_hw=tuple(int(x) for x in ds.image_hw[0, 0]) if cropped else None,
        provenance={"digest": digest, "variant": variant.__dict__, "members": members},
    )
    return folder, digest


class _Network(NamedTuple):
    """One trained network run the scoring run scores: its method label, the pseudo-label set it was trained on
    (None for ResNet-50), its seed and its run key."""

    label: str
    variant: Variant | None
    seed: int
    key: str


@dataclass(frozen=True)
class _Trainer:
    """Trains (or reuses by key) one network run of the ablation on the ground-truth split: the run's overrides
    plus the method, the seed and n_train, and whatever else the run adds (the pseudo-label folder)."""

    tracker: Tracker
    experiment: str
    overrides: tuple[str, ...]
    n_train: object
    reuse: str
    tally: Tally
    ds: object

    def train(self, method: str, seed: int, label: str, *extra: str) -> str:
        """The run key of ``method`` at ``seed``, shown as ``label`` in the tables."""
        run_overrides = (*self.overrides, f"method={method}", f"seed={seed}", f"n_train={self.n_train}", *extra)
        return execute_run(
            RunSpec(method, seed, self.n_train, run_overrides, label),
            compose("train", list(run_overrides)),
            self.tracker,
            self.experiment,
            reuse=self.reuse,
            tally=self.tally,
            ds=self.ds,
        )


def run(req: AblationRequest, tracker: Tracker) -> dict:
    """Smooth the ensemble's videos, train the distilled models and the baselines, and score them all in one
    tracked run keyed by everything it compares (module docstring)."""
    spec = req.settings
    reuse = req.reuse
    tally = Tally()
    ensemble = ensure_ensemble(req, tracker, tally)
    ds = ensemble.dataset
    rigs = {s: ds.rigs[s].subset(ds.view_names) for s in ensemble.sessions} if ds.calibrated else {}
    pseudo_sessions, eval_sessions = _video_roles(spec, sorted(ensemble.sessions), ds)
    eks_entry = _postprocessor(spec, ds.calibrated)
    eks_config = postprocess_config(eks_entry, ds.meta)
    median_config = postprocess_config({"postprocess": "ensemble_median"}, ds.meta)
    print(
        f"[bench run] distillation: {eks_entry['postprocess']} (inflation {eks_entry['inflate']}) on "
        f"{len(set(pseudo_sessions) | set(eval_sessions))} video(s); pseudo-labels from {pseudo_sessions}, "
        f"scored on {eval_sessions}",
        flush=True,
    )
    results, results_eval = _smooth_videos(
        ensemble, rigs, pseudo_sessions, eval_sessions, eks_config=eks_config, median_config=median_config
    )

    # the distilled model's seeds: `ablation.distilled_seeds`, else the run's (which also pick the members)
    given = spec.get("distilled_seeds") or req.default_seeds
    seeds = [int(s) for s in given]
    n_train = req.default_n_train
    trainer = _Trainer(tracker, spec.name, req.overrides, n_train, reuse, tally, ds)
    pseudo_root = req.results_dir / "distill" / ds.name
    picks, networks = _train_distilled(
        trainer, spec, results, rigs, method=ensemble.method, members=ensemble.keys, seeds=seeds, root=pseudo_root
    )
    if (spec.get("baselines") or {}).get("resnet50", True):
        for seed in seeds[:1]:
            print(f"[bench run] ResNet-50 seed {seed}", flush=True)
            networks.append(_Network("ResNet-50", None, seed, trainer.train("resnet50", seed, "ResNet-50")))

    score_key = keyed_run(
        {
            "members": ensemble.keys,
            "eks": eks_config,
            "networks": [n.key for n in networks],
            "pseudo": pseudo_sessions,
            "eval": eval_sessions,
            "n_keep": [_n_keep(spec, len(r.mean), ds.meta) for r in results["eks"].values()],
            "n_per_video": int(spec.n_per_video),
            "curve": list(spec.get("curve") or []),
            "baselines": spec.get("baselines") or {},
        },
        DISTILLATION_CODE + tuple(target_module(c._target_) for c in (eks_config, median_config)),
    )
    with claim_run(tracker, spec.name, score_key, reuse, tally) as found:
        if found is not None:
            return {"runs": [found], **tally.as_dict()}
        params = {
            "method": "distillation",
            "dataset": ds.name,
            "members": len(ensemble.keys),
            "n_train": n_train,
            "profile": req.profile_name,
            "postprocessor": eks_entry["postprocess"],
            "n_per_video": int(spec.n_per_video),
        }
        floors = functools.cache(lambda seed: _mean_pose(req, ds, seed, n_train))
        with tracker.run(spec.name, f"distillation-{ds.name}", score_key, params) as log:
            scoring = _scoring(tracker, ds, ensemble, eval_sessions, rigs=rigs, floors=floors, n_train=n_train)
            arms = _Arms(ensemble.keys, networks, picks, results, results_eval, int(spec.n_per_video))
            _score(log, scoring, arms)
    return {"runs": [score_key.full], **tally.as_dict()}


def _smooth_videos(ensemble, rigs: dict, pseudo_sessions, eval_sessions, *, eks_config, median_config):
    """The post-processors on the videos: EKS on every pseudo-label source and scoring video, the ensemble
    median on the sources only (it labels, it is not scored).

    Returns:
        (``{"eks" | "median": {session: result}}`` over the pseudo-label sources, ``{session: EKS result}`` over
        the scoring videos).
    """
    results = {"eks": {}, "median": {}}
    for session in dict.fromkeys(pseudo_sessions + eval_sessions):
        preds, likelihood = ensemble.sessions[session]
        results["eks"][session] = run_postprocessor(eks_config, preds, likelihood, rigs.get(session))
    for session in pseudo_sessions:
        preds, likelihood = ensemble.sessions[session]
        results["median"][session] = run_postprocessor(median_config, preds, likelihood)
    results_eval = {s: results["eks"][s] for s in eval_sessions}
    results = {k: {s: r for s, r in v.items() if s in pseudo_sessions} for k, v in results.items()}
    return results, results_eval


def _train_distilled(
    trainer: _Trainer, spec, results: dict, rigs: dict, *, method: str, members: list[str], seeds: list[int], root: Path
) -> tuple[dict, list[_Network]]:
    """Pick and write every variant's pseudo-label set (`_variants`) and train ``method`` (the ensemble's) on the
    ground-truth split plus it: the default distilled model at every seed, the curve's other N_v and the
    baselines at the first seed only.

    Returns:
        (``{variant: {session: picks}}``, the trained networks).
    """
    ds = trainer.ds
    latent_dim = int(ds.meta.get("latent_dim", 3))
    kmeans_seed = int(spec.get("kmeans_seed", 0))
    picks, networks = {}, []
    for variant in _variants(spec):
        picks[variant] = _picks(variant, results, spec, rigs, latent_dim=latent_dim, seed=kmeans_seed, ds=ds)
        folder, digest = _write_pseudo_set(root, ds, picks[variant], variant, members)
        n_pseudo = sum(len(p.frames) for p in picks[variant].values())
        is_default = variant.n_per_video == int(spec.n_per_video)
        for seed in seeds if is_default and variant.label == "distilled" else seeds[:1]:
            label = variant.label if is_default else f"{variant.label} N_v={variant.n_per_video}"
            print(
                f"[bench run] {label} seed {seed}: {n_pseudo} pseudo-labeled + {trainer.n_train} labeled frames",
                flush=True,
            )
            key = trainer.train(method, seed, label, f"pseudo_labels.root={folder}", f"pseudo_labels.digest={digest}")
            networks.append(_Network(variant.label, variant, seed, key))
    return picks, networks


def _errors(label: str, ds, seed, n_train, frames, *, xy, truth) -> pd.DataFrame:
    return entry_table(
        xy,
        truth,
        method=label,
        dataset=ds.name,
        seed=seed,
        n_train=n_train,
        frames=frames,
        views=ds.view_names,
        keypoints=ds.keypoint_names,
    )


def _mean_pose(req: AblationRequest, ds, seed: int, n_train):
    """The `MeanPose` floor of the training split of ``seed`` (the split the member of that seed, and the
    distilled models at it, were trained on)."""
    return mean_pose_of(split_datasets(ds, split_for_dataset(ds, req.dataset, seed, n_train))[0])


@dataclass
class _Scores:
    """Per-entry error frames (`_errors`) on the held-out videos (``video_pixel_error``) and on the labeled test
    frames (``pixel_error``), and the mean-pose floor rows of both (`pose_floor_rows`)."""

    video: list[pd.DataFrame] = field(default_factory=list)
    test: list[pd.DataFrame] = field(default_factory=list)
    floor: list[pd.DataFrame] = field(default_factory=list)

    def add(self, other: _Scores) -> None:
        """Append ``other``'s frames to these."""
        self.video.extend(other.video)
        self.test.extend(other.test)
        self.floor.extend(other.floor)


@dataclass(frozen=True)
class _Arms:
    """What the scoring run compares: the ensemble's members (run keys), the trained networks, every variant's
    pseudo-label picks, the post-processors' results on the pseudo-label sources (``{"eks" | "median": {session:
    result}}``) and EKS on the scoring videos, and the default N_v (the curve's other N_v stay out of the long
    table)."""

    members: list[str]
    networks: list[_Network]
    picks: dict
    results: dict
    results_eval: dict
    n_default: int


@dataclass(frozen=True)
class _Scoring:
    """Where and against what a method is scored: the held-out videos' ground truth (``{session: (T, V, K, 2)}``),
    the fixed labeled test set (`_fixed_test`, and `_test_set`'s frames, labels and row rigs), the rigs the
    triangulated variants use and the mean-pose floor of each seed's training split (``floors(seed)``)."""

    tracker: Tracker
    ds: object
    n_train: object
    floors: Callable[[int], object]
    rigs: dict
    truths: dict
    fixed_test: object
    test_set: tuple | None

    def score(self, label: str, seed: int, key: str | None = None, xy_video=None, consistent=False) -> _Scores:
        """One method's errors on the held-out videos (its logged video predictions, or ``xy_video``: ``{session:
        (T, V, K, 2)}``) and, for a network (``key``), on the labeled test frames, with the floor rows of both;
        ``consistent``: through `geometric_consistency` first (triangulate and reproject)."""
        out = _Scores()
        for session, truth in self.truths.items():
            self._on_video(out, label, seed, session, truth, key=key, xy_video=xy_video, consistent=consistent)
        if key is not None and self.test_set is not None:
            self._on_test(out, label, seed, key, consistent=consistent)
        return out

    def _on_video(self, out: _Scores, label, seed, session, truth, *, key, xy_video, consistent) -> None:
        """Score one held-out video into ``out`` (no floor rows where the floor is per box: a cropped dataset's
        video boxes come from a detector run)."""
        names = self.ds.view_names
        xy = (
            xy_video[session]
            if xy_video is not None
            else member_predictions(self.tracker, key, f"video_{session}", names)[0]
        )
        xy = xy[: len(truth)]
        if consistent:
            xy = geometric_consistency(xy, self.rigs[session])
        frames = [f"{session}/{i}" for i in range(len(xy))]
        out.video.append(_errors(label, self.ds, seed, self.n_train, frames, xy=xy, truth=truth[: len(xy)]))
        if not self.floors(seed).in_box:
            mean = self.floors(seed).for_frames(len(xy))
            out.floor.append(pose_floor_rows(out.video[-1], xy, truth[: len(xy)], mean, prefix="video_"))

    def _on_test(self, out: _Scores, label, seed, key, *, consistent) -> None:
        """Score a network's predictions of the fixed labeled test frames into ``out``."""
        frames, labels, row_rigs = self.test_set
        xy = member_predictions(self.tracker, key, "test", self.ds.view_names)[0]
        if consistent:  # per calibration: sessions may have their own
            xy = xy.copy()
            for rig in {id(r): r for r in row_rigs}.values():
                rows = [i for i, r in enumerate(row_rigs) if r is rig]
                xy[rows] = geometric_consistency(xy[rows], rig)
        out.test.append(_errors(label, self.ds, seed, self.n_train, frames, xy=xy, truth=labels))
        out.floor.append(pose_floor_rows(out.test[-1], xy, labels, self.floors(seed).predict(self.fixed_test)))


def _scoring(tracker, ds, ensemble, eval_sessions, *, rigs: dict, floors, n_train) -> _Scoring:
    """The `_Scoring` of the scoring videos that have ground truth (a notice where none has: then only the
    labeled test frames score)."""
    truths = {s: video_truth(ds.root, s, ensemble.sessions[s][0].shape[1]) for s in eval_sessions}
    truths = {s: t for s, t in truths.items() if t is not None}
    if not truths:
        print(
            f"[bench run] notice: {ds.name} has no video ground truth: distillation is scored on the labeled "
            "test frames only (EKS needs video context, so it has no test-frame score)",
            flush=True,
        )
    fixed_test = _fixed_test(ds)
    return _Scoring(tracker, ds, n_train, floors, rigs, truths, fixed_test, _test_set(fixed_test, ds.view_names))


def _score(log, scoring: _Scoring, arms: _Arms) -> None:
    """Score every method on the held-out videos and the fixed labeled test frames, each beside the mean-pose
    floor of its seed's training split (``floors(seed)``, a `MeanPose`): ``mean_pose_error``, ``pose_ratio``
    and ``pose_slope`` rows (``video_`` ones on the videos; none on a cropped dataset's videos, whose boxes
    come from a detector run). Logs the long table, the means as metrics, ``curve.csv``, ``selection.csv``
    and ``frames.csv``."""
    kept = _Scores()  # what the long table holds
    for seed, key in zip(_member_seeds(scoring.tracker, arms.members), arms.members):
        kept.add(scoring.score("ensemble member", seed, key))
    kept.add(scoring.score("EKS", 0, xy_video={s: r.mean for s, r in arms.results_eval.items()}))
    curve = _score_networks(scoring, arms, kept)
    ds = scoring.ds
    tables = [
        long_rows(pd.concat(parts, ignore_index=True), metric)
        for metric, parts in (("video_pixel_error", kept.video), ("pixel_error", kept.test))
        if parts
    ]
    long = pd.concat(tables + kept.floor, ignore_index=True)
    log.table(long[LONG_COLUMNS])
    overall = long[(long["view"] == "all") & (long["keypoint"] == "all")]
    means = overall.groupby(["metric", "method"])["value"].mean()
    log.metrics({f"{m}/{label.replace('+', 'plus')}": v for (m, label), v in means.items() if np.isfinite(v)})
    log_csv(
        log,
        pd.DataFrame(curve, columns=["dataset", "method", "n_per_video", "n_pseudo", "seed", "metric", "value"]),
        "curve.csv",
    )
    log_csv(log, _selection_table(ds, arms.picks, arms.results), "selection.csv")
    log_csv(log, _frames_table(ds, arms.results, arms.picks), "frames.csv")


def _score_networks(scoring: _Scoring, arms: _Arms, kept: _Scores) -> list[dict]:
    """Score every trained network (and its triangulated variant, calibrated: the distilled model and ResNet-50),
    adding the default-N_v ones to ``kept``.

    Returns:
        the ``curve.csv`` rows: the distilled model's mean errors at every N_v, at its first seed.
    """
    curve = []
    first_seed = min((n.seed for n in arms.networks if n.label == "distilled"), default=0)
    for label, variant, seed, key in arms.networks:
        triangulate = bool(scoring.rigs) and label in ("distilled", "ResNet-50")
        tri_label = "distilled + triangulation" if label == "distilled" else "ResNet-50 + Anipose"
        default = variant is None or variant.n_per_video == arms.n_default
        for name, consistent in ((label, False), (tri_label, True))[: 1 + triangulate]:
            scores = scoring.score(name, seed, key, consistent=consistent)
            if default:
                kept.add(scores)
            if label != "distilled" or seed != first_seed:  # the curve: one seed at every N_v
                continue
            n_pseudo = sum(len(p.frames) for p in arms.picks[variant].values())
            for metric, parts in (("video_pixel_error", scores.video), ("pixel_error", scores.test)):
                if parts:
                    curve.append(
                        {
                            "dataset": scoring.ds.name,
                            "method": name,
                            "n_per_video": variant.n_per_video,
                            "n_pseudo": n_pseudo,
                            "seed": seed,
                            "metric": metric,
                            "value": float(np.nanmean(pd.concat(parts)["error"])),
                        }
                    )
    return curve


def _member_seeds(tracker, keys) -> list[int]:
    return [int(tracker.finished_run(None, k).data.params.get("seed", i)) for i, k in enumerate(keys)]


def _test_set(test, view_names):
    """Frame ids, labels (original pixels) and per-row rigs (None uncalibrated) of the fixed test split
    (`_fixed_test`), or None when it is empty."""
    if not len(test):
        return None
    rigs, subsets = None, {}
    if test.calibrated:  # one subset object per calibration, so rows group by identity
        rigs = [subsets.setdefault(id(r), r.subset(view_names)) for r in map(test.rig_for, range(len(test)))]
    return test.frame_ids, labels_in_original(test), rigs


def _frame_truth_error(ds, session, xy, frames=None) -> np.ndarray:
    """Mean true pixel error per frame of ``xy`` (``(N, V, K, 2)``), whose rows are video frames ``frames``
    (default ``0..N-1``); NaN without ground truth (real data) or past its end."""
    frames = np.arange(len(xy)) if frames is None else np.asarray(frames, int)
    truth = video_truth(ds.root, session, int(frames.max()) + 1 if len(frames) else 0)
    if truth is None:
        return np.full(len(xy), np.nan)
    out = np.full(len(xy), np.nan)
    inside = frames < len(truth)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        out[inside] = np.nanmean(pixel_error(xy[inside], truth[frames[inside]]), axis=(1, 2))
    return out


def _selection_table(ds, picks, results) -> pd.DataFrame:
    """Every picked frame: its sigma2_max (of the variant's labeler: EKS posterior, or the ensemble variance
    for median pseudo-labels; random picks get the EKS value too) and the true error of its pseudo-labels."""
    rows = []
    for variant, by_session in picks.items():
        for session, p in by_session.items():
            err = _frame_truth_error(ds, session, p.xy, p.frames)
            source = results[variant.source][session]
            sigma = frame_uncertainty(source.var if variant.source == "eks" else source.ens_var)[p.frames]
            rows.append(
                pd.DataFrame(
                    {
                        "dataset": ds.name,
                        "selector": variant.selector,
                        "n_per_video": variant.n_per_video,
                        "session": session,
                        "frame": p.frames,
                        "sigma2_max": sigma,
                        "cluster": p.selection.cluster,
                        "true_error": err,
                    }
                )
            )
    return pd.concat(rows, ignore_index=True)


def _frames_table(ds, results, picks) -> pd.DataFrame:
    kept = {s: p.selection.kept for v, by in picks.items() if v.selector == "EKS k-means" for s, p in by.items()}
    rows = []
    for session, eks in results["eks"].items():
        median = results["median"].get(session, eks)
        t = len(eks.mean)
        rows.append(
            pd.DataFrame(
                {
                    "dataset": ds.name,
                    "session": session,
                    "frame": np.arange(t),
                    "sigma2_max_eks": frame_uncertainty(eks.var),
                    "sigma2_max_ensemble": frame_uncertainty(eks.ens_var),
                    "error_eks": _frame_truth_error(ds, session, eks.mean),
                    "error_median": _frame_truth_error(ds, session, median.mean),
                    "kept": np.isin(np.arange(t), kept.get(session, [])),
                }
            )
        )
    return pd.concat(rows, ignore_index=True)


def write_tables(req: AblationRequest, tracker: Tracker, tables_dir, keys: list[str]) -> None:
    """The runs' tables (`write_run_tables`) and ``claims.csv``: the ``ablation.claims`` pairs as paired
    differences by seed on the held-out video and the test frames. EKS, one output of the whole ensemble, is
    paired with every seed of the method it is compared with."""
    tables_dir = Path(tables_dir)
    if not write_run_tables(tracker, keys, tables_dir, TABLES):
        return
    pairs = [(str(m), str(b)) for m, b in req.settings.get("claims") or ()]
    metrics = pd.read_csv(tables_dir / "metrics.csv")
    claims = paired_claims(metrics, pairs, ("video_pixel_error", "pixel_error"), shared=("EKS",))
    if len(claims):
        write_table_atomic(claims, tables_dir / "claims.csv")
    else:
        (tables_dir / "claims.csv").unlink(missing_ok=True)
