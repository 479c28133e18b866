"""Seeded splits: pinned golden lists, determinism, nesting, no overlap, errors."""

from __future__ import annotations

import hashlib
import random

import pytest

from benchmark.loaders import SPLIT_VERSION, DatasetError, load_lightning_pose, make_split, split_datasets
from benchmark.loaders.splits import select_test_ids, split_for_dataset

IDS = [f"f{i:02d}" for i in range(20)]


def test_golden_lists_are_pinned():
    """A change of hashing, rounding or ordering shows here; bump SPLIT_VERSION with it."""
    assert SPLIT_VERSION == 1
    test = select_test_ids(IDS, dataset_name="toy", dataset_version=1, test_fraction=0.25)
    assert test == ["f16", "f09", "f02", "f05", "f13"]
    split = make_split(IDS, test, dataset_name="toy", dataset_version=1, seed=0, n_train="all")
    assert split.val == ["f14"]
    assert split.train == [
        "f07",
        "f10",
        "f17",
        "f03",
        "f06",
        "f11",
        "f18",
        "f15",
        "f08",
        "f01",
        "f04",
        "f12",
        "f00",
        "f19",
    ]
    assert split.test == test
    assert make_split(IDS, test, dataset_name="toy", dataset_version=1, seed=1, n_train=5).train == [
        "f18",
        "f06",
        "f17",
        "f15",
        "f10",
    ]


def test_order_is_sha256_of_name_version_seed_id():
    pool = [f for f in IDS if f != "f00"]
    split = make_split(pool, ["f00"], dataset_name="toy", dataset_version=3, seed=7, n_train="all", val_fraction=0.1)
    expected = sorted(pool, key=lambda f: hashlib.sha256(f"toy:v3:7:{f}".encode()).hexdigest())
    assert split.val + split.train == expected and len(split.val) == 2


def test_same_inputs_same_lists_and_input_order_irrelevant():
    ids = [f"labeled-data/s{i % 3}/img{i:04d}.png" for i in range(300)]
    test = select_test_ids(ids, dataset_name="d", dataset_version=2, test_fraction=0.25)
    shuffled = ids[:]
    random.Random(0).shuffle(shuffled)
    assert select_test_ids(shuffled, dataset_name="d", dataset_version=2, test_fraction=0.25) == test
    a = make_split(ids, test, dataset_name="d", dataset_version=2, seed=3, n_train=100)
    b = make_split(shuffled, list(reversed(test)), dataset_name="d", dataset_version=2, seed=3, n_train=100)
    assert a == b


def test_seeds_change_train_val_but_not_test():
    ids = [f"img{i:04d}" for i in range(400)]
    test = select_test_ids(ids, dataset_name="d", dataset_version=1, test_fraction=0.25)
    assert len(test) == 100
    s0 = make_split(ids, test, dataset_name="d", dataset_version=1, seed=0, n_train="all")
    s1 = make_split(ids, test, dataset_name="d", dataset_version=1, seed=1, n_train="all")
    assert s0.test == s1.test
    assert s0.train != s1.train and set(s0.val) != set(s1.val)
    assert len(s0.val) == 15 and len(s0.train) == 285  # 5% of 300, rounded
    other = make_split(ids, test, dataset_name="d", dataset_version=2, seed=0, n_train="all")
    assert other.train != s0.train  # the version enters the hash


def test_nested_n_and_no_overlap():
    ids = [f"img{i:04d}" for i in range(700)]
    test = select_test_ids(ids, dataset_name="d", dataset_version=1, test_fraction=0.25)
    splits = {
        n: make_split(ids, test, dataset_name="d", dataset_version=1, seed=5, n_train=n) for n in (100, 200, 400, "all")
    }
    assert splits[200].train[:100] == splits[100].train
    assert splits[400].train[:200] == splits[200].train
    assert splits["all"].train[:400] == splits[400].train
    assert len({tuple(s.val) for s in splits.values()}) == 1  # val does not depend on n
    full = splits["all"]
    assert not set(full.train) & set(full.val)
    assert not (set(full.train) | set(full.val)) & set(full.test)
    assert sorted(full.train + full.val + full.test) == sorted(ids)


def test_test_ids_are_excluded_from_the_pool():
    split = make_split(IDS, ["f03", "f04"], dataset_name="d", dataset_version=1, seed=0, n_train="all")
    assert {"f03", "f04"}.isdisjoint(split.train + split.val)


def test_too_many_training_frames_names_dataset_and_counts():
    with pytest.raises(DatasetError, match=r"fly v4: n_train=400 but only 18 training frames"):
        make_split(IDS, ["f00"], dataset_name="fly", dataset_version=4, seed=0, n_train=400)
    with pytest.raises(DatasetError, match="n_train must be"):
        make_split(IDS, [], dataset_name="fly", dataset_version=4, seed=0, n_train="some")


def test_split_for_dataset_uses_new_rows_as_test(make_layout):
    layout = make_layout(n_per=10, n_new_per=2)
    ds = load_lightning_pose(layout.root, version=1)
    cfg = {"split": {"val_fraction": 0.1, "test_fraction": 0.5}}
    split = split_for_dataset(ds, cfg, seed=0, n_train="all")
    assert sorted(split.test) == sorted(ds.test.frame_ids) and len(split.test) == 4
    assert len(split.val) == 2 and len(split.train) == 18
    train, val, test = split_datasets(ds, split)  # each split's rows in its label file's row order
    assert train.frame_ids == [f for f in ds.frame_ids if f in set(split.train)] != split.train
    assert val.frame_ids == [f for f in ds.frame_ids if f in set(split.val)]
    assert test.frame_ids == ds.test.frame_ids and sorted(test.frame_ids) == sorted(split.test)
    assert test.labels.shape == (4, 2, 3, 2)


def test_split_for_dataset_hashes_a_test_set_without_new_rows(make_layout):
    ds = load_lightning_pose(make_layout(n_per=10).root, version=1)
    a = split_for_dataset(ds, {"test_fraction": 0.25}, seed=0, n_train=10)
    b = split_for_dataset(ds, {"test_fraction": 0.25}, seed=1, n_train=10)
    assert a.test == b.test and len(a.test) == 5 and a.train != b.train
    _, _, test = split_datasets(ds, a)
    assert set(test.frame_ids) <= set(ds.frame_ids)
