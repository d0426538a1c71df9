"""Rendering without MUJOCO_GL (adaptmpc.envs.rendering): the package
chooses the offscreen backend, as the command line does, or says in one line
how to."""

from __future__ import annotations

from extras import requires

requires("sim")

import os
import subprocess
import sys


def render_in_a_fresh_process(prelude: str = "") -> subprocess.CompletedProcess[str]:
    """gymnasium.make(...).render() in an interpreter without MUJOCO_GL (nor
    PyOpenGL's platform, nor a display): prints the frame's shape."""
    environ = {k: v for k, v in os.environ.items()
               if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY")}
    code = (prelude + "import gymnasium, adaptmpc.envs\n"
            "env = gymnasium.make('adaptmpc/insert-cylinder-v0', render_mode='rgb_array')\n"
            "env.reset(seed=0)\n"
            "frame = env.render()\n"
            "print(frame.shape, frame.dtype, int(frame.std() > 5))\n"
            "env.close()\n")
    return subprocess.run([sys.executable, "-c", code], env=environ, capture_output=True, text=True, timeout=300,
                          check=False)


def one_line_error(out: subprocess.CompletedProcess[str]) -> str:
    """The exception's line of a failed run (the traceback's last line)."""
    assert out.returncode != 0
    return out.stderr.strip().splitlines()[-1]


def test_render_without_mujoco_gl_chooses_the_offscreen_backend():
    out = render_in_a_fresh_process()
    if out.returncode == 0:
        assert out.stdout.split("\n")[0] == "(360, 480, 3) uint8 1", out.stderr
    else:  # no EGL on this machine: one line that says what to set
        line = one_line_error(out)
        assert line.startswith("adaptmpc.envs.rendering.RenderingError: render: "), out.stderr
        assert "MUJOCO_GL=egl" in line


def test_render_after_mujoco_was_imported_without_a_display_says_what_to_set():
    out = render_in_a_fresh_process("import mujoco\n")  # mujoco first: GLFW, which needs a display
    line = one_line_error(out)
    assert line.startswith("adaptmpc.envs.rendering.RenderingError: render: MuJoCo renders with GLFW"), out.stderr
    assert "set MUJOCO_GL=egl" in line
