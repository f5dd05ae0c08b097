"""Large suites stream: ``evaluate`` of a suite with ``episodes = 1e9`` starts at once and
runs in memory independent of the episode count until stopped (Ctrl-C leaves a part file
that resumes), the part file becomes ``episodes.csv`` by a rename, and the bytes are those
of every episode run in one batch for any batch size."""

from __future__ import annotations

import hashlib
import tracemalloc

import pytest

import rovtune as rt
from rovtune import harness

BATCH = 4
STOP_AFTER = 3  # batches run before the injected Ctrl-C
_RUN_BATCH = harness.run_batch


def _suite(episodes: int):
    return rt.Suite.builtin("test").with_overrides({"episodes": episodes})


def _interrupt_after(monkeypatch, k: int) -> list[list[int]]:
    """Make the harness's batch runner raise KeyboardInterrupt (as Ctrl-C would) when
    asked for batch ``k + 1``; returns the list of batches it ran."""
    real = _RUN_BATCH
    ran: list[list[int]] = []

    def run_batch(suite, policy, episodes, threads=None):
        if len(ran) >= k:
            raise KeyboardInterrupt
        ran.append(list(episodes))
        return real(suite, policy, episodes, threads)

    monkeypatch.setattr(harness, "run_batch", run_batch)
    return ran


def _stopped_run(monkeypatch, out, episodes: int, msgs: list[str]) -> int:
    """Peak traced Python memory (bytes) of an evaluate run stopped after STOP_AFTER batches."""
    _interrupt_after(monkeypatch, STOP_AFTER)
    tracemalloc.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            harness.evaluate(_suite(episodes), "paper", out, batch_size=BATCH, threads=1, progress=False,
                             plots=False, log=msgs.append)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return peak


def test_billion_episode_suite_starts_at_once_in_constant_memory(monkeypatch, tmp_path):
    msgs: list[str] = []
    _stopped_run(monkeypatch, tmp_path / "warm", 10**3, [])  # first-use imports and caches
    peak6 = _stopped_run(monkeypatch, tmp_path / "e6", 10**6, [])
    assert peak6 < 50 * 2**20  # (a list of the pending episodes alone: 61 MiB)
    peak9 = _stopped_run(monkeypatch, tmp_path / "e9", 10**9, msgs)
    print(f"peak traced memory: 1e6 episodes {peak6 / 2**20:.2f} MiB, 1e9 episodes {peak9 / 2**20:.2f} MiB")
    assert peak9 < 50 * 2**20
    assert peak9 < 1.5 * peak6 + 2**20  # independent of the episode count
    part = tmp_path / "e9" / "episodes.part.csv"
    lines = part.read_text().splitlines()
    assert lines[0] == ",".join(harness.columns())
    assert [int(x.split(",", 1)[0]) for x in lines[1:]] == list(range(STOP_AFTER * BATCH))
    assert not (tmp_path / "e9" / "episodes.csv").exists()
    assert any(f"{STOP_AFTER * BATCH} of {10**9} episodes are saved" in m for m in msgs)


def test_stopped_part_file_resumes_byte_identically(monkeypatch, tmp_path):
    n = 23
    ref = tmp_path / "ref"
    harness.evaluate(_suite(n), "paper", ref, batch_size=n, progress=False, plots=False)
    out = tmp_path / "run"
    _stopped_run(monkeypatch, out, n, [])
    monkeypatch.undo()
    msgs: list[str] = []
    s = harness.evaluate(_suite(n), "paper", out, batch_size=5, resume=True, progress=False, plots=False,
                         log=msgs.append)
    assert s["episodes_run"] == n - STOP_AFTER * BATCH
    assert any(f"{STOP_AFTER * BATCH} of {n} episodes already done" in m for m in msgs)
    assert (out / "episodes.csv").read_bytes() == (ref / "episodes.csv").read_bytes()
    assert not (out / "episodes.part.csv").exists()
    assert (out / "summary.json").read_bytes() == (ref / "summary.json").read_bytes()


def test_resume_with_a_gap_fills_it_in_order(tmp_path):
    """Rows kept around a hole (a damaged middle line): the missing episode is run and the
    final file is sorted."""
    n = 12
    ref = tmp_path / "ref"
    harness.evaluate(_suite(n), "paper", ref, batch_size=n, progress=False, plots=False)
    data = (ref / "episodes.csv").read_text().splitlines(keepends=True)
    out = tmp_path / "run"
    harness.evaluate(_suite(n), "paper", out, batch_size=n, progress=False, plots=False)
    (out / "episodes.csv").unlink()
    garbled = data[5].replace(",", ";", 3)
    (out / "episodes.part.csv").write_text("".join(data[:5]) + garbled + "".join(data[6:9]))
    s = harness.evaluate(_suite(n), "paper", out, batch_size=2, resume=True, progress=False, plots=False)
    assert s["episodes_run"] == n - 7
    assert (out / "episodes.csv").read_bytes() == (ref / "episodes.csv").read_bytes()


@pytest.mark.parametrize("batch", [7, 128])
def test_streamed_file_equals_one_batch_assembly(tmp_path, batch):
    """300 ``test`` episodes: the streamed and renamed episodes.csv has the bytes of the
    header plus every episode's row from one batch, assembled in memory at test time."""
    suite = _suite(300)
    policy = rt.policies.make_policy("paper")
    expected = "".join([",".join(harness.columns()) + "\n",
                        *harness.run_batch(suite, policy, range(suite.episodes), threads=1)]).encode()
    out = tmp_path / "o"
    harness.evaluate(suite, "paper", out, batch_size=batch, progress=False, plots=False)
    got = (out / "episodes.csv").read_bytes()
    assert hashlib.sha256(got).hexdigest() == hashlib.sha256(expected).hexdigest()


def test_lazy_batches_match_the_planned_ones():
    r = harness._Ranges.of_sorted([0, 1, 2, 5, 6, 9])
    pending = [i for i in range(13) if i not in {0, 1, 2, 5, 6, 9}]
    for b in (1, 2, 3, 5, 100):
        assert list(harness.iter_batches(r.pending(13), b)) == harness.plan_batches(pending, b)
    first = next(iter(harness.iter_batches(harness._Ranges().pending(10**18), 3)))
    assert first == [0, 1, 2]


class _FakeRay:
    """Just enough of ``ray`` for :func:`harness._run_ray`: tasks run when waited for, the
    newest first (so results arrive out of order); records the most tasks in flight."""

    class exceptions:  # noqa: N801  (mirrors ray.exceptions)
        class RayError(Exception):
            pass

    def __init__(self, cpus: int):
        self.cpus = cpus
        self.inflight: list = []
        self.max_inflight = 0
        self.results: dict = {}

    def is_initialized(self):
        return True

    def cluster_resources(self):
        return {"CPU": float(self.cpus)}

    def put(self, obj):
        return obj

    def remote(self, num_cpus=1):
        fake = self

        def wrap(fn):
            class Task:
                @staticmethod
                def remote(*args):
                    ref = object()
                    fake.inflight.append((ref, fn, args))
                    fake.max_inflight = max(fake.max_inflight, len(fake.inflight))
                    return ref
            return Task

        return wrap

    def wait(self, refs, num_returns=1):
        ref, fn, args = next(t for t in reversed(self.inflight) if t[0] in refs)
        self.inflight = [t for t in self.inflight if t[0] is not ref]
        self.results[id(ref)] = fn(*args)
        return [ref], [r for r in refs if r is not ref]

    def get(self, ref):
        return self.results.pop(id(ref))


def test_ray_window_is_bounded_and_rows_are_written_in_order(monkeypatch, tmp_path):
    n = 40
    ref = tmp_path / "ref"
    harness.evaluate(_suite(n), "paper", ref, batch_size=n, progress=False, plots=False)
    fake = _FakeRay(cpus=2)
    monkeypatch.setitem(__import__("sys").modules, "ray", fake)
    monkeypatch.setattr(harness, "check_backend", lambda backend, address: None)

    def no_sort(*a, **k):
        raise AssertionError("rows were not written in order: the final file was sorted in memory")

    monkeypatch.setattr(harness, "_parse_rows", no_sort)
    out = tmp_path / "ray"
    harness.evaluate(_suite(n), "paper", out, batch_size=3, backend="ray", progress=False, plots=False)
    assert fake.max_inflight == harness.RAY_WINDOW_PER_CPU * 2
    assert (out / "episodes.csv").read_bytes() == (ref / "episodes.csv").read_bytes()


def test_resume_reads_the_part_file_streaming(monkeypatch, tmp_path):
    """Resuming a part file of thousands of rows (of a 1e9-episode run) takes memory far
    below the file's size: the rows are scanned, only ranges are kept."""
    out = tmp_path / "o"
    _interrupt_after(monkeypatch, 16)
    with pytest.raises(KeyboardInterrupt):
        harness.evaluate(_suite(10**9), "paper", out, batch_size=256, threads=1, progress=False, plots=False,
                         log=lambda m: None)
    part = out / "episodes.part.csv"
    size = part.stat().st_size
    _interrupt_after(monkeypatch, 0)
    msgs: list[str] = []
    tracemalloc.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            harness.evaluate(_suite(10**9), "paper", out, batch_size=256, threads=1, resume=True, progress=False,
                             plots=False, log=msgs.append)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    print(f"part file {size / 2**20:.2f} MiB, resume peak traced memory {peak / 2**20:.2f} MiB")
    assert any(f"resume: {16 * 256} of {10**9} episodes already done" in m for m in msgs)
    assert peak < size / 4
