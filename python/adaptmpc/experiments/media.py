"""Media written by the experiments: videos of episodes (MP4, H.264, through
imageio's ffmpeg plugin, the ``video`` extra; animated GIF without it), the
task suite's stills, and PNG plots (matplotlib, Agg backend) of an episode's
record, of training losses and of success counts beside the paper's. Pillow,
imageio and matplotlib are imported when a file is written.
"""

from __future__ import annotations

import importlib.util
import logging
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np


def _pyplot() -> Any:
    """matplotlib.pyplot on the non-interactive Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write_gif(frames: list[Any], path: Path, frame_ms: int = 100) -> Path:
    """Frames (H, W, 3 uint8 arrays) as an animated GIF (a temporary file
    beside ``path`` renamed to it when whole: a failed write leaves none)."""
    from PIL import Image

    _check_frames(frames)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(f) for f in frames]
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.gif")
    try:  # written whole or not at all
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=frame_ms, loop=0,
                       optimize=True)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


log = logging.getLogger(__name__)


def video_format() -> str:
    """"mp4" when the video extra (imageio and its ffmpeg plugin) is
    installed, else "gif"."""
    have = all(importlib.util.find_spec(m) is not None for m in ("imageio", "imageio_ffmpeg"))
    return "mp4" if have else "gif"


class IncompleteVideoError(OSError):
    """The encoder ran but the file it left is not a whole MP4 (the disk
    filled up, or the file was cut short): nothing is kept."""


def mp4_is_complete(path: Path) -> bool:
    """Whether ``path`` is a whole MP4 file: top-level boxes that tile the
    file exactly, among them the file type (ftyp), the media data (mdat) and
    the index (moov, written last: a file cut short has none)."""
    seen = set()
    with open(path, "rb") as fh:
        size = os.fstat(fh.fileno()).st_size
        at = 0
        while at < size:
            fh.seek(at)
            head = fh.read(16)
            if len(head) < 8:
                return False
            length, kind = int.from_bytes(head[:4], "big"), head[4:8]
            if length == 1:  # a 64-bit size follows the type
                if len(head) < 16:
                    return False
                length = int.from_bytes(head[8:16], "big")
            elif length == 0:  # the box runs to the end of the file
                length = size - at
            if length < 8 or at + length > size:
                return False
            seen.add(kind)
            at += length
    return {b"ftyp", b"mdat", b"moov"} <= seen


def write_mp4(frames: list[Any], path: Path, fps: float = 10.0) -> Path:
    """Frames (H, W, 3 uint8 arrays) as an H.264 MP4 (yuv420p, which every
    player reads; the frames' sides must be even). The encoder writes a
    temporary file beside ``path``, renamed to it once it is a whole MP4
    (:func:`mp4_is_complete`); else it is removed and
    :class:`IncompleteVideoError` raised (the encoder does not report a full
    disk to its caller)."""
    import imageio.v2 as imageio

    _check_frames(frames)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.mp4")
    try:
        writer: Any = imageio.get_writer(tmp, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                                         pixelformat="yuv420p", quality=7, macro_block_size=2,
                                         ffmpeg_log_level="quiet")
        with writer:
            for frame in frames:
                writer.append_data(np.asarray(frame, dtype=np.uint8))
        if not mp4_is_complete(tmp):
            free = shutil.disk_usage(tmp.parent).free
            raise IncompleteVideoError(f"could not write {path}: the encoder left an incomplete MP4 "
                                       f"({tmp.stat().st_size} bytes; {free} bytes free on its disk)")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _check_frames(frames: list[Any]) -> None:
    if not frames:
        raise ValueError("no frames to write")
    first = np.asarray(frames[0])
    if first.dtype != np.uint8 or first.ndim != 3 or first.shape[2] != 3:
        raise TypeError(f"frames must be (H, W, 3) uint8 images, got {first.dtype} of shape {first.shape}")


def write_video(frames: list[Any], stem: Path, fps: float = 10.0) -> Path:
    """The frames as ``stem.mp4`` (:func:`write_mp4`) when the video extra
    is installed and the encoder runs, else as ``stem.gif``; returns the
    file written (the suffix is appended: a stem may contain dots). A video
    that cannot be written whole (a full disk) raises OSError: no file is
    reported written that is not."""
    stem = Path(stem)
    if video_format() == "mp4":
        mp4 = stem.with_name(stem.name + ".mp4")
        try:
            return write_mp4(frames, mp4, fps)
        except IncompleteVideoError:
            raise
        except (OSError, RuntimeError) as err:  # an encoder that cannot run: fall back, never lose the episode
            log.warning("could not write %s (%s); writing a GIF instead", mp4, err)
    return write_gif(frames, stem.with_name(stem.name + ".gif"), frame_ms=round(1000 / fps))


def plot_episode(record: dict[str, Any], out: Path) -> Path:
    """Distance to the target and, for adaptive controllers, beta, N and rho
    over time; the steps in which the object touches the fixture or the
    table are shaded."""
    plt = _pyplot()
    diag = record.get("diagnostics") or {}
    panels = [("distance (m)", record["distances"], "linear")]
    for name, label, scale in (("beta", "β", "linear"), ("N", "N", "log"), ("rho", "ρ", "log")):
        if name in diag:
            panels.append((label, diag[name], scale))
    fig, axes = plt.subplots(len(panels), 1, figsize=(7, 1.8 * len(panels)), sharex=True, squeeze=False)
    dt = float(record.get("dt", 0.05))
    t = [dt * (i + 1) for i in range(len(record["distances"]))]
    contacts = record.get("contacts") or []
    for ax, (label, values, scale) in zip(axes[:, 0], panels):
        ax.plot(t[: len(values)], values, lw=1.2)
        ax.set_ylabel(label)
        ax.set_yscale(scale)
        ax.grid(alpha=0.3)
        for k, touching in enumerate(contacts):  # shade the steps in contact
            if touching and k < len(t):
                ax.axvspan(t[k] - dt, t[k], color="tab:orange", alpha=0.15, lw=0)
    axes[-1, 0].set_xlabel("time (s)")
    outcome = "success" if record["success"] else "failure"
    axes[0, 0].set_title(f"{record['method']} on {record['task']}, seed {record['seed']}: {outcome}, "
                         f"final distance {100 * record['final_distance']:.2f} cm")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_losses(train: list[float], val: list[float], best: int, title: str, path: Path) -> Path:
    """Training and validation loss per epoch, with the kept (best) epoch marked."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=100)
    ax.semilogy(np.arange(1, len(train) + 1), train, label="training")
    ax.semilogy(np.arange(1, len(val) + 1), val, label="validation")
    ax.axvline(best + 1, color="0.6", ls="--", lw=1, label=f"kept (epoch {best + 1})")
    ax.set_xlabel("epoch")
    ax.set_ylabel("normalised next-state MSE")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_successes(methods: list[str], ours: list[float], paper: list[float | None], path: Path) -> Path:
    """Successes per method, ours (% of trials) beside the paper's (of 100), as a bar chart."""
    plt = _pyplot()
    x = np.arange(len(methods))
    fig, ax = plt.subplots(figsize=(8, 3.6), dpi=110)
    ax.bar(x - 0.2, ours, 0.4, label="ours (% of trials)")
    ax.bar(x + 0.2, [np.nan if p is None else p for p in paper], 0.4, label="paper (of 100)")
    ax.set_xticks(x, methods, rotation=15)
    ax.set_ylabel("successes (%)")
    ax.set_ylim(0, 100)
    ax.legend()
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def task_stills(tasks: list[str], path: Path, *, above: float = 0.06, columns: int = 5) -> Path:
    """One PNG of the tasks, ``columns`` to a row, each at its nominal
    fixture position with the object ``above`` metres over its seated pose
    (close up, labelled with the task's name)."""
    import mujoco
    from PIL import Image, ImageDraw

    from adaptmpc.envs import make, solve_ik
    from adaptmpc.envs.specs import seated_points

    if not tasks:
        raise ValueError("no tasks to render")
    tiles = []
    for name in tasks:
        env = make(name)
        targets = seated_points(env.task, np.asarray(env.task.target_xy, dtype=float)) + np.array([0.0, 0.0, above])
        q, _ = solve_ik(env.built, targets, env.q_seated)
        env.set_joint_state(q)
        cam = mujoco.MjvCamera()
        cam.lookat[:] = [*env.task.target_xy, env.task.fixture_top]
        cam.distance, cam.azimuth, cam.elevation = 0.6, 150, -25
        with mujoco.Renderer(env.model, 300, 300) as renderer:
            renderer.update_scene(env.data, cam)
            tile = Image.fromarray(renderer.render())
        ImageDraw.Draw(tile).text((8, 8), name, fill=(255, 255, 255))
        tiles.append(tile)
    rows = -(-len(tiles) // columns)
    width = min(columns, len(tiles))
    sheet = Image.new("RGB", (300 * width, 300 * rows))
    for k, tile in enumerate(tiles):
        sheet.paste(tile, (300 * (k % columns), 300 * (k // columns)))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(path)
    return path


__all__ = ["IncompleteVideoError", "mp4_is_complete", "plot_episode", "plot_losses", "plot_successes", "task_stills", "video_format", "write_gif", "write_mp4",
           "write_video"]
