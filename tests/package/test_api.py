"""The package's public surface: the stub file matches the compiled module,
the public names exist, and the package is marked as typed."""

from __future__ import annotations

import ast
import importlib.resources
import inspect
import re

import pytest

import adaptmpc
from adaptmpc import _core, core

STUB = importlib.resources.files("adaptmpc") / "_core.pyi"


def stub_tree():
    return ast.parse(STUB.read_text())


def stub_signatures():
    """{qualified name: [parameter names]} and {class: {member names}} from the stub."""
    funcs, classes, names = {}, {}, set()
    for node in stub_tree().body:
        if isinstance(node, ast.FunctionDef):
            funcs[node.name] = [a.arg for a in node.args.args]
            names.add(node.name)
        elif isinstance(node, ast.ClassDef):
            names.add(node.name)
            classes[node.name] = set()
            for item in node.body:
                if isinstance(item, ast.FunctionDef):
                    classes[node.name].add(item.name)
                    funcs[f"{node.name}.{item.name}"] = [a.arg for a in item.args.args if a.arg != "self"]
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
    return funcs, classes, names


def pybind_parameters(obj) -> list[str]:
    """Parameter names from a pybind11 docstring signature 'name(a: T, b: U = 1) -> R'."""
    first = (obj.__doc__ or "").strip().splitlines()[0]
    inside = first[first.index("(") + 1 :]
    depth, params, current = 0, [], ""
    for ch in inside:
        if ch in "([{":
            depth += 1
        elif ch in ")]}":
            if depth == 0:
                params.append(current)
                break
            depth -= 1
        if ch == "," and depth == 0:
            params.append(current)
            current = ""
        else:
            current += ch
    names = [re.match(r"\s*(\w+)", p).group(1) for p in params if p.strip()]
    return [n for n in names if n != "self"]


def public(obj):
    return {n for n in dir(obj) if not n.startswith("_")}


def test_stub_names_match_the_module():
    _, classes, names = stub_signatures()
    module_names = {n for n in public(_core)} | {"__version__"}
    private = {n for n in names if n.startswith("_") and n != "__version__"}  # for the benchmarks
    assert names - private == module_names
    assert all(hasattr(_core, n) for n in private), private
    for cls, members in classes.items():
        compiled = getattr(_core, cls)
        if issubclass(compiled, BaseException):
            continue
        assert members - {"__init__"} == public(compiled), cls


def test_stub_parameters_match_the_module():
    funcs, _, _ = stub_signatures()
    for qualname, params in funcs.items():
        owner, _, name = qualname.rpartition(".")
        obj = getattr(getattr(_core, owner), name) if owner else getattr(_core, name)
        if isinstance(obj, property):
            continue
        assert pybind_parameters(obj) == params, qualname


def test_public_api_names_exist():
    for name in core.__all__:
        assert hasattr(core, name), name
    assert adaptmpc.__version__ == _core.__version__


def test_package_is_typed():
    assert (importlib.resources.files("adaptmpc") / "py.typed").is_file()


@pytest.mark.parametrize("fn", [core.lqr_backward, core.niw_map, core.condition_gaussian, core.adapt_forgetting, core.box_qp])
def test_public_functions_are_documented(fn):
    assert fn.__doc__ and len(inspect.getdoc(fn)) > 80
