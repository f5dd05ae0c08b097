"""``rovtune animate`` and the renderer it shares with the environments.

A tiny GIF (a 3 s episode, 4 frames of 96 x 96 px) through the CLI; the errors for a bad
suffix, an episode outside the suite, a missing ffmpeg for ``.mp4`` (each exit code 2, one
line naming the argument, nothing written); the frames of an online policy carry the gains it
chose.
"""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

import rovtune
from rovtune import animate
from rovtune.cli import main
from rovtune.policies import make_policy


@pytest.fixture
def short_suite(tmp_path):
    path = tmp_path / "short.toml"
    path.write_text(rovtune.Suite.builtin("test").with_overrides({"duration": 3.0, "episodes": 2}).to_toml())
    return path


def test_tiny_gif_through_the_cli(tmp_path, short_suite, capsys):
    out = tmp_path / "sub" / "ep1.gif"
    code = main(["animate", "--suite", str(short_suite), "--episode", "1", "--policy", "paper",
                 "--out", str(out), "--size", "96", "--fps", "4"])
    assert code == 0
    assert "4 frames" in capsys.readouterr().out
    with Image.open(out) as im:
        assert im.format == "GIF" and im.size == (96, 96) and im.n_frames == 4
        frames = []
        for i in range(im.n_frames):
            im.seek(i)
            frames.append(np.asarray(im.convert("RGB")))
    assert not np.array_equal(frames[0], frames[-1])  # the vehicle moved


@pytest.mark.parametrize("argv, field", [
    (["--out", "{tmp}/a.avi"], "--out"),
    (["--out", "{tmp}/a.gif", "--episode", "2"], "--episode"),  # the suite has 2 episodes
    (["--out", "{tmp}/a.gif", "--episode", "-1"], "--episode"),  # argparse's check
    (["--out", "{tmp}/a.gif", "--policy", "nonsense"], "nonsense"),
    (["--out", "{tmp}/a.gif", "--fps", "0"], "--fps"),  # argparse's check
])
def test_bad_arguments_exit_2_and_write_nothing(tmp_path, short_suite, capsys, argv, field):
    argv = [a.format(tmp=tmp_path) for a in argv]
    try:
        code = main(["animate", "--suite", str(short_suite), *argv])
    except SystemExit as exc:  # argparse
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and field in err
    assert not any(tmp_path.glob("a.*"))


def test_mp4_without_ffmpeg_is_a_clear_error(tmp_path, short_suite, capsys, monkeypatch):
    monkeypatch.setattr(animate, "ffmpeg_path", lambda: None)
    code = main(["animate", "--suite", str(short_suite), "--out", str(tmp_path / "a.mp4")])
    assert code == 2
    err = capsys.readouterr().err
    assert "ffmpeg" in err and ".gif" in err
    assert not (tmp_path / "a.mp4").exists()


def test_online_policy_frames_carry_its_gains(short_suite):
    suite = rovtune.Suite.load(str(short_suite))
    ep = animate.simulate(suite, make_policy("schedule"), 0)
    traj = ep.trajectory
    assert len(traj) == 4  # the start and 3 decisions of 1 s
    table = make_policy("schedule")
    # the schedule's gains are in use from the first decision on
    assert all(g is not None and g.shape == (rovtune.NUM_GAINS,) for g in traj.gains)
    assert not np.allclose(traj.gains[1], rovtune.paper_gains())
    assert np.isfinite(ep.metrics["iae_cross_track"]) and traj.t == [0.0, 1.0, 2.0, 3.0]
    assert table.spec == "schedule"
