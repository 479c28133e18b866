"""Which labelled frames the variance calibration may use: none a member trained on, none of the test split."""

from types import SimpleNamespace

from benchmark.ablations.ensemble import heldout_frames


def test_heldout_frames_leave_out_every_members_training_frames_and_the_test_split():
    ds = SimpleNamespace(frame_ids=[f"f{i}" for i in range(10)])
    train = [["f0", "f1", "f2"], ["f2", "f3"], ["f5"]]
    assert heldout_frames(ds, train, {"f9", "f4"}) == ["f6", "f7", "f8"]
    assert heldout_frames(ds, [list(ds.frame_ids)], set()) == []
