"""Collecting prior data (adaptmpc.experiments.collect): labelled, resumable
and loadable; free motion without contacts at a drawn speed; the
controllers' warnings counted instead of printed one by one; a folder of
another collection policy refused before any work."""

from __future__ import annotations

from extras import requires

requires("sim")

import numpy as np
import pytest

from adaptmpc.data import TransitionDataset


def test_collection_is_labelled_resumable_and_loads(tmp_path):
    from adaptmpc.experiments.collect import FREE, collect

    counts = collect(tmp_path, episodes_per_task=1, free_motion=1, max_steps=10, tasks=("insert-cross",), progress=False)
    assert counts == {"insert-cross": 10, FREE: 10}
    again = collect(tmp_path, episodes_per_task=1, free_motion=1, max_steps=10, tasks=("insert-cross",), progress=False)
    assert sum(again.values()) == 0  # nothing collected twice
    data = TransitionDataset.load(tmp_path)
    assert data.tasks == [FREE, "insert-cross"] and len(data) == 20
    np.testing.assert_array_equal(data.x[1:10], data.x_next[0:9])  # consecutive transitions of one episode
    assert len(data.excluding("insert-cross")) == 10


def test_free_motion_is_collected_without_contacts_at_a_drawn_speed(tmp_path):
    import json

    import mujoco

    from adaptmpc.experiments.collect import FREE, POLICY, collect, collection_env

    contact = int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    assert collection_env(FREE, 5).model.opt.disableflags & contact
    assert not collection_env("insert-cross", 5).model.opt.disableflags & contact
    collect(tmp_path, episodes_per_task=1, free_motion=2, max_steps=5, tasks=("insert-cross",), progress=False)
    assert json.loads((tmp_path / "collection.json").read_text()) == {"policy": POLICY}
    metas = []
    for shard in sorted(tmp_path.rglob("ep-*.npz")):
        with np.load(shard) as z:
            metas.append(json.loads(str(z["meta"])))
    free = [m for m in metas if m["kind"] == FREE]
    task = [m for m in metas if m["kind"] != FREE]
    assert len(free) == 2 and all(not m["contacts"] and 0.15 <= m["speed"] <= 1 and 0.3 <= m["spread"] <= 1.5
                                  for m in free)
    assert len(task) == 1 and 1e-3 <= task[0]["explore_scale"] <= 1e-2
    assert free[0]["speed"] != free[1]["speed"]  # drawn per episode
    assert all(isinstance(m["controller_warnings"], int) for m in metas)


def test_collection_counts_the_controllers_warnings_instead_of_printing_each(tmp_path, caplog):
    from adaptmpc.experiments.collect import collect

    import json

    collect(tmp_path, episodes_per_task=2, free_motion=0, max_steps=60, tasks=("insert-cylinder",), progress=False)
    counted = 0
    for shard in tmp_path.rglob("ep-*.npz"):
        with np.load(shard) as z:
            counted += json.loads(str(z["meta"]))["controller_warnings"]
    assert counted > 0  # these episodes do warn (seeds 10000, 10001: 2 and 4 times)
    per_step = [r for r in caplog.records if r.name.startswith("adaptmpc.controllers")]
    assert per_step == []  # none reaches the log one by one
    summary = [r.getMessage() for r in caplog.records if r.name == "adaptmpc.experiments.collect"]
    assert len(summary) == 1 and f"warned {counted} times" in summary[0]


def test_a_folder_of_another_collection_policy_is_refused_before_any_work(tmp_path):
    import json

    from adaptmpc.experiments.collect import collect

    old = tmp_path / "old"
    (old / "free").mkdir(parents=True)
    (old / "free" / "ep-1.npz").write_bytes(b"")  # a shard from before the policy record
    with pytest.raises(ValueError, match="shards of an earlier collection policy"):
        collect(old, 1, 1, max_steps=5, progress=False)
    other = tmp_path / "other"
    other.mkdir()
    (other / "collection.json").write_text(json.dumps({"policy": 1}))
    with pytest.raises(ValueError, match="collection policy 1"):
        collect(other, 1, 1, max_steps=5, progress=False)
    assert sorted(p.name for p in other.iterdir()) == ["collection.json"]
