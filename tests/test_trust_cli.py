"""Every bad input to the command line is one line on stderr and exit
code 2: no traceback, no ANSI codes, no ``*.tmp`` left behind, the file named but its
content never echoed. Plus the smaller items: negative episode indices, ``gym.make_vec``
with a bad argument."""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import rovtune as rt
from rovtune import cli, harness

REPO = Path(__file__).resolve().parents[1]
MODEL = REPO / "envs" / "rovtune" / "data" / "models" / "ppo_fuzzy_tuner"
SECRET = "s3cr3t-content-token"


def rovtune_cmd(*args, timeout=300, cwd=None):
    return subprocess.run([sys.executable, "-m", "rovtune.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, cwd=cwd)


def assert_one_line_exit_2(r, *words):
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    warned = [ln for ln in lines if ": warning: " in ln and "error:" not in ln]  # e.g. --trust-model's
    lines = [ln for ln in lines if ln not in warned]
    assert len(lines) == 1 and all(ln.startswith("rovtune ") for ln in warned), r.stderr
    line = lines[0]
    assert "error:" in line and "Traceback" not in r.stderr and "\x1b[" not in r.stderr, r.stderr
    assert SECRET not in line, line
    for w in words:
        assert w.lower() in line.lower(), (w, line)
    return line


def no_tmp(folder: Path) -> None:
    left = [str(p) for p in folder.rglob("*") if p.name.endswith(".tmp") or ".tmp." in p.name] if folder.exists() else []
    assert not left, left


def evaluate(policy, out, *extra, suite="test", episodes=2):
    return rovtune_cmd("evaluate", "--suite", suite, "--policy", policy, "--out", out, "--episodes", episodes,
                       "--no-plots", "--no-progress", *extra)


# --------------------------------------------------------------------------- output folders


def test_out_dangling_symlink(tmp_path):
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "missing" / "target")
    line = assert_one_line_exit_2(evaluate("paper", link), "symbolic link")
    assert "link" in line


def test_out_under_proc(tmp_path):
    assert_one_line_exit_2(evaluate("paper", "/proc/rovtune-out/x"), "/proc")


@pytest.mark.parametrize("target", ["episodes.part.csv", "episodes.part.csv.tmp", "summary.json.tmp", "run.json.tmp"])
def test_full_disk_is_one_line_and_leaves_no_tmp(tmp_path, monkeypatch, capsys, target):
    """A write that fails with ENOSPC (injected into os.fsync for the file ``target``)."""
    real_fsync = os.fsync

    def fsync(fd):
        try:
            name = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            name = ""
        if name.endswith("/" + target):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # as fsync raises it: no file name
        return real_fsync(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    out = tmp_path / "o"
    code = cli.main(["evaluate", "--suite", "test", "--policy", "paper", "--episodes", "2", "--out", str(out),
                     "--no-plots", "--no-progress"])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2, err
    assert len(lines) == 1 and "No space left on device" in lines[0] and "Traceback" not in err, err
    assert str(out / target.removesuffix(".tmp")) in lines[0], err  # says where
    no_tmp(out)


# --------------------------------------------------------------------------- policy files


@pytest.mark.parametrize("content, words", [
    (b'{"gains": {"K": "fast"}, "note": "' + SECRET.encode() + b'"}', ["gain 'K' must be a number"]),
    (b'{"gains": {"K": -1.0}}', ["gains.json", "K = -1"]),
    (b'{"gains": {"Ge": 0.0}}', ["gains.json", "Ge"]),
    (b'{"gains": {"K": 5}, "note": "caf\xe9 ' + SECRET.encode() + b'"}', ["gains.json", "UTF-8"]),
    (b'{"gains": ' + SECRET.encode(), ["gains.json"]),
])
def test_bad_gains_file(tmp_path, content, words):
    f = tmp_path / "gains.json"
    f.write_bytes(content)
    out = tmp_path / "o"
    assert_one_line_exit_2(evaluate(f"optimized:{f}", out), *words)
    no_tmp(out)


@pytest.mark.parametrize("name, content, words", [
    ("s.json", b'\xff{"u_cmd": [1, 2]} ' + SECRET.encode(), ["s.json", "UTF-8"]),
    ("s.toml", b'u_cmd = [1.0, 2.0]\n\xff\xfe = 1 # ' + SECRET.encode(), ["s.toml"]),
    ("s.json", json.dumps({"u_cmd": [1.0, 2.0], "current_speed": [0.0, 0.5],
                           "gains": {"K": [[5.0, -1.0], [5.0, 5.0]]}}).encode(), ["s.json", "K"]),
    ("s.json", json.dumps({"u_cmd": [1.0, 2.0], "current_speed": [0.0, 0.5], "gains": {"Ge": 0.0}}).encode(), ["Ge"]),
    ("s.toml", b'u_cmd = [1.0, 2.0\n# ' + SECRET.encode(), ["s.toml"]),
])
def test_bad_schedule_file(tmp_path, name, content, words):
    f = tmp_path / name
    f.write_bytes(content)
    out = tmp_path / "o"
    assert_one_line_exit_2(evaluate(f"schedule:{f}", out), *words)
    no_tmp(out)


@pytest.fixture
def model(tmp_path):
    dst = tmp_path / "model"
    shutil.copytree(MODEL, dst)
    return dst


def test_shipped_model_copy_runs(model, tmp_path):
    r = evaluate(f"sb3:{model}", tmp_path / "o", episodes=1)
    assert r.returncode == 0, r.stderr


def test_truncated_weights(model, tmp_path):
    for f in model.iterdir():
        if f.suffix in (".pt", ".zip", ".safetensors", ".npz"):
            f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    assert_one_line_exit_2(evaluate(f"sb3:{model}", tmp_path / "o"), str(model))


def test_truncated_model_zip(tmp_path):
    folder = tmp_path / "zipmodel"
    folder.mkdir()
    shutil.copy(MODEL / "config.yaml", folder / "config.yaml")
    zsrc = REPO / "agents" / "models" / "ppo_fuzzy_tuner" / "model.zip"
    data = zsrc.read_bytes() if zsrc.exists() else b"PK\x03\x04" + b"\x00" * 200
    (folder / "model.zip").write_bytes(data[: len(data) // 3])
    for extra in ([], ["--trust-model"]):
        assert_one_line_exit_2(evaluate(f"sb3:{folder}", tmp_path / "o", *extra), str(folder))


def test_corrupt_normalisation_file(model, tmp_path):
    norm = [f for f in model.iterdir() if f.name.startswith(("normalization", "vecnormalize"))]
    assert norm
    for f in norm:
        f.write_bytes(b'{"obs_rms": {"mean": [' + SECRET.encode())
    assert_one_line_exit_2(evaluate(f"sb3:{model}", tmp_path / "o"), norm[0].name)


@pytest.mark.parametrize("text", ["- a\n- b\n", "just a string\n", f"env: [unclosed {SECRET}\n"])
def test_config_yaml_not_a_mapping(model, tmp_path, text):
    (model / "config.yaml").write_text(text)
    assert_one_line_exit_2(evaluate(f"sb3:{model}", tmp_path / "o"), "config.yaml")


def test_model_with_other_action_mode(model, tmp_path):
    cfg = (model / "config.yaml").read_text()
    assert "action_mode: absolute" in cfg
    (model / "config.yaml").write_text(cfg.replace("action_mode: absolute", "action_mode: extended"))
    assert_one_line_exit_2(evaluate(f"sb3:{model}", tmp_path / "o"), "action", str(model))


# --------------------------------------------------------------------------- ray


def test_failing_ray_backend_is_one_line(tmp_path, monkeypatch, capsys):
    ray = pytest.importorskip("ray")

    def broken_init(*a, **kw):
        raise ConnectionError("\x1b[31mcould not connect\x1b[0m to 10.0.0.1:6379\n  (details...)")

    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    monkeypatch.setattr(ray, "init", broken_init)
    code = cli.main(["evaluate", "--suite", "test", "--policy", "paper", "--episodes", "2", "--out",
                     str(tmp_path / "o"), "--backend", "ray", "--no-plots", "--no-progress"])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1, err
    assert "Ray" in lines[0] and "could not connect" in lines[0] and "\x1b" not in err


def test_unreachable_ray_address_fails_at_once(tmp_path):
    """ray.init(address=...) of a closed port retries for minutes, logging to stderr."""
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "o"
    r = rovtune_cmd("evaluate", "--suite", "test", "--policy", "paper", "--episodes", "2", "--out", out,
                    "--backend", "ray", "--ray-address", f"127.0.0.1:{port}", "--no-plots", "--no-progress",
                    timeout=60)
    assert_one_line_exit_2(r, "cannot reach Ray", f"127.0.0.1:{port}")
    assert not out.exists()


# --------------------------------------------------------------------------- messages


def test_one_line_drops_yaml_snippets_and_ansi():
    msg = ('cfg.yaml: invalid YAML (while parsing a flow sequence\n  in "<unicode string>", line 1, column 6:\n'
           f'    env: [{SECRET}\n         ^\nexpected \',\' or \']\'\n\x1b[31mred\x1b[0m)')
    out = cli.one_line(msg)
    assert SECRET not in out and "\x1b" not in out and "\n" not in out
    assert "while parsing a flow sequence" in out and "red" in out


def test_internal_error_is_one_line_exit_1(monkeypatch, capsys, tmp_path):
    def boom(*a, **kw):
        raise ZeroDivisionError("boom")

    monkeypatch.setattr(harness, "evaluate", boom)
    code = cli.main(["evaluate", "--suite", "test", "--policy", "paper", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 1 and err.count("\n") == 1 and "internal error: ZeroDivisionError: boom" in err


# --------------------------------------------------------------------------- smaller items


@pytest.mark.parametrize("episodes", [[-1], [0, -5], [2**64]])
def test_negative_or_huge_episode_index_is_value_error(episodes):
    from rovtune.policies import make_policy

    suite = rt.Suite.builtin("test")
    with pytest.raises(ValueError, match=str(episodes[-1])):
        harness.run_batch(suite, make_policy("paper"), episodes)
    with pytest.raises(ValueError, match=str(episodes[-1])):
        harness.seeds_of(suite, episodes)


def test_make_vec_with_bad_argument_prints_no_exception_ignored():
    code = ("import gymnasium as gym, rovtune\n"
            "try:\n    gym.make_vec('rovtune/FuzzyPidTuning-v0', num_envs=2, suite='no_such_suite')\n"
            "except Exception as e:\n    print(type(e).__name__)\n"
            "import gc; gc.collect()\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "ConfigError" in r.stdout
    assert "Exception ignored" not in r.stderr and "Traceback" not in r.stderr, r.stderr
