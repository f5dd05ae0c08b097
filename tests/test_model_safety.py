"""Model and configuration files are data, never code.

Crafted files whose unpickling or evaluation would create a marker file: a
``vecnormalize.pkl``, an SB3 ``model.zip`` (a cloudpickled entry in its ``data``), a
``policy.pt`` that is not weights-only, and hyperparameter strings. Default loading must not
run them (and says how to opt in); ``trust=True`` does run the pickles (in a tmp dir). The
shipped models load with every pickle entry point disabled.
"""

from __future__ import annotations

import base64
import json
import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest

import rovtune as rt
from rovtune.policies import PolicyError, make_policy

pytest.importorskip("stable_baselines3")


class _Touch:
    """Unpickling this creates ``path`` (a stand-in for any command)."""

    def __init__(self, path: Path):
        self.path = str(path)

    def __reduce__(self):
        return (Path.touch, (Path(self.path),))


@pytest.fixture(scope="module")
def pickled_folder(tmp_path_factory):
    """A genuine SB3 PPO model.zip + config.yaml (no vecnormalize.pkl yet)."""
    import yaml
    from stable_baselines3 import PPO

    from rovtune.sb3 import RovtuneVecEnv

    out = tmp_path_factory.mktemp("pickled")
    env = RovtuneVecEnv("test", 2, threads=1)
    PPO("MlpPolicy", env, n_steps=8, batch_size=8, seed=0, device="cpu",
        policy_kwargs=dict(net_arch=[8])).save(str(out / "model.zip"))
    env.close()
    (out / "config.yaml").write_text(yaml.safe_dump({"algo": "ppo", "normalize": {"norm_obs": True},
                                                     "env": {"action_mode": "residual"}}))
    return out


def _copy(src: Path, dst: Path) -> Path:
    dst.mkdir()
    for f in src.iterdir():
        (dst / f.name).write_bytes(f.read_bytes())
    return dst


def test_malicious_vecnormalize_is_not_unpickled_by_default(pickled_folder, tmp_path):
    from rovtune.model_io import TrustedModelWarning

    folder = _copy(pickled_folder, tmp_path / "m")
    marker = tmp_path / "pwned_vecnormalize"
    (folder / "vecnormalize.pkl").write_bytes(pickle.dumps(_Touch(marker)))
    with pytest.raises(PolicyError, match="--trust-model") as exc:
        make_policy(f"sb3:{folder}")
    assert "\n" not in str(exc.value) and "trust=True" in str(exc.value)
    assert not marker.exists()
    # explicit trust: the pickle runs (and the bogus object is then refused)
    with pytest.warns(TrustedModelWarning), pytest.raises(PolicyError, match="not VecNormalize"):
        make_policy(f"sb3:{folder}", trust=True)
    assert marker.exists()


def test_malicious_model_zip_is_not_unpickled_by_default(pickled_folder, tmp_path):
    from rovtune.model_io import TrustedModelWarning

    folder = _copy(pickled_folder, tmp_path / "m")
    marker = tmp_path / "pwned_zip"
    src = pickled_folder / "model.zip"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(folder / "model.zip", "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "data":
                d = json.loads(data)
                d["evil"] = {":type:": "<class 'object'>",
                             ":serialized:": base64.b64encode(pickle.dumps(_Touch(marker))).decode()}
                data = json.dumps(d).encode()
            zout.writestr(item, data)
    for spec in (f"sb3:{folder}", f"sb3:{folder / 'model.zip'}"):
        with pytest.raises(PolicyError, match="--trust-model"):
            make_policy(spec)
    from rovtune import train

    with pytest.raises(rt.ConfigError, match="--trust-model"):
        train.load_policy(folder)
    assert not marker.exists()
    with pytest.warns(TrustedModelWarning):
        p = make_policy(f"sb3:{folder}", trust=True)
    assert marker.exists() and p.describe()["format"] == "pickle (trusted)"


def test_safe_folder_with_code_in_policy_pt_is_refused(tmp_path):
    from rovtune import model_io, zoo

    folder = _copy(zoo.model_path("ppo_fuzzy_tuner"), tmp_path / "m")
    marker = tmp_path / "pwned_pt"
    import torch

    torch.save({"weights": _Touch(marker)}, str(folder / model_io.POLICY_FILE))
    assert not marker.exists()
    with pytest.raises(PolicyError, match="not a weights-only torch file"):
        make_policy(f"sb3:{folder}")
    assert not marker.exists()
    # a corrupt normalisation file: one line naming the file, not its contents
    folder2 = _copy(zoo.model_path("ppo_fuzzy_tuner"), tmp_path / "m2")
    (folder2 / model_io.NORM_FILE).write_text('{"obs_rms": {"mean": "secret-content"}}')
    with pytest.raises(PolicyError, match="normalization.json") as exc:
        make_policy(f"sb3:{folder2}")
    assert "secret-content" not in str(exc.value)


def test_shipped_models_load_by_name_without_any_unpickling(monkeypatch, tmp_path):
    import cloudpickle

    def refuse(*a, **k):
        raise AssertionError("unpickling attempted")

    for mod, names in ((pickle, ("load", "loads", "Unpickler")), (cloudpickle, ("load", "loads"))):
        for name in names:
            monkeypatch.setattr(mod, name, refuse)
    monkeypatch.chdir(tmp_path)  # names resolve from any working directory
    from rovtune import zoo

    assert {"ppo_fuzzy_tuner", "ppo_extended_tuner"} <= set(zoo.model_names())
    for name in ("ppo_fuzzy_tuner", "ppo_extended_tuner"):
        p = make_policy(f"sb3:{name}")
        assert p.path == zoo.model_path(name) and p.describe()["format"] == "safe"
        eng = rt.Engine(rt.Suite.builtin("test"), 3, threads=1, autoreset="disabled", **p.engine_kwargs())
        obs = eng.reset(np.arange(3, dtype=np.uint64))
        a = p.act(eng, obs)
        eng.close()
        assert a.shape == (3, eng.act_dim) and np.isfinite(a).all()
    assert not list(zoo.MODELS_DIR.rglob("*.pkl")) and not list(zoo.MODELS_DIR.rglob("*.zip"))


@pytest.mark.parametrize("text, key", [
    ("dict(net_arch=th.os.system('touch {m}'))", "policy_kwargs"),  # ran the command before the fix
    ("__import__('os').system('touch {m}')", "policy_kwargs"),
    ("dict(net_arch=[64], activation_fn=__import__('os').system('touch {m}'))", "policy_kwargs"),
    ("dict(activation_fn=os.system)", "policy_kwargs"),
    ("dict(net_arch=[64] * 2)", "policy_kwargs"),
    ("[x for x in ().__class__.__base__.__subclasses__()]", "normalize"),
    ("dict(**{{'a': 1}})", "normalize"),
])
def test_malicious_hyperparameter_strings_are_refused(tmp_path, text, key):
    from rovtune import hyperparams, train

    marker = tmp_path / "pwned_yaml"
    text = text.format(m=marker)
    section = {"policy": "MlpPolicy", key: text, "n_envs": 2}
    f = tmp_path / "hp.yml"
    import yaml

    f.write_text(yaml.safe_dump({hyperparams.ENV_ID: section}))
    loaded, source = train.load_hyperparams("ppo", f)
    assert source == str(f.resolve())
    with pytest.raises(rt.ConfigError, match=f"hyperparams: {key}: .*(not allowed|keyword arguments only|not an accepted name)"):
        train.prepare_hyperparams("ppo", loaded, 4)
    assert not marker.exists()


def test_hyperparameter_grammar_accepts_the_zoo_forms():
    import torch

    from rovtune import hyperparams

    v = hyperparams.parse_expression(
        "dict(log_std_init=-2.0, ortho_init=True, activation_fn=nn.ReLU, "
        "net_arch=dict(pi=[64, 64], vf=[64, 64]), optimizer_class=th.optim.AdamW, x=(1, 'a', None))",
        "policy_kwargs")
    assert v == {"log_std_init": -2.0, "ortho_init": True, "activation_fn": torch.nn.ReLU,
                 "net_arch": {"pi": [64, 64], "vf": [64, 64]}, "optimizer_class": torch.optim.AdamW,
                 "x": (1, "a", None)}
    with pytest.raises(rt.ConfigError, match="policy_kwargs: .*'Hardtanh' is not an accepted name"):
        hyperparams.parse_expression("dict(activation_fn=nn.Hardtanh)", "policy_kwargs")
    hp = hyperparams.parse_section({"learning_rate": "lin_5e-4", "clip_range": 0.2})
    assert hp["learning_rate"](0.5) == 0.5 * 5e-4 and type(hp["learning_rate"]).__name__ == "SimpleLinearSchedule"
    with pytest.raises(rt.ConfigError, match="learning_rate: unknown schedule"):
        hyperparams.parse_section({"learning_rate": "exp_1e-3"})
    for algo in ("ppo", "ppo_extended", "sac", "td3"):  # every shipped file parses
        section, _ = hyperparams.load_hyperparams(algo)
        hyperparams.parse_section(section)


def test_cli_refuses_pickled_models_unless_trusted(pickled_folder, tmp_path, capsys):
    from rovtune.cli import main
    from rovtune.model_io import TrustedModelWarning

    argv = ["evaluate", "--suite", "test", "--episodes", "2", "--policy", f"sb3:{pickled_folder}",
            "--threads", "1", "--no-plots", "--no-progress"]
    assert main(argv + ["--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--trust-model" in err and "Traceback" not in err
    import warnings

    with warnings.catch_warnings():  # the CLI prints the warning as a line; plain callers get a warning
        warnings.simplefilter("always", TrustedModelWarning)
        assert main(argv + ["--out", str(tmp_path / "b"), "--trust-model"]) == 0
    assert "loading pickled model" in capsys.readouterr().err
    assert (tmp_path / "b" / "episodes.csv").is_file()


def test_train_resume_from_pickled_zip_needs_trust(pickled_folder, tmp_path):
    from rovtune import train

    marker = tmp_path / "pwned_resume"
    folder = _copy(pickled_folder, tmp_path / "m")
    (folder / "vecnormalize.pkl").write_bytes(pickle.dumps(_Touch(marker)))
    args = train.build_parser().parse_args(
        ["--algo", "ppo", "--timesteps", "8", "--num-envs", "2", "--out", str(tmp_path / "run"),
         "--resume", str(folder / "model.zip"), "--no-progress", "--no-tensorboard", "--threads", "1",
         "--checkpoint-every", "0", "--eval-episodes", "0"])
    with pytest.raises(rt.ConfigError, match="resume: .*--trust-model"):
        train.run(args)
    assert not marker.exists()


def test_inconsistent_safe_folders_are_one_line_errors(tmp_path):
    from rovtune import model_io, zoo

    src = zoo.model_path("ppo_fuzzy_tuner")
    cases = {
        "activation": lambda m: m["policy_kwargs"].update(activation_fn="os.system"),
        "policy_class": lambda m: m.update(policy_class="builtins.eval"),
        "net_arch": lambda m: m["policy_kwargs"].update(net_arch={"pi": [32], "vf": [64, 64]}),
        "format": lambda m: m.update(format="something else"),
    }
    for i, (what, change) in enumerate(cases.items()):
        folder = _copy(src, tmp_path / f"m{i}")
        meta = json.loads((folder / model_io.MODEL_FILE).read_text())
        change(meta)
        (folder / model_io.MODEL_FILE).write_text(json.dumps(meta))
        with pytest.raises(PolicyError) as exc:
            make_policy(f"sb3:{folder}")
        msg = str(exc.value)
        assert "\n" not in msg and ("model.json" in msg or "policy.pt" in msg), (what, msg)
    folder = _copy(src, tmp_path / "short_norm")
    norm = json.loads((folder / model_io.NORM_FILE).read_text())
    norm["obs_rms"]["mean"] = norm["obs_rms"]["mean"][:5]
    norm["obs_rms"]["var"] = norm["obs_rms"]["var"][:5]
    (folder / model_io.NORM_FILE).write_text(json.dumps(norm))
    with pytest.raises(PolicyError, match="normalization.json: statistics for 5 observations"):
        make_policy(f"sb3:{folder}")
