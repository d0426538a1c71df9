"""The compiled core: the variant of the C++ extension that this CPU runs
best (:mod:`adaptmpc._variants`), its names re-exported here. Private:
users import :mod:`adaptmpc.core`. Its interface is ``_core.pyi``."""

from adaptmpc._variants import load as _load

_module = _load()
globals().update({name: value for name, value in vars(_module).items()
                  if not name.startswith("__") or name == "__version__"})
del _load
