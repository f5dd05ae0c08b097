"""Suite file schema: defaults for every field, unknown fields reported at
once, docs/suites.md generated from the Rust table, and the ``rovtune suite`` command."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

import rovtune as rt
from rovtune import cli

ROOT = Path(__file__).resolve().parents[1]
BEGIN = "<!-- BEGIN GENERATED: rovtune suite schema -->\n"
END = "<!-- END GENERATED -->"
TWO_LINES = '[path]\nkinds = ["circle", "line"]\n'


def _leaf_paths(d: dict) -> set[str]:
    """Dotted field paths of a suite dict (``vehicle`` is one field even when a table)."""
    return {f"{k}.{kk}" for k, v in d.items() if isinstance(v, dict) and k != "vehicle" for kk in v} | {
        k for k, v in d.items() if not isinstance(v, dict) or k == "vehicle"}


def test_docs_table_is_the_generated_one():
    text = (ROOT / "docs" / "suites.md").read_text()
    assert BEGIN in text and END in text
    block = text.split(BEGIN, 1)[1].split(END, 1)[0]
    assert block == rt.Suite.schema_markdown(), "docs/suites.md is stale: regenerate it with `rovtune suite schema`"


def test_every_field_of_a_resolved_suite_has_a_row():
    documented = {f["path"] for f in rt.Suite.schema()}
    for name in ("paper", "train", "test", "stress"):
        assert _leaf_paths(rt.Suite.builtin(name).to_dict()) == documented, name
    assert _leaf_paths(tomllib.loads(rt.Suite.from_toml("").resolved_toml())) == documented
    for f in rt.Suite.schema():
        assert f["unit"] and f["range"] and f["meaning"], f
        assert f["path"] in rt.Suite.schema_markdown()


def test_two_line_suite_loads_with_defaults():
    s = rt.Suite.from_toml(TWO_LINES)
    d = s.to_dict()
    assert d["path"]["kinds"] == ["circle", "line"]
    assert (s.name, s.episodes, s.base_seed, s.vehicle.name) == ("custom", 100, 0, "remus100")
    train = rt.Suite.builtin("train").to_dict()
    for sec in ("speed", "current", "start", "disturbance"):
        assert d[sec] == train[sec], sec
    # the completed suite round-trips through both serialisations
    assert rt.Suite.from_toml(s.resolved_toml()).resolved_toml() == s.resolved_toml()
    assert rt.Suite.from_toml(s.to_toml()).to_toml() == s.to_toml()
    for name in ("paper", "train", "test", "stress"):  # complete files are unchanged
        b = rt.Suite.builtin(name)
        assert rt.Suite.from_toml(b.to_toml()).resolved_toml() == b.resolved_toml()


def test_unknown_fields_are_reported_in_one_error():
    text = 'nme = "x"\n[paths]\nkinds = ["line"]\n[speed]\nucmd = 1.0\n'
    with pytest.raises(rt.ConfigError) as exc:
        rt.Suite.from_toml(text, "my.toml")
    msg = str(exc.value)
    for field in ("nme", "paths", "speed.ucmd"):
        assert field in msg, msg
    assert "my.toml" in msg and "speed.u_cmd" in msg  # the known fields are listed


@pytest.mark.parametrize("text, field", [
    ("[speed]\nu_cmd = [2.0, 1.0]\n", "speed.u_cmd"),
    ("corridor = nan\n", "corridor"),
    ('[path]\nkinds = ["zigzag"]\n', "path.kinds"),
    ("episodes = 0\n", "episodes"),
])
def test_invalid_values_still_name_the_field(text, field):
    with pytest.raises(rt.ConfigError, match=field.replace(".", r"\.")):
        rt.Suite.from_toml(text)


def test_template_loads_as_the_defaults():
    t = rt.Suite.template()
    assert t.count("\n# ") >= len(rt.Suite.schema()) - 1  # one comment per field
    assert rt.Suite.from_toml(t).resolved_toml() == rt.Suite.from_toml("").resolved_toml()
    assert tomllib.loads(t) == rt.Suite.from_toml("").to_dict()


def test_cli_init_writes_a_loadable_template(tmp_path, capsys):
    out = tmp_path / "my.toml"
    assert cli.main(["suite", "init", "--out", str(out)]) == 0
    assert out.read_text() == rt.Suite.template()
    assert cli.main(["suite", "check", str(out)]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.startswith("ok: ") and "100 episodes" in line and "remus100" in line, line
    assert cli.main(["suite", "init", "--out", str(out)]) == 2  # no overwrite
    assert "exists" in capsys.readouterr().err


def test_cli_check_and_show(tmp_path, capsys):
    p = tmp_path / "two.toml"
    p.write_text(TWO_LINES)
    assert cli.main(["suite", "check", str(p)]) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith("ok: ") and "circle, line" in line, line
    assert cli.main(["suite", "show", str(p)]) == 0
    assert capsys.readouterr().out == rt.Suite.load(str(p)).resolved_toml()
    assert cli.main(["suite", "show", "train"]) == 0
    assert capsys.readouterr().out == rt.Suite.builtin("train").resolved_toml()
    bad = tmp_path / "bad.toml"
    bad.write_text('episodes = 0\n[speed]\nucmd = 1\nk_uu = 2\n')
    assert cli.main(["suite", "check", str(bad)]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "speed.k_uu" in err[0] and "speed.ucmd" in err[0], err
    assert cli.main(["suite", "show", str(tmp_path / "missing.toml")]) == 2
    assert cli.main(["suite", "schema"]) == 0
    assert capsys.readouterr().out == rt.Suite.schema_markdown()
