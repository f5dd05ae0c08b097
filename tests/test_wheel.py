"""The wheel as users install it: one ``cp310-abi3`` wheel holding the package, its stubs,
the shipped models and hyperparameters, and nothing else; installed outside the clone it
evaluates a shipped model by name and finds its hyperparameters in the package.

The wheel is ``dist/rovtune-*.whl``, built by ``make wheel`` (``make test`` builds it
first). ``make test`` sets ``ROVTUNE_WHEEL_DIR``: the wheel must then exist there and these
tests fail without it. Run directly (plain ``pytest``), they skip when no wheel was built,
or when the wheel is older than the sources it packs (rebuild with ``make wheel``).

Installed with ``pip install --no-deps --no-index --target DIR`` and run with
``PYTHONPATH=DIR`` from a folder outside the clone, using this interpreter's dependencies.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "envs" / "rovtune"
#: What the wheel is built from (newer than the wheel: stale).
SOURCES = [PKG, ROOT / "rust" / "core" / "src", ROOT / "rust" / "py" / "src",
           ROOT / "Cargo.toml", ROOT / "Cargo.lock", ROOT / "rust" / "core" / "Cargo.toml",
           ROOT / "rust" / "py" / "Cargo.toml", ROOT / "pyproject.toml"]


def _package_files() -> dict[str, Path]:
    """The files of the package in the clone, by their name in the wheel (no caches, no
    extension built into the source folder)."""
    files = {}
    for p in sorted(PKG.rglob("*")):
        if p.is_file() and "__pycache__" not in p.parts and p.suffix not in {".pyc", ".so"}:
            files["rovtune/" + p.relative_to(PKG).as_posix()] = p
    return files


def _newest_source() -> tuple[float, Path]:
    newest = (0.0, ROOT)
    for src in SOURCES:
        for p in ([src] if src.is_file() else src.rglob("*")):
            if p.is_file() and "__pycache__" not in p.parts and p.suffix not in {".pyc", ".so"}:
                newest = max(newest, (p.stat().st_mtime, p))
    return newest


@pytest.fixture(scope="module")
def wheel() -> Path:
    required = os.environ.get("ROVTUNE_WHEEL_DIR")
    folder = Path(required) if required else ROOT / "dist"
    wheels = sorted(folder.glob("rovtune-*.whl"))
    if not wheels:
        if required:
            pytest.fail(f"ROVTUNE_WHEEL_DIR={required} holds no rovtune-*.whl (make wheel builds it)")
        pytest.skip("no wheel built: make wheel builds dist/rovtune-*.whl")
    if len(wheels) > 1:
        pytest.fail(f"{folder} holds several wheels: {[w.name for w in wheels]}")
    if not required:
        mtime, newest = _newest_source()
        if mtime > wheels[0].stat().st_mtime:
            pytest.skip(f"{wheels[0].name} is older than {newest.relative_to(ROOT)}: make wheel rebuilds it")
    return wheels[0]


@pytest.fixture(scope="module")
def installed(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    target = tmp_path_factory.mktemp("wheel_site")
    proc = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-index",
                           "--no-compile", "--disable-pip-version-check", "--target", str(target),
                           str(wheel)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"pip install failed:\n{proc.stdout}\n{proc.stderr}"
    return target


def _run(args: list[str], site: Path | None, cwd: Path) -> str:
    """``python ARGS`` in ``cwd``; with ``site``: only ``site`` on PYTHONPATH (the clone's
    editable install stays behind it, and the test checks it is not what gets imported)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.update(PYTHONWARNINGS="ignore", MPLBACKEND="Agg")
    if site is not None:
        env["PYTHONPATH"] = str(site)
    proc = subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, f"{args} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def test_wheel_is_abi3_and_holds_the_package_and_its_data(wheel: Path):
    assert wheel.name.startswith("rovtune-") and "-cp310-abi3-" in wheel.name, wheel.name
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        info = next(n for n in names if n.endswith(".dist-info/METADATA"))
        dist_info = info.split("/")[0]
        metadata = zf.read(info).decode()
        in_package = {n for n in names if n.startswith("rovtune/")}
        # nothing outside the package and its dist-info (no agents/, tests/, examples/, ...)
        assert names - in_package == {n for n in names if n.startswith(dist_info + "/")}
        assert f"{dist_info}/licenses/LICENSE" in names
        assert zf.read(f"{dist_info}/licenses/LICENSE") == (ROOT / "LICENSE").read_bytes()
        # exactly the package in the clone, byte for byte, plus the abi3 extension
        expected = _package_files()
        wanted = set(expected) | {"rovtune/_core.abi3.so"}
        assert not wanted - in_package, f"missing from the wheel: {sorted(wanted - in_package)}"
        assert not in_package - wanted, f"not in the package sources: {sorted(in_package - wanted)}"
        for name, path in expected.items():
            assert zf.read(name) == path.read_bytes(), f"{name} differs from {path}"
    assert "Requires-Python: >=3.10" in metadata
    for name in ["rovtune/py.typed", "rovtune/_core.pyi", "rovtune/__main__.py",
                 "rovtune/data/hyperparams/ppo.yml", "rovtune/data/optimized_gains.json",
                 "rovtune/data/schedule_default.json"]:
        assert name in in_package
    for model in ["ppo_fuzzy_tuner", "ppo_extended_tuner"]:
        for f in ["model.json", "policy.pt", "normalization.json", "config.yaml"]:
            assert f"rovtune/data/models/{model}/{f}" in in_package
    assert not any("__pycache__" in n or n.endswith((".pyc", ".pkl", ".zip")) for n in names)


def test_installed_wheel_finds_models_and_hyperparameters_outside_the_clone(installed: Path, tmp_path: Path):
    code = (
        "import json, sys, rovtune, rovtune._core as c\n"
        "from rovtune import zoo\n"
        "from rovtune.hyperparams import load_hyperparams\n"
        "section, source = load_hyperparams('ppo')\n"
        "print(json.dumps({'rovtune': rovtune.__file__, 'core': c.__file__,\n"
        "  'models': zoo.model_names(), 'model': str(zoo.model_path('ppo_fuzzy_tuner')),\n"
        "  'hp_source': source, 'hp_keys': sorted(section), 'path': sys.path}))\n")
    got = json.loads(_run(["-c", code], installed, tmp_path))
    site = str(installed.resolve())
    for key in ["rovtune", "core", "model", "hp_source"]:
        assert str(Path(got[key]).resolve()).startswith(site + os.sep), (key, got[key])
    assert Path(got["core"]).name == "_core.abi3.so"
    assert {"ppo_fuzzy_tuner", "ppo_extended_tuner"} <= set(got["models"])
    assert Path(got["hp_source"]).name == "ppo.yml" and "n_timesteps" in got["hp_keys"]
    assert str(ROOT) not in got["path"]


def test_installed_wheel_evaluates_a_shipped_model_like_the_clone(installed: Path, tmp_path: Path):
    args = ["-m", "rovtune", "evaluate", "--suite", "test", "--episodes", "8", "--policy",
            "sb3:ppo_fuzzy_tuner", "--no-progress", "--no-plots", "--out"]
    _run([*args, str(tmp_path / "wheel")], installed, tmp_path)
    _run([*args, str(tmp_path / "clone")], None, ROOT)
    rows = (tmp_path / "wheel" / "episodes.csv").read_text()
    assert len(rows.strip().splitlines()) == 1 + 8
    # the same binary results from the installed wheel as from the clone
    assert rows == (tmp_path / "clone" / "episodes.csv").read_text()
    summary = json.loads((tmp_path / "wheel" / "summary.json").read_text())
    assert summary == json.loads((tmp_path / "clone" / "summary.json").read_text())
