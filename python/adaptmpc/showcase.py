"""The main demonstration (``make demo``, ``adaptmpc demo``): one-shot
insertion of the cylindrical peg by the full method (adapt-nn2, the
contextual network prior adapted online), with the shipped prior that was
trained without any insertion of that peg. Prints the outcome, writes an
animated GIF of the episode and a plot of distance, beta, N and rho."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any


def write_gif(frames: list[Any], path: Path, frame_ms: int = 100) -> Path:
    """Frames (H, W, 3 uint8 arrays) as an animated GIF."""
    from PIL import Image

    if not frames:
        raise ValueError("no frames to write")
    path.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=frame_ms, loop=0, optimize=True)
    return path


def run_one_shot_demo(task: str = "insert-cylinder", seed: int = 0, out: Path = Path("runs/demo"),
                      method: str = "adapt-nn2", video: bool = True) -> dict[str, Any]:
    """Runs one episode of ``method`` on ``task`` from scratch and returns its record."""
    if video:
        os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen; before mujoco is imported
    from adaptmpc.envs import make
    from adaptmpc.episodes import make_controller, run_episode
    from adaptmpc.plots import plot_episode

    start = time.perf_counter()
    env = make(task, render_mode="rgb_array" if video else None)
    controller = make_controller(method, env)
    prior = getattr(getattr(controller, "mpc", None), "prior", None)
    if prior is not None and hasattr(prior, "manifest"):
        print(f"prior: {Path(prior.path).name}, trained on {', '.join(prior.manifest['trained_on'])} "
              f"(never on {task})")
    frames: list[Any] = []
    result = run_episode(env, controller, seed, method=method, on_frame=frames.append if video else None)
    record = result.to_json()
    outcome = "success" if result.success else "failure"
    first = "" if result.first_success_step is None else f", first within the threshold at {0.05 * (result.first_success_step + 1):.2f} s"
    print(f"{method} on {task}, seed {seed}, first attempt: {outcome}; final distance "
          f"{100 * result.final_distance:.2f} cm{first}; control step {1e3 * result.step_time_mean:.2f} ms mean, "
          f"{1e3 * result.step_time_max:.2f} ms max")
    out = Path(out)
    plot = plot_episode(record, out / f"{task}-{method}-seed{seed}.png")
    print(f"wrote {plot}")
    if video and frames:
        print(f"wrote {write_gif(frames, out / f'{task}-{method}-seed{seed}.gif')}")
    env.close()
    print(f"done in {time.perf_counter() - start:.0f} s")
    return record


__all__ = ["run_one_shot_demo", "write_gif"]
