"""Shared test set-up: stable-baselines3's default logger writes to ``$SB3_LOGDIR`` (an
empty ``SB3-<date>`` folder in the system's temporary directory when it is unset) at every
``learn()`` without a logger of its own; the tests that call ``learn()`` directly point it
into pytest's own temporary directory, which pytest prunes, instead of leaving folders in
``/tmp``. (The product does not need this: ``rovtune.sb3.console_logger``.)"""
import pytest


@pytest.fixture(autouse=True, scope="session")
def _sb3_logs_in_pytest_tmp(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SB3_LOGDIR", str(tmp_path_factory.mktemp("sb3-logs")))
        yield
