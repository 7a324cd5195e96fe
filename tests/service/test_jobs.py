"""Units of the job machinery: status snapshots, the chunk slots, batched chunk writes, the worker tasks."""

from __future__ import annotations

import asyncio
import functools
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from service.db import make_engine, make_sessionmaker, migrate
from service.jobs import store
from service.jobs.manager import _Slots
from service.jobs.reads import StudyReads
from service.jobs.tasks import decode_batch, sample_chunk, summarise_chunk_file, summarise_chunks, write_chunk_file
from squeal_model import StudyPoint, make_params, run_study, sample_range

from .conftest import SMALL

pytestmark = pytest.mark.service

SPEC = store.StudySpec(
    preset="paper",
    params=SMALL,
    grid={"mu": [0.3], "sigma_mpa": [100.0], "patch_mm": [3.0]},
    samples=2048,
    seed=3,
    tolerance=1e-6,
    chunk_samples=1024,
)


@pytest.fixture
def sessions(tmp_path: Path) -> Iterator[store.Sessions]:
    engine = make_engine(f"sqlite:///{tmp_path / 'jobs.db'}")
    migrate(engine)
    yield make_sessionmaker(engine)
    engine.dispose()


def new_study(sessions: store.Sessions) -> str:
    key, _ = store.create_key(sessions, "k")
    study, _ = store.create_study(sessions, key.id, SPEC, request_hash="h", idempotency_key=None, max_active=10)
    return study.id


async def test_snapshots_follow_the_writes_reported_to_them(sessions: store.Sessions) -> None:
    sid = new_study(sessions)
    reads = StudyReads(sessions, max_age_s=60.0)
    try:
        first = await reads.get(sid)
        assert first is not None and first.status == "queued" and first.done_samples == 0
        assert await reads.get("no-such-study") is None
        # A write nobody reports is not seen while the snapshot is young ...
        assert store.start_study(sessions, sid)
        assert (await reads.get(sid)) is first
        # ... a reported one is seen at once, refreshed on the writer's thread or read again.
        await asyncio.to_thread(reads.refresh, sid)
        running = await reads.get(sid)
        assert running is not None and running.status == "running"
        chunk = store.ChunkData(sid, 0, 0, 1024, b"x")
        assert store.save_chunks(sessions, [chunk]) == {sid}
        reads.invalidate(sid)
        after = await reads.get(sid)
        assert after is not None and after.done_samples == 1024
    finally:
        reads.close()


async def test_old_snapshots_are_read_again(sessions: store.Sessions) -> None:
    sid = new_study(sessions)
    reads = StudyReads(sessions, max_age_s=0.0)
    try:
        assert (await reads.get(sid)).status == "queued"  # type: ignore[union-attr]
        store.start_study(sessions, sid)  # written by "another process": not reported
        assert (await reads.get(sid)).status == "running"  # type: ignore[union-attr]
    finally:
        reads.close()


async def test_a_read_overtaken_by_a_write_is_not_kept_and_waiting_requests_share_one_read(
    sessions: store.Sessions, monkeypatch: pytest.MonkeyPatch
) -> None:
    sid = new_study(sessions)
    reads = StudyReads(sessions, max_age_s=60.0)
    real_read = store.read_study
    stalls = {1: (threading.Event(), threading.Event()), 3: (threading.Event(), threading.Event())}
    calls = 0

    def slow_read(s: store.Sessions, study_id: str) -> store.StudyRecord | None:
        nonlocal calls
        calls += 1
        record = real_read(s, study_id)
        if calls in stalls:  # this read has its row, then stalls
            began, release = stalls[calls]
            began.set()
            release.wait(10)
        return record

    monkeypatch.setattr(store, "read_study", slow_read)
    try:
        # 1. A write commits and is reported while a read that saw the row before it stalls.
        first = asyncio.ensure_future(reads.get(sid))
        assert await asyncio.to_thread(stalls[1][0].wait, 10)
        store.start_study(sessions, sid)
        reads.invalidate(sid)
        stalls[1][1].set()
        assert (await first).status == "queued"  # type: ignore[union-attr]  (asked before the write)
        assert (await reads.get(sid)).status == "running"  # type: ignore[union-attr]  (the old row was not kept)
        assert calls == 2
        # 2. The requests that arrive while a read runs share the next one.
        reads.invalidate(sid)
        blocked = asyncio.ensure_future(reads.get(sid))
        assert await asyncio.to_thread(stalls[3][0].wait, 10)
        later = [asyncio.ensure_future(reads.get(sid)) for _ in range(20)]
        await asyncio.sleep(0.05)
        stalls[3][1].set()
        await blocked
        answers = await asyncio.gather(*later)
        assert all(a is answers[0] for a in answers) and calls == 4
    finally:
        for _, release in stalls.values():
            release.set()
        reads.close()


async def test_stored_chunks_update_the_snapshot_without_a_read(
    sessions: store.Sessions, monkeypatch: pytest.MonkeyPatch
) -> None:
    sid = new_study(sessions)
    store.start_study(sessions, sid)
    reads = StudyReads(sessions, max_age_s=60.0)
    real_read = store.read_study
    calls = 0

    def counted_read(s: store.Sessions, study_id: str) -> store.StudyRecord | None:
        nonlocal calls
        calls += 1
        return real_read(s, study_id)

    monkeypatch.setattr(store, "read_study", counted_read)
    try:
        assert (await reads.get(sid)).done_samples == 0  # type: ignore[union-attr]
        assert calls == 1
        # two chunks of point 0 in one transaction, then one more: the snapshot is the row as committed
        for chunks in (
            [store.ChunkData(sid, 0, 0, 1024, b"a"), store.ChunkData(sid, 0, 1024, 2048, b"b")],
            [store.ChunkData(sid, 1, 0, 1024, b"c")],
        ):
            added = {sid: [(c.point_index, c.stop - c.start) for c in chunks]}
            save = functools.partial(store.save_chunks, sessions, chunks)
            assert await asyncio.to_thread(reads.save_chunks, save, added) == {sid}
        snapshot = await reads.get(sid)
        assert calls == 1  # no read after the commit
        assert snapshot == real_read(sessions, sid)
        assert snapshot is not None and snapshot.done_samples == 3072 and snapshot.partial == ((0, 2048), (1, 1024))
    finally:
        reads.close()


async def test_an_aging_snapshot_is_read_again_at_a_chunk_commit(
    sessions: store.Sessions, monkeypatch: pytest.MonkeyPatch
) -> None:
    sid = new_study(sessions)
    store.start_study(sessions, sid)
    reads = StudyReads(sessions, max_age_s=0.0)  # every snapshot is past half its age at once
    real_read = store.read_study
    calls = 0

    def counted_read(s: store.Sessions, study_id: str) -> store.StudyRecord | None:
        nonlocal calls
        calls += 1
        return real_read(s, study_id)

    monkeypatch.setattr(store, "read_study", counted_read)
    try:
        await reads.get(sid)
        chunk = store.ChunkData(sid, 0, 0, 1024, b"a")
        save = functools.partial(store.save_chunks, sessions, [chunk])
        assert await asyncio.to_thread(reads.save_chunks, save, {sid: [(0, 1024)]}) == {sid}
        assert calls == 2  # read on the database thread after the commit, not on the next poll's
    finally:
        reads.close()


async def test_chunk_snapshots_fall_back_to_a_read_when_the_study_was_written_meanwhile(
    sessions: store.Sessions,
) -> None:
    sid = new_study(sessions)
    store.start_study(sessions, sid)
    reads = StudyReads(sessions, max_age_s=60.0)
    try:
        assert (await reads.get(sid)).status == "running"  # type: ignore[union-attr]
        chunk = store.ChunkData(sid, 0, 0, 1024, b"a")

        def save_while_cancelled() -> set[str]:
            stored = store.save_chunks(sessions, [chunk])
            # another write of the study, reported while the chunk's transaction was under way
            key_id = store.read_study(sessions, sid).key_id  # type: ignore[union-attr]
            store.cancel_study(sessions, sid, key_id)
            reads.invalidate(sid)
            return stored

        await asyncio.to_thread(reads.save_chunks, save_while_cancelled, {sid: [(0, 1024)]})
        snapshot = await reads.get(sid)
        assert snapshot == store.read_study(sessions, sid)
        assert snapshot is not None and snapshot.status == "cancelled" and snapshot.done_samples == 1024
        # chunks of a study that is not running are not stored, and its snapshot stays the row
        late = store.ChunkData(sid, 0, 1024, 2048, b"b")
        stored = await asyncio.to_thread(
            reads.save_chunks, lambda: store.save_chunks(sessions, [late]), {sid: [(0, 1024)]}
        )
        assert stored == set()
        assert await reads.get(sid) == store.read_study(sessions, sid)
    finally:
        reads.close()


async def test_slots_follow_a_changing_limit_and_survive_cancelled_waiters() -> None:
    limit = 2
    slots = _Slots(lambda: limit)
    await slots.acquire()
    await slots.acquire()
    third = asyncio.ensure_future(slots.acquire())
    cancelled = asyncio.ensure_future(slots.acquire())
    await asyncio.sleep(0)
    assert not third.done() and slots.used == 2
    cancelled.cancel()
    await asyncio.sleep(0)
    limit = 4  # more workers joined
    slots.release()
    await asyncio.wait_for(third, 1)
    await asyncio.wait_for(slots.acquire(), 1)  # room at once under the new limit
    assert slots.used == 3
    limit = 1  # workers left: nothing new until enough slots are free
    fourth = asyncio.ensure_future(slots.acquire())
    for _ in range(2):
        slots.release()
    await asyncio.sleep(0)
    assert not fourth.done() and slots.used == 1
    slots.release()
    await asyncio.wait_for(fourth, 1)
    assert slots.used == 1


def test_chunk_writes_of_a_stopped_study_are_dropped(sessions: store.Sessions) -> None:
    running, queued = new_study(sessions), new_study(sessions)
    store.start_study(sessions, running)
    chunks = [store.ChunkData(running, 0, 0, 1024, b"a"), store.ChunkData(queued, 0, 0, 1024, b"b")]
    chunks.append(store.ChunkData(running, 0, 1024, 2048, b"c"))
    assert store.save_chunks(sessions, chunks) == {running}
    assert [(c.start, c.data) for c in store.load_chunks(sessions, running, 0)] == [(0, b"a"), (1024, b"c")]
    assert store.load_chunks(sessions, queued, 0) == []
    assert store.read_study(sessions, running).done_samples == 2048  # type: ignore[union-attr]


def test_worker_tasks_are_bitwise_the_library(tmp_path: Path) -> None:
    params = make_params("paper", SMALL)
    point = StudyPoint(mu=0.3, sigma_pa=300e6, patch_m=2e-3, n_samples=2500, seed=5)
    encoded = [
        (a, min(a + 1024, 2500), sample_chunk(params, point, a, min(a + 1024, 2500), tolerance=1e-6))
        for a in (0, 1024, 2048)
    ]
    direct = sample_range(params, point, 0, 1024)
    decoded = decode_batch(0, 1024, encoded[0][2])
    for name in ("unstable", "frequency_hz", "growth_rate_per_s"):
        np.testing.assert_array_equal(getattr(decoded, name), getattr(direct, name), strict=True)
    assert summarise_chunks(encoded[::-1]) == run_study(params, point).to_dict()
    layout = write_chunk_file(str(tmp_path / "point.chunks"), encoded)
    assert layout == [(a, b, len(d)) for a, b, d in encoded]
    assert summarise_chunk_file(str(tmp_path / "point.chunks"), layout) == run_study(params, point).to_dict()


def test_a_points_chunks_stream_from_the_database_into_the_file_the_worker_reads(
    sessions: store.Sessions, tmp_path: Path
) -> None:
    sid = new_study(sessions)
    store.start_study(sessions, sid)
    params = make_params("paper", SMALL)
    point = StudyPoint(mu=0.3, sigma_pa=100e6, patch_m=3e-3, n_samples=2048, seed=3)
    chunks = [
        store.ChunkData(sid, 0, a, a + 1024, sample_chunk(params, point, a, a + 1024, tolerance=1e-6))
        for a in (1024, 0)
    ]
    for c in chunks:  # stored out of order, as workers finish them
        assert store.save_chunks(sessions, [c]) == {sid}
    streamed = tmp_path / "streamed.chunks"
    layout = store.write_point_file(sessions, sid, 0, str(streamed))
    loaded = [(c.start, c.stop, c.data) for c in store.load_chunks(sessions, sid, 0)]
    assert layout == write_chunk_file(str(tmp_path / "loaded.chunks"), loaded)
    assert streamed.read_bytes() == (tmp_path / "loaded.chunks").read_bytes()
    assert summarise_chunk_file(str(streamed), layout) == run_study(params, point).to_dict()
    assert store.write_point_file(sessions, sid, 1, str(tmp_path / "none.chunks")) == []


async def test_database_calls_wait_for_the_database_then_give_up(sessions: store.Sessions) -> None:
    from sqlalchemy.exc import OperationalError

    from service.jobs.manager import JobManager
    from service.jobs.runners import InlineRunner

    runner = InlineRunner()
    manager = JobManager(sessions, runner, db_retry_s=1.2)
    failures = {"left": 2}

    def flaky() -> str:
        if failures["left"]:
            failures["left"] -= 1
            raise OperationalError("SELECT 1", {}, Exception("connection refused"))
        return "answered"

    def away() -> str:
        raise OperationalError("SELECT 1", {}, Exception("connection refused"))

    try:
        assert await manager._db(flaky) == "answered"  # tried again after 0.5 s and 1 s
        assert failures["left"] == 0
        loop = asyncio.get_running_loop()
        start = loop.time()
        with pytest.raises(OperationalError):
            await manager._db(away)
        assert 1.2 <= loop.time() - start < 10
    finally:
        await manager.stop()
        runner.close()


async def test_a_chunk_cancelled_by_the_executor_fails_its_study_instead_of_stalling_it() -> None:
    import concurrent.futures

    from service.jobs.manager import _outcome

    fut: concurrent.futures.Future[int] = concurrent.futures.Future()
    waiter = asyncio.ensure_future(_outcome(fut))
    await asyncio.sleep(0)
    fut.cancel()  # by the executor: the awaiting task was not cancelled
    with pytest.raises(RuntimeError, match="cancelled a task"):
        await waiter

    pending: concurrent.futures.Future[int] = concurrent.futures.Future()
    ours = asyncio.ensure_future(_outcome(pending))
    await asyncio.sleep(0)
    ours.cancel()  # by us (the study is being stopped): stays a cancellation
    with pytest.raises(asyncio.CancelledError):
        await ours
