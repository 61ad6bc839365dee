"""Animation: GIF always, MP4 with ffmpeg, real time, progress only on a terminal."""

import numpy as np
import pytest
from PIL import Image

from invpend import InvpendError
from invpend.app import scenarios
from invpend.cli import main
from invpend.plotting import animation
from invpend.sim.loop import simulate

from .conftest import unavailable


@pytest.fixture(scope="module")
def short_run():
    sc = scenarios.load("lqr-saturated")
    return simulate(sc.loop, sc.z0, duration=0.6, output_dt=0.01)


def test_gif_is_real_time(tmp_path, short_run):
    path = animation.animate(short_run, tmp_path / "a.gif", fps=10, quiet=True)
    with Image.open(path) as im:
        assert im.format == "GIF" and im.n_frames == 7  # 0.0, 0.1, ..., 0.6 s at 10 fps, speed 1
        assert im.info["duration"] == 100  # ms per frame: real time
        assert im.size[0] > 500
        im.seek(3)
        assert len(im.convert("RGB").getcolors(maxcolors=10_000) or []) > 5


def test_speed_changes_the_frame_times(short_run):
    np.testing.assert_allclose(animation.frame_times(short_run, 10, 2.0), np.arange(0, 0.61, 0.2), atol=1e-12)
    with pytest.raises(InvpendError, match="must be > 0"):
        animation.frame_times(short_run, 0, 1)


def test_mp4_with_ffmpeg(tmp_path, short_run):
    if animation.ffmpeg_path() is None:
        unavailable("no ffmpeg (pip install imageio-ffmpeg): the MP4 path is not exercised")
    path = animation.animate(short_run, tmp_path / "a.mp4", fps=10, plots=False, quiet=True)
    data = path.read_bytes()
    assert len(data) > 1000 and data[4:8] == b"ftyp"


def test_mp4_without_ffmpeg_is_a_clear_error(tmp_path, short_run, monkeypatch):
    monkeypatch.setattr(animation, "ffmpeg_path", lambda: None)
    with pytest.raises(InvpendError, match="MP4 needs ffmpeg"):
        animation.animate(short_run, tmp_path / "a.mp4")
    assert not (tmp_path / "a.mp4").exists()


def test_cli_animate(capsys, tmp_path):
    out = tmp_path / "swing.gif"
    assert main(["animate", "swing-up", "--out", str(out), "--duration", "0.4", "--fps", "5"]) == 0
    err = capsys.readouterr().err
    assert "written" in err and "rendering" not in err  # no progress bar when stderr is not a terminal
    with Image.open(out) as im:
        assert im.n_frames == 3
    assert main(["animate", "lqr", "--out", str(tmp_path / "x.avi")]) == 2
    assert main(["animate", "lqr", "--out", str(tmp_path / "x.gif"), "--duration", "-1"]) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["swing.gif"]
