"""Which OpenGL backend MuJoCo renders with offscreen (the environments'
``render_mode="rgb_array"`` and the command line's videos), chosen in one
place.

MuJoCo reads ``MUJOCO_GL`` once, when it is imported, and without it uses
GLFW, which needs a display: on a headless Linux machine its first frame
fails with "an OpenGL platform library has not been loaded". So
:func:`choose_backend` sets ``MUJOCO_GL=egl`` (headless, GPU or Mesa) where it
is unset, on Linux, provided MuJoCo is not imported yet; importing
:mod:`adaptmpc.envs` calls it, before any of its modules imports MuJoCo. A
``MUJOCO_GL`` already set (``egl``, ``osmesa``, ``glfw``) is left as it is.
Where MuJoCo was imported first, without ``MUJOCO_GL``, on a machine without
a display, :func:`offscreen_renderer` says in one line to set it rather
than fail inside MuJoCo.
"""

from __future__ import annotations

import os
import sys
from typing import Any

OFFSCREEN = "egl"  # the backend chosen where MUJOCO_GL is unset (Linux)


class RenderingError(RuntimeError):
    """MuJoCo cannot render offscreen in this process (the message says how
    to make it)."""


def choose_backend() -> str | None:
    """Sets ``MUJOCO_GL`` to :data:`OFFSCREEN` where it is unset, on Linux,
    while MuJoCo is not yet imported (it reads the variable at its import);
    returns the variable's value (None: unset, MuJoCo's own default)."""
    if sys.platform.startswith("linux") and "mujoco" not in sys.modules:
        os.environ.setdefault("MUJOCO_GL", OFFSCREEN)
    return os.environ.get("MUJOCO_GL")


def _backend_in_use() -> str:
    """The backend MuJoCo chose at its import: egl, osmesa, glfw, cgl, ...;
    'disabled' (MUJOCO_GL=disable: no context is made), or 'unavailable' (its
    backend failed to import: making a context says why)."""
    import mujoco

    context = getattr(mujoco, "GLContext", None)
    if context is None:
        return "disabled"
    parts = str(getattr(context, "__module__", "")).split(".")
    return parts[1] if len(parts) == 2 and parts[0] == "mujoco" else "unavailable"


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def offscreen_renderer(model: Any, height: int, width: int) -> Any:
    """A ``mujoco.Renderer`` of ``model``, or :class:`RenderingError` (one
    line, naming ``MUJOCO_GL``) where MuJoCo's backend cannot render here."""
    import mujoco

    backend = _backend_in_use()
    how = (f"set MUJOCO_GL={OFFSCREEN} (or osmesa) in the environment before Python starts, or before "
           "mujoco is first imported")
    if backend == "glfw" and sys.platform.startswith("linux") and not _has_display():
        raise RenderingError(f"render: MuJoCo renders with GLFW in this process (MUJOCO_GL was unset or glfw when "
                             f"mujoco was first imported, before adaptmpc.envs could choose), which needs a display, "
                             f"and there is none: {how}")
    if backend == "disabled":
        raise RenderingError(f"render: MuJoCo's rendering is disabled in this process (MUJOCO_GL="
                             f"{os.environ.get('MUJOCO_GL', '')!r} when it was imported): {how}")
    try:
        return mujoco.Renderer(model, height, width)
    except Exception as err:  # MuJoCo's or the GL library's own, of many kinds
        text = " ".join(str(err).split())
        raise RenderingError(f"render: MuJoCo could not create an OpenGL context with its {backend} backend "
                             f"({type(err).__name__}: {text}); {how}") from err


__all__ = ["OFFSCREEN", "RenderingError", "choose_backend", "offscreen_renderer"]
