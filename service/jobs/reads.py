"""Study snapshots for the status, events and result routes, without a database trip per request.

Many clients poll the same study at once, and every database read from the event loop
costs a hand-over to a thread and back, which under load is slower than the rest of
the request. :class:`StudyReads` therefore keeps the latest snapshot of each study:

- every write of this process refreshes or drops the study's snapshot as soon as it
  has committed (the job manager refreshes it on its database thread; routes that
  write drop it before they answer), so a client always sees what was committed
  before it asked, including its own cancellation;
- a transaction that stores chunks changes only a running study's sample counts, so the snapshot
  taken before it plus those chunks is the committed row (:meth:`StudyReads.save_chunks`): no read
  after each chunk, unless something else wrote the study meanwhile;
- a missing snapshot is read once for all the requests that arrive before that read
  begins (they share it), on a thread of its own;
- a snapshot older than ``max_age_s`` is read again, which bounds how stale an answer
  can be when another process writes the row;
- every read or refresh notes the study's generation (bumped by every write) when it
  begins and stores its snapshot only if no write happened meanwhile, so an older
  snapshot never replaces a newer one.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import dataclasses
import threading
import time
from collections.abc import Callable

from . import store

__all__ = ["StudyReads"]


class StudyReads:
    """Snapshots of study rows, kept fresh by this process's writes.

    Parameters
    ----------
    sessions
        Session factory of the service database.
    max_age_s
        Snapshots older than this are read again.
    max_entries
        Snapshots kept at most (all are dropped when there would be more).
    """

    def __init__(self, sessions: store.Sessions, *, max_age_s: float = 1.0, max_entries: int = 10_000) -> None:
        self._sessions = sessions
        self._max_age = max_age_s
        self._max_entries = max_entries
        self._pool = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="squeal-read")
        self._lock = threading.Lock()
        self._snapshots: dict[str, tuple[float, store.StudyRecord | None]] = {}
        # Generation of each study: the value of a process-wide write counter at its last write
        # (``_floor`` for studies not written since the tables were last emptied).
        self._generations: dict[str, int] = {}
        self._counter = 0
        self._floor = 0
        # The read of each study that has not begun yet; it leaves this dict when its query begins.
        self._next: dict[str, asyncio.Future[store.StudyRecord | None]] = {}
        # The rendering of each study's latest snapshot (see :meth:`rendered`).
        self._rendered: dict[str, tuple[store.StudyRecord, str]] = {}

    async def get(self, study_id: str) -> store.StudyRecord | None:
        """The study ``study_id`` (any owner) as committed before this call began, or ``None``."""
        with self._lock:
            cached = self._snapshots.get(study_id)
            if cached is not None and time.monotonic() - cached[0] <= self._max_age:
                return cached[1]
            future = self._next.get(study_id)
            if future is None:
                future = self._schedule(study_id)
        # Shielded: a client that goes away must not cancel the read that others wait for.
        return await asyncio.shield(future)

    def rendered(self, record: store.StudyRecord, render: Callable[[store.StudyRecord], str]) -> str:
        """``render(record)``, computed once per snapshot (on the event loop: keep ``render`` quick).

        Snapshots are immutable and shared by all the requests that read them, so their rendering
        is too; a new snapshot of the study replaces the old rendering.
        """
        cached = self._rendered.get(record.id)
        if cached is not None and cached[0] is record:
            return cached[1]
        text = render(record)
        if len(self._rendered) >= self._max_entries:
            self._rendered.clear()
        self._rendered[record.id] = (record, text)
        return text

    def invalidate(self, study_id: str) -> None:
        """Drop the snapshot of ``study_id``: call it after committing a write of that study."""
        with self._lock:
            self._bump(study_id)

    def refresh(self, study_id: str) -> None:
        """Read ``study_id`` again and keep the snapshot (blocking: call it from a worker thread after a write)."""
        with self._lock:
            generation = self._bump(study_id)
        record = store.read_study(self._sessions, study_id)
        self._store(study_id, generation, record)

    def save_chunks(self, save: Callable[[], set[str]], added: dict[str, list[tuple[int, int]]]) -> set[str]:
        """``save()``, a transaction that stores chunks, and then the new snapshot of each of their studies.

        ``added[study_id]`` lists ``(point index, samples)`` of the chunks of each study; ``save``
        returns the studies whose chunks it stored (blocking: call it on a worker thread). Storing
        chunks only adds to a running study's ``done_samples`` and to its points' stored samples
        (``partial``), so the snapshot taken before the transaction plus the chunks is the row as
        committed: no read after each commit (a read per chunk was most of the database thread's
        time while a study ran). That holds when nothing else wrote the study meanwhile (its
        generation is still the one noted before the transaction) and the snapshot is younger than
        half ``max_age_s`` (it keeps the time it was read: the bound on how stale another process's
        writes can be stays); in any other case the study is read again as by :meth:`refresh`.
        """
        with self._lock:
            before = {sid: (self._snapshots.get(sid), self._bump(sid, keep=True)) for sid in added}
        stored: set[str] = set()
        try:
            stored = save()
        finally:
            for sid, (cached, generation) in before.items():
                if sid in stored and self._add_samples(sid, cached, generation, added[sid]):
                    continue
                try:
                    self.refresh(sid)
                except Exception:
                    self.invalidate(sid)  # read at the next request
                    if sid in stored:
                        raise
        return stored

    def _add_samples(
        self,
        study_id: str,
        cached: tuple[float, store.StudyRecord | None] | None,
        generation: int,
        added: list[tuple[int, int]],
    ) -> bool:
        """Store ``cached`` with ``added`` samples if nothing else wrote the study since ``generation``."""
        if cached is None:
            return False
        read_at, record = cached
        if record is None or record.status != "running":
            return False
        with self._lock:
            # past half its age the snapshot is read again here, so that polls do not find it expired
            if self._generation(study_id) != generation or time.monotonic() - read_at > self._max_age / 2:
                return False
            partial = dict(record.partial)
            for index, n in added:
                partial[index] = partial.get(index, 0) + n
            updated = dataclasses.replace(
                record,
                done_samples=record.done_samples + sum(n for _, n in added),
                partial=tuple(sorted(partial.items())),
            )
            self._bump(study_id)  # reads begun before are older than this snapshot: they do not store
            if len(self._snapshots) >= self._max_entries:
                self._empty()
                return True
            self._snapshots[study_id] = (read_at, updated)
            return True

    def close(self) -> None:
        """Stop the reader thread."""
        self._pool.shutdown(wait=True, cancel_futures=True)

    def _generation(self, study_id: str) -> int:
        return self._generations.get(study_id, self._floor)

    def _bump(self, study_id: str, *, keep: bool = False) -> int:
        if len(self._generations) >= self._max_entries:
            self._empty()
        if not keep:  # ``keep``: a write begins; what it will commit is not visible yet
            self._snapshots.pop(study_id, None)
        self._counter += 1
        self._generations[study_id] = self._counter
        return self._counter

    def _empty(self) -> None:
        # Reads and refreshes under way noted generations <= the counter: none of them will store.
        self._snapshots.clear()
        self._generations.clear()
        self._counter += 1
        self._floor = self._counter

    def _store(self, study_id: str, generation: int, record: store.StudyRecord | None) -> None:
        with self._lock:
            if self._generation(study_id) != generation:
                return  # written meanwhile: this snapshot may be older than the write
            if len(self._snapshots) >= self._max_entries:
                self._empty()
                return
            self._snapshots[study_id] = (time.monotonic(), record)

    def _schedule(self, study_id: str) -> asyncio.Future[store.StudyRecord | None]:
        loop = asyncio.get_running_loop()
        future: asyncio.Future[store.StudyRecord | None] = loop.create_future()
        future.add_done_callback(_retrieve)
        self._next[study_id] = future

        def run() -> store.StudyRecord | None:
            with self._lock:
                if self._next.get(study_id) is future:
                    del self._next[study_id]
                generation = self._generation(study_id)
            record = store.read_study(self._sessions, study_id)
            self._store(study_id, generation, record)
            return record

        def done(f: asyncio.Future[store.StudyRecord | None]) -> None:
            if future.done():
                return
            if f.cancelled():
                future.cancel()
            elif (exc := f.exception()) is not None:
                future.set_exception(exc)
            else:
                future.set_result(f.result())

        loop.run_in_executor(self._pool, run).add_done_callback(done)
        return future


def _retrieve(future: asyncio.Future[store.StudyRecord | None]) -> None:
    """Mark a failed read's exception as seen when every waiter has gone away."""
    if not future.cancelled():
        future.exception()
