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


_RAY_COLLECT = """
import sys
from pathlib import Path
from adaptmpc.experiments.collect import collect
out = Path(sys.argv[1])
counts = collect(out, episodes_per_task=2, free_motion=1, max_steps=6, tasks=("stack-square",), progress=False,
                 workers=2, backend=sys.argv[2])
print(sum(counts.values()))
"""


def test_a_ray_collection_writes_the_local_collections_shards_and_resumes(tmp_path):
    """On a local Ray instance of two CPUs (in a process of its own, as
    Ray leaves threads behind): the shards of a local collection with the
    same seeds (every array and the metadata), written by the driver; a
    second run collects nothing, and a lost shard is collected again,
    alone."""
    requires("ray")
    import json
    import os
    import subprocess
    import sys

    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0")

    def run(folder, backend):
        result = subprocess.run([sys.executable, "-c", _RAY_COLLECT, str(tmp_path / folder), backend],
                                capture_output=True, text=True, check=False, env=env, timeout=300)
        assert result.returncode == 0, result.stderr
        return int(result.stdout.split()[-1])

    assert run("local", "local") == run("ray", "ray") == 18  # 3 episodes of 6 steps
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
    assert run("ray", "ray") == 0
    (tmp_path / "ray" / shards[0]).unlink()
    assert run("ray", "ray") == 6 and (tmp_path / "ray" / shards[0]).exists()


def test_a_node_whose_robot_model_differs_is_refused(tmp_path, monkeypatch):
    """A process (a Ray node) that finds the robot's model files with
    another fingerprint than the driver's refuses to simulate, naming both."""
    import dataclasses

    from adaptmpc.envs.robot import inspect_robot, load_robot
    from adaptmpc.experiments import collect as module
    from planar_arm import ARM

    (tmp_path / "arm.xml").write_text(ARM.format(
        option="", joint1='<joint name="j1" axis="0 1 0" range="-2 2"/>', joint2='<joint name="j2" axis="0 1 0"/>',
        branch="", actuators='<motor name="m1" joint="j1" ctrlrange="-20 20"/><motor name="m2" joint="j2" '
                             'ctrlrange="-5 5"/>'))
    (tmp_path / "arm.toml").write_text('name = "arm"\nmjcf = "arm.xml"\nsite = "tool"\ncontrol_rate = 20.0\n')
    info = inspect_robot(load_robot(tmp_path / "arm.toml"))
    monkeypatch.setattr(module, "_CHECKED_HERE", set())
    module._check_robot_here(info)  # the same files: passes, and is not checked again
    assert info.digest in module._CHECKED_HERE
    other = dataclasses.replace(info, digest="0123456789abcdef")
    with pytest.raises(ValueError, match=f"has the fingerprint {info.digest}, not 0123456789abcdef"):
        module._check_robot_here(other)


@pytest.mark.parametrize("kwargs, message", [({"backend": "dask"}, "backend must be 'local' or 'ray'"),
                                             ({"workers": 0}, "workers must be an integer >= 1")])
def test_collection_checks_its_executor(tmp_path, kwargs, message):
    from adaptmpc.experiments.collect import collect

    with pytest.raises(ValueError, match=message):
        collect(tmp_path, episodes_per_task=1, free_motion=0, max_steps=4, tasks=("stack-square",), progress=False,
                **kwargs)
    assert not any(tmp_path.iterdir())
