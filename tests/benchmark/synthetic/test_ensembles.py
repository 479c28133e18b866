"""The network-like ensemble generator: each error source does what its parameter says, the sources at
0 draw what the generator always drew, and the named cases have the occlusion and error mix they claim."""

import numpy as np
import pytest

from benchmark.synthetic.ensembles import CASES, Truth, make_ensemble, network_like_case, scores


def _uv(T=50, V=2, K=3, seed=5):
    return np.random.default_rng(seed).normal(size=(T, V, K, 2)) * 20


def test_error_sources_at_zero_draw_what_the_old_generator_drew():
    uv, vis = _uv(), np.random.default_rng(6).uniform(size=(50, 2, 3)) > 0.3
    ens = make_ensemble(uv, np.random.default_rng(0), n_members=4, visible=vis)
    # values of the generator before the error sources were added (tests/helpers, commit a5c6461)
    assert ens.preds.sum() == pytest.approx(-1597.465997297969, abs=1e-9)
    assert ens.preds[1, 7, 1, 2, 0] == pytest.approx(-43.470043214235965, abs=1e-12)


def test_occluded_bias_is_ar1_in_time_shared_by_members_and_absent_where_visible():
    T, tau, bias = 20000, 30.0, 3.0
    uv = np.zeros((T, 2, 1, 2))
    visible = np.zeros((T, 2, 1), bool)
    visible[:, 1] = True  # view 1 visible throughout
    ens = make_ensemble(uv, np.random.default_rng(1), 3, 0.01, visible, 0.0, occluded_bias_px=bias, bias_timescale=tau)
    err = ens.preds.mean(axis=0)[:, 0, 0, 0]  # view 0, occluded
    assert err.std() == pytest.approx(bias, rel=0.1)
    lag1 = np.corrcoef(err[1:], err[:-1])[0, 1]
    assert lag1 == pytest.approx(np.exp(-1 / tau), abs=0.01)
    spread = (ens.preds[0] - ens.preds[1])[:, 0, 0, 0]
    assert spread.std() < 0.2  # shared by the members: their spread stays the per-entry noise
    assert np.abs(ens.preds[:, :, 1]).max() < 0.5  # no bias in the visible view


def test_swaps_exchange_the_pair_at_about_the_rate_asked():
    T = 4000
    uv = np.zeros((T, 1, 2, 2))
    uv[:, 0, 1] = 100.0  # keypoint 1 far from keypoint 0
    ens = make_ensemble(uv, np.random.default_rng(2), 3, 0.1, None, 0.0, swap_rate=0.05, swap_pairs=((0, 1),))
    swapped = np.all(np.abs(ens.preds[:, :, 0, 0] - 100.0) < 5, axis=(0, -1))
    assert 0.03 < swapped.mean() < 0.08
    np.testing.assert_array_equal(swapped, ens.outlier[:, 0, 0])


def test_member_offsets_are_constant_in_time_with_the_asked_spread():
    ens = make_ensemble(np.zeros((2000, 2, 20, 2)), np.random.default_rng(3), 5, 0.1, None, 0.0, member_offset_px=2.0)
    offsets = (ens.preds - np.median(ens.preds, axis=0)).mean(axis=1)  # (M, V, K, 2)
    assert offsets.std() == pytest.approx(2.0, rel=0.15)
    residual = ens.preds - ens.preds.mean(axis=1, keepdims=True)
    assert residual.std() < 0.5


@pytest.mark.parametrize("name", sorted(n for n, case in CASES.items() if case[3] != "speed"))
def test_cases_have_their_occlusion_and_a_larger_error_where_occluded(name):
    # the speed case (`extreme`, f = 1e5 px) is left out: its keypoint swaps span thousands of pixels, so its
    # median's error is ~75 px visible and occluded alike
    truth, ens = network_like_case(name, n_frames=300)
    assert ens.preds.shape[1:] == truth.uv.shape and truth.uv.shape[0] == 300
    assert 0.1 < 1 - truth.visible.mean() < 0.3
    median = np.median(ens.preds, axis=0)
    sc = scores(median, None, truth)
    assert sc["error_occluded"] > 2 * sc["error_visible"]
    # inside the image, mostly (renderer-like: the paths stay in front of every camera)
    width, height = truth.rig.cameras[0].size
    inside = (truth.uv[..., 0] > 0) & (truth.uv[..., 0] < width) & (truth.uv[..., 1] > 0) & (truth.uv[..., 1] < height)
    assert inside.mean() > 0.95


def test_scores_on_a_known_example():
    uv = np.zeros((4, 1, 1, 2))
    visible = np.array([True, True, False, False]).reshape(4, 1, 1)
    mean = np.zeros_like(uv)
    mean[2:, ..., 0] = 3.0  # occluded entries 3 px off in x
    sc = scores(mean, np.ones_like(uv), Truth(None, None, uv, visible))
    assert sc["error"] == pytest.approx(1.5) and sc["error_occluded"] == 3.0 and sc["error_visible"] == 0.0
    assert sc["coverage_90"] == pytest.approx(0.75)  # 6 of 8 coordinates within 1.645 sd
