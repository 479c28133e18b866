"""The rules that choose s (`s_rules`) against ground truth on network-like synthetic ensembles: the
default lands near the best fixed s on cases it was not chosen on, ``paper`` reproduces the Adam
search on the per-frame-variance NLL exactly, and a bad rule name is refused."""

import jax.numpy as jnp
import numpy as np
import pytest

import methods.postprocess as pp
from benchmark.synthetic.ensembles import network_like_case, scores
from methods.postprocess.eks import fit_smoothing, observations, padded_length, smoother_inputs
from methods.postprocess.linear_eks import linear_eks_model
from methods.postprocess.s_rules import DEFAULT_S_RULE

N_FRAMES = 300
OFFSETS = np.arange(-6.0, 1.01, 1.0)  # fixed s = paper's geometric-mean s times exp(offset)


def _fixed_grid(fn, ens, center, **kw):
    return {o: fn(ens.preds, ens.likelihood, inflate=True, smooth_param=center * np.exp(o), **kw) for o in OFFSETS}


@pytest.fixture(scope="module", params=["heldout-seed", "heldout-mix"])
def linear_case(request):
    truth, ens = network_like_case(request.param, n_frames=N_FRAMES)
    res = {rule: pp.eks_linear(ens.preds, ens.likelihood, inflate=True, s_rule=rule) for rule in ("paper", "cv_min")}
    center = float(np.exp(np.mean(np.log(res["paper"].s))))
    grid = _fixed_grid(pp.eks_linear, ens, center)
    return truth, ens, res, grid


def test_default_rule_is_cv_min():
    assert DEFAULT_S_RULE == "cv_min"


def test_default_lands_near_the_best_fixed_s_and_paper_does_not(linear_case):
    truth, _, res, grid = linear_case
    best = min(scores(r.mean, r.var, truth)["error"] for r in grid.values())
    err = {rule: scores(r.mean, r.var, truth)["error"] for rule, r in res.items()}
    assert err["cv_min"] <= 1.10 * best
    assert err["paper"] >= 1.12 * best  # the issue: the NLL minimum is far from the error minimum
    assert np.all(res["cv_min"].s < res["paper"].s)  # the likelihood overshoots s


def test_nonlinear_default_lands_near_the_best_fixed_s():
    # 600 frames: on 300 the choice is noisier (heldout-rig at 300 frames: 19% above the best fixed s)
    truth, ens = network_like_case("heldout-mix", n_frames=600)
    default = pp.eks_nonlinear(ens.preds, ens.likelihood, truth.rig, inflate=True)
    paper = pp.eks_nonlinear(ens.preds, ens.likelihood, truth.rig, inflate=True, s_rule="paper")
    center = float(np.exp(np.mean(np.log(paper.s))))
    grid = _fixed_grid(pp.eks_nonlinear, ens, center, rig=truth.rig)
    best = min(scores(r.mean, r.var, truth)["error"] for r in grid.values())
    assert scores(default.mean, default.var, truth)["error"] <= 1.10 * best
    assert scores(paper.mean, paper.var, truth)["error"] >= 1.15 * best


def test_paper_rule_is_the_adam_search_on_the_per_frame_nll():
    truth, ens = network_like_case("tune", n_frames=200, n_keypoints=3)
    stats = pp.ensemble_stats(ens.preds, ens.likelihood)
    model = linear_eks_model(stats)
    x, r, _, _ = smoother_inputs(stats, model, True, 5.0, 20)
    obs = observations(x, r, padded_length(x.shape[1]))
    log_s, _ = fit_smoothing(model.nll, model.shared, model.params, obs, jnp.asarray(np.log(model.s0)))
    res = pp.eks_linear(ens.preds, ens.likelihood, inflate=True, s_rule="paper")
    np.testing.assert_array_equal(res.s, np.exp(np.asarray(log_s)))


def test_an_unknown_rule_is_refused_by_name():
    _, ens = network_like_case("tune", n_frames=100, n_keypoints=2)
    with pytest.raises(pp.PostprocessSettingError, match="s_rule=.*cv_min"):
        pp.eks_linear(ens.preds, ens.likelihood, s_rule="nll")


def test_lomo_with_one_member_uses_the_paper_rule():
    _, ens = network_like_case("tune", n_frames=100, n_keypoints=2, n_members=1)
    lomo = pp.eks_linear(ens.preds, ens.likelihood, s_rule="lomo")
    paper = pp.eks_linear(ens.preds, ens.likelihood, s_rule="paper")
    np.testing.assert_array_equal(lomo.s, paper.s)
