"""``--backend ray``: batches as Ray tasks on a local instance (2 CPUs, loopback) give the
same ``episodes.csv`` bytes as the local backend, for a constant and an online policy."""

from __future__ import annotations

import pytest

import rovtune as rt
from rovtune import harness

ray = pytest.importorskip("ray")

EPISODES = 9


@pytest.fixture(scope="module")
def ray_local():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


@pytest.mark.parametrize("spec", ["paper", "schedule"])
def test_ray_equals_local(ray_local, tmp_path, spec):
    suite = rt.Suite.builtin("test").with_overrides({"episodes": EPISODES})
    harness.evaluate(suite, spec, tmp_path / "local", batch_size=4, progress=False, plots=False)
    harness.evaluate(suite, spec, tmp_path / "ray", batch_size=2, backend="ray", progress=False, plots=False)
    a = (tmp_path / "local" / "episodes.csv").read_bytes()
    b = (tmp_path / "ray" / "episodes.csv").read_bytes()
    assert a == b
    assert ray.is_initialized()  # the harness leaves an instance it did not start alone
