"""The README's "of your own" snippets run as written (with a smaller episode count)."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCK = re.compile(r"```(\w+)\n(.*?)```", re.DOTALL)


def _blocks():
    return [(lang, body) for lang, body in BLOCK.findall(README.read_text())]


def _files_and_commands():
    """Files the README writes (a block whose first line is ``# NAME.ext``) and the
    ``rovtune`` command lines of the bash blocks that use them."""
    files, commands = {}, []
    for lang, body in _blocks():
        first = body.splitlines()[0]
        m = re.fullmatch(r"# (my[\w.]*\.(?:toml|py))", first)
        if m:
            files[m.group(1)] = body
        elif lang == "bash":
            for part in re.split(r"&&|\n", body):
                part = part.strip()
                if part.startswith("rovtune ") and any(f in part for f in ("my.toml", "my_schedule", "my_policy")):
                    commands.append(part)
    return files, commands


def test_readme_has_the_three_snippets():
    files, commands = _files_and_commands()
    assert set(files) == {"my.toml", "my_schedule.py", "my_policy.py"}
    assert len(commands) == 4  # suite check, compare, two evaluates


@pytest.mark.parametrize("index", range(4))
def test_readme_command_runs(tmp_path, index):
    files, commands = _files_and_commands()
    for name, body in files.items():
        (tmp_path / name).write_text(body)
    argv = shlex.split(commands[index])
    if argv[1] in ("evaluate", "compare"):
        argv += ["--episodes", "3", "--no-plots"]
    r = subprocess.run([sys.executable, "-m", "rovtune", *argv[1:]], cwd=tmp_path,
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, f"{commands[index]}: {r.stderr[-2000:]}"
