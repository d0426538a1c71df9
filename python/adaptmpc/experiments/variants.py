"""Named variants of the methods, from a TOML file: each a prior and the
adaptive controller's options (:class:`~adaptmpc.controllers.AdaptiveOptions`),
runnable like a registry method once loaded (``adaptmpc eval --variants FILE
--method NAME``, ``adaptmpc table --variants FILE --methods A,B``) and by the
research scripts. The project's ablations are in
``bench/research/variants.toml``.

A variant is a table::

    [adapt-nn2-honest-rule]
    label = "adapt-nn2 under the honest forgetting rule and the divergence guard"
    prior = "nn2"                 # linear, gmm, gp, nn1, nn2, nn2s
    adapt = true                  # default true
    forgetting = "honest"         # "paper" (default), "honest", or a table of ForgettingOptions fields
    guard = 3.0                   # default: none
    horizon_model = "one-model"   # or "along-plan"
    kinematic_rows = false
    aliases = ["adapt-nn2-fixed"] # older ids (records under them resume)

Unknown keys, wrong types and impossible values are refused with the file
and the variant named; a variant may not take a registry method's id.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from adaptmpc import _toml
from adaptmpc.controllers.adaptive import AdaptiveOptions
from adaptmpc.core import ForgettingOptions
from adaptmpc.experiments import methods as _methods
from adaptmpc.experiments.methods import HONEST_FORGETTING, METHODS, Method

MAX_FILE_BYTES = 1 << 20
FORGETTING_RULES = {"paper": ForgettingOptions(), "honest": HONEST_FORGETTING}
_KEYS = {"label", "prior", "adapt", "forgetting", "guard", "horizon_model", "kinematic_rows", "aliases"}


class VariantFileError(ValueError):
    """A variants file that cannot be used, with the file and the variant named."""


def _forgetting(where: str, value: object) -> ForgettingOptions:
    if isinstance(value, str):
        if value not in FORGETTING_RULES:
            raise VariantFileError(f"{where}: forgetting must be one of {', '.join(FORGETTING_RULES)} or a table of "
                                   f"ForgettingOptions fields, got {value!r}")
        return FORGETTING_RULES[value]
    if isinstance(value, dict):
        fields = {f.name for f in dataclasses.fields(ForgettingOptions)}
        unknown = sorted(set(value) - fields)
        if unknown:
            raise VariantFileError(f"{where}: forgetting has unknown fields {unknown}; known: {sorted(fields)}")
        values: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in value.items()}
        try:
            return ForgettingOptions(**values)
        except (TypeError, ValueError) as err:
            raise VariantFileError(f"{where}: forgetting: {err}") from None
    raise VariantFileError(f"{where}: forgetting must be a string or a table, got {type(value).__name__}")


def variant_from_dict(name: str, table: dict[str, Any], where: str) -> Method:
    """The variant ``name`` of ``table`` (a TOML table); ``where`` names
    it in errors."""
    unknown = sorted(set(table) - _KEYS)
    if unknown:
        raise VariantFileError(f"{where}: unknown keys {unknown}; known: {sorted(_KEYS)}")
    for key in ("label", "prior"):
        if not isinstance(table.get(key), str) or not table[key]:
            raise VariantFileError(f"{where}: {key} must be a non-empty string")
    aliases = table.get("aliases", [])
    if not (isinstance(aliases, list) and all(isinstance(a, str) and a for a in aliases)):
        raise VariantFileError(f"{where}: aliases must be a list of non-empty strings")
    options: dict[str, Any] = {}
    for key in ("adapt", "kinematic_rows"):
        if key in table:
            if not isinstance(table[key], bool):
                raise VariantFileError(f"{where}: {key} must be true or false, got {table[key]!r}")
            options[key] = table[key]
    if "forgetting" in table:
        options["forgetting"] = _forgetting(where, table["forgetting"])
    if "guard" in table:
        options["guard"] = table["guard"]
    if "horizon_model" in table:
        options["horizon_model"] = table["horizon_model"]
    try:
        return Method(name, table["label"], "variant", prior=table["prior"], options=AdaptiveOptions(**options),
                      aliases=tuple(aliases))
    except (TypeError, ValueError) as err:
        raise VariantFileError(f"{where}: {err}") from None


def load_variants(path: str | Path) -> dict[str, Method]:
    """The variants of the TOML file ``path``, by id."""
    path = Path(path)
    if not path.is_file():
        raise VariantFileError(f"{path}: no such variants file (a regular file)")
    if path.stat().st_size > MAX_FILE_BYTES:
        raise VariantFileError(f"{path}: a variants file must be under {MAX_FILE_BYTES} bytes")
    try:
        tables = _toml.loads(path.read_text(encoding="utf-8"), str(path))
    except UnicodeDecodeError as err:
        raise VariantFileError(f"{path}: not a TOML file ({err})") from None
    except ValueError as err:
        raise VariantFileError(str(err)) from None
    out: dict[str, Method] = {}
    taken = set(METHODS) | set(_methods.aliases_of(METHODS))
    for name, table in tables.items():
        where = f"{path}: variant {name!r}"
        if not isinstance(table, dict):
            raise VariantFileError(f"{where} must be a table ([{name}])")
        variant = variant_from_dict(name, table, where)
        clash = ({name, *variant.aliases} & taken) | ({name, *variant.aliases} & (set(out) | set(
            _methods.aliases_of(out))))
        if clash:
            raise VariantFileError(f"{where}: {sorted(clash)} already names a method")
        out[name] = variant
    return out


def use_variants(path: str | Path | None) -> dict[str, Method]:
    """Loads the variants of ``path`` (None: none) into this process, beside
    the registry (:func:`~adaptmpc.experiments.methods.method` finds them;
    forked workers inherit them); returns them."""
    loaded = {} if path is None else load_variants(path)
    _methods._LOADED.clear()
    _methods._LOADED.update(loaded)
    return loaded


__all__ = ["FORGETTING_RULES", "VariantFileError", "load_variants", "use_variants", "variant_from_dict"]
