"""``rovtune animate``: an animation (GIF or MP4) of one episode of a suite under a policy.

    rovtune animate --suite test --episode 3 --policy paper --out ep3.gif
    rovtune animate --suite train --episode 0 --policy sb3:ppo_fuzzy_tuner --out ep0.mp4

Episode ``I`` of a suite is the one ``rovtune evaluate`` reports as episode ``I`` (seed
``base_seed + I``). The episode is simulated in one engine (autoreset off) with the policy:
constant policies hold their gains, online ones act every decision interval. There is one frame
per decision interval, drawn by :class:`rovtune.envs.render.TrajectoryRenderer`: the view
follows the vehicle (half-width ``--radius`` m) with an inset of the whole path, the gains in
use, the cross-track error and the ocean current. The frames are written with
:class:`matplotlib.animation.FuncAnimation`: ``.gif`` with ``PillowWriter`` (Pillow comes with
matplotlib), ``.mp4`` with ``FFMpegWriter``, which needs an ``ffmpeg`` program (on ``PATH``, or
the one the ``imageio-ffmpeg`` package ships).
"""

from __future__ import annotations

import argparse
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rovtune.cli import UsageError

#: Output formats by file suffix.
FORMATS = (".gif", ".mp4")

DESCRIPTION = """\
Write an animation of one episode of a suite under a policy: one frame per decision
interval, the view following the vehicle (half-width --radius m) with an inset of the whole
path, the gains in use, the cross-track error and the ocean current.

Episode I is the one rovtune evaluate reports as episode I (seed base_seed + I). The
format follows the suffix of --out: .gif (written with Pillow, which comes with matplotlib)
or .mp4 (needs an ffmpeg program: on PATH, or the one of the imageio-ffmpeg package).

Examples:
  rovtune animate --suite test --episode 3 --policy paper --out ep3.gif
  rovtune animate --suite train --episode 0 --policy sb3:ppo_fuzzy_tuner --out ep0.mp4
"""


class AnimateError(UsageError):
    """A bad ``animate`` argument or a missing writer (printed by the CLI, exit code 2)."""


@dataclass
class Episode:
    """A simulated episode: its path, one recorded pose per decision interval, its metrics."""

    path_xy: np.ndarray
    trajectory: Any  # rovtune.envs.render.TrajectoryRecorder
    metrics: dict[str, float]
    seed: int


def simulate(suite: Any, policy: Any, episode: int, *, threads: int | None = 1) -> Episode:
    """Run episode ``episode`` of ``suite`` (a :class:`rovtune.Suite`) with ``policy`` (a
    :class:`rovtune.policies.Policy`), recording the pose, gains and current after every
    decision interval."""
    import rovtune as rt
    from rovtune.envs.render import TrajectoryRecorder
    from rovtune.harness import engine_kwargs, seeds_of

    seeds = seeds_of(suite, [episode])
    gains = policy.episode_gains(suite, seeds, threads=threads)
    eng = rt.Engine(suite, 1, threads=threads, autoreset="disabled", **engine_kwargs(policy))
    try:
        obs = eng.reset(seeds)
        path_xy = eng.path_points(0, 1024)
        traj = TrajectoryRecorder()
        if gains is None:
            policy.start(eng, obs)
        traj.append_state(eng.state(), np.asarray(gains, dtype=np.float64) if gains is not None else eng.gains())
        for _ in range(eng.max_decisions + 1):
            if eng.done().all():
                break
            if gains is not None:
                obs = eng.step_gains(np.ascontiguousarray(gains, dtype=np.float64))[0]
            else:
                out = policy.act(eng, obs)
                if policy.output == "gains":
                    obs = eng.step_gains(np.ascontiguousarray(out, dtype=np.float64))[0]
                else:
                    obs = eng.step(np.ascontiguousarray(out, dtype=np.float32))[0]
            traj.append_state(eng.state(), eng.gains())
        metrics = {k: float(v[0]) for k, v in eng.episode_metrics().items()}
    finally:
        eng.close()
    return Episode(path_xy, traj, metrics, int(seeds[0]))


def ffmpeg_path() -> str | None:
    """An ``ffmpeg`` executable: the one on ``PATH``, else the one of ``imageio-ffmpeg`` if that
    package is installed, else ``None``."""
    found = shutil.which("ffmpeg")
    if found:
        return found
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    try:
        exe = imageio_ffmpeg.get_ffmpeg_exe()
    except Exception:  # the package is there but its binary is not
        return None
    return exe if exe and os.path.exists(exe) else None


def check_out(out: str | os.PathLike[str]) -> Path:
    """The output path; :class:`AnimateError` for an unknown suffix or an MP4 without ffmpeg."""
    path = Path(out)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise AnimateError(f"--out: {str(out)!r} must end in .gif or .mp4 (the format follows the suffix)")
    if suffix == ".mp4" and ffmpeg_path() is None:
        raise AnimateError("--out: writing .mp4 needs ffmpeg, which was not found (not on PATH and no "
                           "imageio-ffmpeg package); install one (e.g. `apt install ffmpeg` or "
                           "`pip install imageio-ffmpeg`) or write a .gif instead")
    return path


def write_animation(ep: Episode, out: str | os.PathLike[str], *, title: str = "", fps: float = 10.0,
                    radius: float = 15.0, size: int = 480) -> Path:
    """Write one frame per recorded pose of ``ep`` to ``out`` (``.gif`` or ``.mp4``)."""
    import matplotlib
    from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter

    from rovtune.envs.render import TrajectoryRenderer

    path = check_out(out)
    if not (np.isfinite(fps) and fps > 0):
        raise AnimateError(f"--fps: expected a positive number, got {fps}")
    renderer = TrajectoryRenderer(size, size, view="follow", radius=radius)
    traj = ep.trajectory

    def frame(i: int) -> list:
        t = traj.t[i]
        renderer.draw(ep.path_xy, traj, f"{title}  t = {t:.1f} s" if t is not None else title, upto=i)
        return []

    path.parent.mkdir(parents=True, exist_ok=True)
    anim = FuncAnimation(renderer.figure, frame, frames=len(traj), blit=False, repeat=False)
    try:
        if path.suffix.lower() == ".gif":
            anim.save(str(path), writer=PillowWriter(fps=fps))
        else:
            with matplotlib.rc_context({"animation.ffmpeg_path": ffmpeg_path()}):
                anim.save(str(path), writer=FFMpegWriter(fps=fps))
    finally:
        renderer.close()
    return path


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register the ``animate`` subcommand."""
    from rovtune.argtypes import non_negative_int, positive_float, positive_int

    p = sub.add_parser(
        "animate",
        help="an animation (.gif or .mp4) of one episode of a suite under a policy",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--suite", required=True, help="built-in suite name (paper, train, test, stress) or TOML file")
    p.add_argument("--episode", type=non_negative_int, default=0, metavar="I",
                   help="episode index in the suite (seed base_seed + I; default 0)")
    p.add_argument("--policy", default="paper", metavar="SPEC",
                   help="policy spec, as for rovtune evaluate (default: paper)")
    # dest out_file, not out: the CLI treats args.out as an output folder (and locks it)
    p.add_argument("--out", dest="out_file", required=True, metavar="FILE", help="output file, .gif or .mp4")
    p.add_argument("--fps", type=positive_float, default=10.0,
                   help="frames per second; one frame per decision interval (default 10)")
    p.add_argument("--radius", type=positive_float, default=15.0,
                   help="half-width in m of the view that follows the vehicle (default 15)")
    p.add_argument("--size", type=positive_int, default=480, help="frame width and height in pixels (default 480)")
    p.add_argument("--trust-model", action="store_true",
                   help="allow sb3 models stored only as pickles (loading them can run code)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Simulate the episode and write the animation; prints the output path and the metrics."""
    from rovtune.harness import load_suite
    from rovtune.policies import make_policy

    out = check_out(args.out_file)  # before any simulation: a bad suffix or a missing ffmpeg fails fast
    suite = load_suite(args.suite)
    if not 0 <= args.episode < suite.episodes:
        raise AnimateError(f"--episode: {args.episode} is not an episode of suite {suite.name!r} "
                           f"(0 .. {suite.episodes - 1})")
    if args.size < 64 or args.size > 4096:
        raise AnimateError(f"--size: expected 64 .. 4096 pixels, got {args.size}")
    policy = make_policy(args.policy, trust=True) if args.trust_model else make_policy(args.policy)
    ep = simulate(suite, policy, args.episode)
    write_animation(ep, out, title=f"{suite.name} episode {args.episode}, {args.policy}", fps=args.fps,
                    radius=args.radius, size=args.size)
    m = ep.metrics
    print(f"{out}: {len(ep.trajectory)} frames; iae_cross_track {m['iae_cross_track']:.2f} m s, "
          f"success {int(m['success'])}")
    return 0
