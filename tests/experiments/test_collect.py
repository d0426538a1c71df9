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


def test_a_ray_collection_writes_the_local_collections_shards_and_resumes(tmp_path, monkeypatch):
    """On a local Ray instance of two CPUs: the shards of a local
    collection with the same seeds (every array and the metadata), written
    by the driver; a second run collects nothing, and a lost shard is
    collected again, alone."""
    requires("ray")
    import json

    from adaptmpc.experiments.collect import FREE, collect

    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    kwargs = dict(episodes_per_task=2, free_motion=1, max_steps=6, tasks=("stack-square",), progress=False)
    local = collect(tmp_path / "local", **kwargs)
    ray = collect(tmp_path / "ray", workers=2, backend="ray", **kwargs)
    assert ray == local == {"stack-square": 12, FREE: 6}
    shards = sorted(p.relative_to(tmp_path / "local") for p in (tmp_path / "local").rglob("*.npz"))
    assert shards == sorted(p.relative_to(tmp_path / "ray") for p in (tmp_path / "ray").rglob("*.npz"))
    assert len(shards) == 3
    for shard in shards:
        with np.load(tmp_path / "local" / shard) as a, np.load(tmp_path / "ray" / shard) as b:
            assert sorted(a.files) == sorted(b.files)
            for key in a.files:
                if key == "meta":
                    assert json.loads(str(a[key])) == json.loads(str(b[key]))
                else:
                    np.testing.assert_array_equal(a[key], b[key])
    assert sum(collect(tmp_path / "ray", workers=2, backend="ray", **kwargs).values()) == 0
    (tmp_path / "ray" / shards[0]).unlink()
    again = collect(tmp_path / "ray", workers=2, backend="ray", **kwargs)
    assert sum(again.values()) == 6 and (tmp_path / "ray" / shards[0]).exists()


@pytest.mark.parametrize("kwargs, message", [({"backend": "dask"}, "backend must be 'local' or 'ray'"),
                                             ({"workers": 0}, "workers must be an integer >= 1")])
def test_collection_checks_its_executor(tmp_path, kwargs, message):
    from adaptmpc.experiments.collect import collect

    with pytest.raises(ValueError, match=message):
        collect(tmp_path, episodes_per_task=1, free_motion=0, max_steps=4, tasks=("stack-square",), progress=False,
                **kwargs)
    assert not any(tmp_path.iterdir())
