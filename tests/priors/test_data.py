"""The prior data (adaptmpc.data.TransitionDataset): a saved dataset loads
and its hold-one-out split never contains the held-out task; an unreadable
shard is named."""

from __future__ import annotations

from extras import requires

requires("sim")

import numpy as np
import pytest

from adaptmpc.data import TransitionDataset

from point_mass import dataset, point_mass


def test_hold_one_out_split_never_contains_the_held_out_task(tmp_path):
    rng = np.random.default_rng(7)
    data = TransitionDataset.concatenate([dataset(*point_mass(1.0, np.zeros(3)), 100, rng, t) for t in ("a", "b", "c")])
    data.save(tmp_path / "shard-000.npz", meta={"note": "test"})
    loaded = TransitionDataset.load(tmp_path)
    assert len(loaded) == 300 and loaded.tasks == ["a", "b", "c"]
    split = loaded.excluding("b")
    assert "b" not in set(split.task.tolist()) and len(split) == 200


def test_an_unreadable_shard_is_named(data):
    from adaptmpc.data import TransitionDataset

    shard = min(data.rglob("*.npz"))
    shard.write_bytes(shard.read_bytes()[: shard.stat().st_size // 2])
    with pytest.raises(ValueError, match=f"cannot read the dataset shard {shard}"):
        TransitionDataset.load(data)
