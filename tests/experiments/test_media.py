"""Videos, pictures and plots (adaptmpc.experiments.media): videos are H.264
MP4 (GIF without the encoder), a truncated MP4 is not complete and one cut
short by a full disk is an error that keeps the records, the suite's picture
shows every task, and plot-episode writes a PNG."""

from __future__ import annotations

from extras import requires

requires("sim", "learn", "video")

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from adaptmpc.experiments.evaluate import evaluate
from adaptmpc.experiments.records import read_records


def test_videos_are_h264_mp4_and_gif_without_the_encoder(tmp_path, monkeypatch):
    from adaptmpc.experiments import media

    frames = [np.full((36, 48, 3), 10 * i, np.uint8) for i in range(12)]
    mp4 = media.write_video(frames, tmp_path / "clip")
    assert mp4.suffix == ".mp4" and mp4.read_bytes()[4:8] == b"ftyp"
    import imageio_ffmpeg

    probe = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-i", str(mp4)], capture_output=True, text=True,
                           check=False)
    assert "Video: h264" in probe.stderr and "48x36" in probe.stderr
    monkeypatch.setattr(media, "video_format", lambda: "gif")
    gif = media.write_video(frames, tmp_path / "clip")
    assert gif.suffix == ".gif" and gif.read_bytes()[:6] == b"GIF89a"
    with pytest.raises(ValueError, match="no frames"):
        media.write_mp4([], tmp_path / "empty.mp4")
    with pytest.raises(TypeError, match="uint8"):
        media.write_video([np.zeros((36, 48, 3))], tmp_path / "floats")
    monkeypatch.undo()
    dotted = media.write_video(frames, tmp_path / "my.task-zero-seed0")
    assert dotted.name == "my.task-zero-seed0.mp4"


def test_a_truncated_mp4_is_not_complete(tmp_path):
    from adaptmpc.experiments.media import mp4_is_complete, write_mp4

    frames = [np.random.default_rng(k).integers(0, 255, (32, 48, 3), dtype=np.uint8) for k in range(8)]
    path = write_mp4(frames, tmp_path / "clip.mp4")
    assert mp4_is_complete(path)
    raw = path.read_bytes()
    for cut in (8, len(raw) // 2, len(raw) - 1):
        path.write_bytes(raw[:cut])
        assert not mp4_is_complete(path)


_LIMITED = textwrap.dedent("""
    import resource, signal, sys
    from adaptmpc.experiments import media

    real = media.write_mp4

    def write_mp4_on_a_full_disk(*args, **kwargs):
        # The encoder (a child process) inherits a 4 KB limit on file size,
        # as if the disk were full; the records were written before.
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        old = resource.getrlimit(resource.RLIMIT_FSIZE)
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, old[1]))
        try:
            return real(*args, **kwargs)
        finally:
            resource.setrlimit(resource.RLIMIT_FSIZE, old)

    media.write_mp4 = write_mp4_on_a_full_disk
    from adaptmpc.experiments.cli import main
    sys.exit(main(sys.argv[1:]))
""")


def test_an_mp4_cut_short_by_a_full_disk_is_an_error_and_the_records_stay(tmp_path):
    result = subprocess.run([sys.executable, "-c", _LIMITED, "eval", "--method", "zero", "--task", "stack-square",
                             "--seeds", "0", "--out", str(tmp_path), "--video", "--quiet"],
                            capture_output=True, text=True, check=False, env=dict(os.environ, MUJOCO_GL="egl"),
                            timeout=300)
    assert result.returncode == 2, result.stderr
    assert "incomplete MP4" in result.stderr and "Traceback" not in result.stderr
    assert "wrote" not in result.stdout
    assert not list((tmp_path / "videos").iterdir())  # no partial file, under any name
    assert len(read_records(tmp_path / "episodes.jsonl")) == 1


def test_the_suite_picture_shows_every_task(tmp_path):
    import os

    from PIL import Image

    script = Path(__file__).resolve().parents[2] / "bench" / "render_tasks.py"
    done = subprocess.run([sys.executable, str(script), "--out", str(tmp_path / "s.png")], capture_output=True,
                          text=True, check=False, env=dict(os.environ, MUJOCO_GL="egl"), timeout=300)
    assert done.returncode == 0, done.stderr
    image = np.asarray(Image.open(tmp_path / "s.png"))
    assert image.shape == (600, 1500, 3)  # ten tiles of 300 x 300, five to a row
    tiles = [image[300 * (k // 5):300 * (k // 5 + 1), 300 * (k % 5):300 * (k % 5 + 1)] for k in range(10)]
    assert all(tile.std() > 10 for tile in tiles)  # every tile rendered, none blank


def test_plot_episode_writes_a_png(tiny_data, tmp_path):
    records = list(evaluate(["stack-cylinder"], ["adapt-linear"], [1], tmp_path, progress=False, data=tiny_data))
    assert records and records[0]["diagnostics"]["N"]
    result = subprocess.run([sys.executable, "-m", "adaptmpc", "plot-episode", "--run", str(tmp_path), "--task",
                             "stack-cylinder", "--method", "adapt-linear", "--seed", "1"],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    png = tmp_path / "plots" / "stack-cylinder-adapt-linear-seed1.png"
    assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
