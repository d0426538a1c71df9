"""The README's examples run as written, and its table of methods is the
registry's."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_the_readme_has_examples():
    assert len(python_blocks()) >= 4


@pytest.mark.parametrize("index", range(len(python_blocks())))
def test_readme_example_runs(index, capsys, monkeypatch):
    monkeypatch.chdir(README.parent)  # the examples name files relative to the repository root
    exec(compile(python_blocks()[index], f"README.md example {index + 1}", "exec"), {"__name__": "readme"})


def test_the_readme_lists_the_registry():
    from adaptmpc.experiments.table import render_methods

    text = README.read_text()
    listed = text[text.index("<!-- methods -->") + len("<!-- methods -->\n"):text.index("<!-- /methods -->")]
    assert listed == render_methods()


def test_the_readme_trial_table_is_the_shipped_measured_rates():
    """The trial-seed table of the README and the rates the demo prints come
    from the same run (runs/table/rates.json, copied into the package)."""
    import json

    from adaptmpc.envs.specs import TASKS
    from adaptmpc.experiments.methods import TABLE_METHODS, known_methods
    from adaptmpc.experiments.table import MEASURED_RATES, render_markdown
    from adaptmpc.experiments.variants import use_variants

    rates = json.loads(MEASURED_RATES.read_text())
    assert rates["seeds"] == list(range(25))
    counts = {m: {t: rates["successes"][m][t] for t in TASKS} for m in rates["successes"]}
    try:  # the table's rows beyond the registry's are the project's variants: their labels
        use_variants(README.parent / "bench" / "research" / "variants.toml")
        table = render_markdown(counts, list(counts))
        assert set(counts) <= set(known_methods())
    finally:
        use_variants(None)
    assert table.split("\n\n")[0].strip() in README.read_text()
    assert set(TABLE_METHODS) <= set(counts)


def test_the_readme_new_task_table_is_the_shipped_measured_rates():
    """The README's table of the six new tasks and the rates the demo prints
    on them come from the same run (runs/table-new/rates-new.json)."""
    import json

    from adaptmpc.envs.specs import NEW_TASKS
    from adaptmpc.experiments.table import (
        MEASURED_RATES_NEW,
        NEW_SUITE_METHODS,
        render_robot_markdown,
    )

    rates = json.loads(MEASURED_RATES_NEW.read_text())
    assert rates["seeds"] == list(range(25))
    assert set(rates["successes"]) == set(NEW_SUITE_METHODS)
    assert all(set(row) == set(NEW_TASKS) for row in rates["successes"].values())
    table = render_robot_markdown(rates["successes"], list(NEW_SUITE_METHODS))
    assert table.strip() in README.read_text()


def test_the_readme_ur5e_table_is_the_shipped_robot_rates():
    """The README's UR5e table and the rates ``demo --robot`` prints come from
    the same run (runs/ur5e/rates.json, copied into the package)."""
    import json

    from adaptmpc.envs.specs import TASKS
    from adaptmpc.experiments.table import MEASURED_RATES_ROBOTS

    files = sorted(MEASURED_RATES_ROBOTS.glob("*.json"))
    assert files, "no robot's rates are shipped"
    text = README.read_text()
    section = text[text.index("## Using the controller on your own robot"):]
    for path in files:
        rates = json.loads(path.read_text())
        assert rates["seeds"] == list(range(25))
        for method, row in rates["successes"].items():
            line = next((ln for ln in section.splitlines() if ln.startswith(f"| {method} (")), None)
            assert line is not None, f"{method} has no row in the README's robot table"
            cells = [c.strip() for c in line.strip("|").split("|")][1:5]
            assert cells == [f"{row[t][0]}/{row[t][1]}" for t in TASKS], (method, cells)
