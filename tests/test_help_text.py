"""``--help`` is plain text: the docstrings it is built from use reStructuredText markup."""

from __future__ import annotations

import re

import pytest

from rovtune import cli

MARKUP = re.compile(r"``|`|:[a-z]+:`|\*\*|::$", re.MULTILINE)


def test_plain_text_removes_the_markup_the_docstrings_use():
    src = ("Run ``rovtune x`` (see :meth:`Engine.step`, :class:`~a.B`, `y`).\n"
           "* **Budget** = n::\n  * nested")
    assert cli.plain_text(src) == "Run rovtune x (see Engine.step, a.B, y).\n- Budget = n:\n  - nested"


@pytest.mark.parametrize("command", sorted(cli.COMMANDS))
def test_every_command_help_is_plain_text(command, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main([command, "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert text.strip()
    assert not MARKUP.search(text), MARKUP.search(text).group(0)


def test_top_level_help_is_plain_text(capsys):
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    assert not MARKUP.search(capsys.readouterr().out)


def test_every_metric_has_a_unit_and_compare_labels_carry_it():
    import rovtune
    from rovtune import compare

    assert set(rovtune.METRIC_UNITS) == set(rovtune.METRIC_NAMES)
    assert compare._with_unit("iae_cross_track") == "iae_cross_track (m s)"
    assert compare._with_unit("success") == "success"
