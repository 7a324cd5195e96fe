"""Prometheus metrics of one app: studies and uncertainty jobs by status, samples per second, request latency.

Each app has its own :class:`prometheus_client.CollectorRegistry` (no global state).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

from prometheus_client import CollectorRegistry, Histogram, generate_latest
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, Metric
from prometheus_client.registry import Collector

__all__ = ["ServiceMetrics"]

_STATUSES = ("queued", "running", "succeeded", "failed", "cancelled")


class _JobCollector(Collector):
    def __init__(
        self, counts: Callable[[], dict[str, int]], samples: Callable[[], int], rate: Callable[[], float]
    ) -> None:
        self._counts, self._samples, self._rate = counts, samples, rate

    def collect(self) -> Iterator[Metric]:
        jobs = GaugeMetricFamily("squeal_jobs", "Studies by status", labels=["status"])
        counts = self._counts()
        for status in _STATUSES:
            jobs.add_metric([status], counts.get(status, 0))
        yield jobs
        yield CounterMetricFamily("squeal_samples", "Samples computed by this process", value=self._samples())
        yield GaugeMetricFamily(
            "squeal_samples_per_second", "Samples computed per second (10 s window)", value=self._rate()
        )


class _UQCollector(Collector):
    def __init__(self, counts: Callable[[], dict[str, int]]) -> None:
        self._counts = counts

    def collect(self) -> Iterator[Metric]:
        jobs = GaugeMetricFamily("squeal_uq_jobs", "Uncertainty jobs by status", labels=["status"])
        counts = self._counts()
        for status in _STATUSES:
            jobs.add_metric([status], counts.get(status, 0))
        yield jobs


class _SyncCollector(Collector):
    def __init__(
        self,
        running: Callable[[], int],
        abandoned: Callable[[], dict[str, int]],
        stopped: Callable[[], dict[str, int]],
    ) -> None:
        self._running, self._abandoned, self._stopped = running, abandoned, stopped

    def collect(self) -> Iterator[Metric]:
        yield GaugeMetricFamily(
            "squeal_sync_running",
            "Synchronous requests holding a slot of SQUEAL_MAX_SYNC_REQUESTS now",
            value=self._running(),
        )
        for name, doc, counts in (
            ("squeal_sync_abandoned", "Synchronous requests given up (client gone, time limit)", self._abandoned()),
            ("squeal_sync_stopped", "Work of abandoned synchronous requests stopped before its end", self._stopped()),
        ):
            family = CounterMetricFamily(name, doc, labels=["reason"])
            for reason, n in sorted(counts.items()):
                family.add_metric([reason], n)
            yield family


class ServiceMetrics:
    """The metrics of one app."""

    def __init__(self) -> None:
        self.registry = CollectorRegistry(auto_describe=True)
        self.latency = Histogram(
            "squeal_http_request_duration_seconds",
            "HTTP request latency by route",
            ["method", "route", "status"],
            registry=self.registry,
            buckets=(0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0),
        )

    def watch_jobs(
        self, counts: Callable[[], dict[str, int]], samples: Callable[[], int], rate: Callable[[], float]
    ) -> None:
        """Register the job gauges (read at scrape time)."""
        self.registry.register(_JobCollector(counts, samples, rate))

    def watch_uq(self, counts: Callable[[], dict[str, int]]) -> None:
        """Register the uncertainty jobs' gauge (read at scrape time)."""
        self.registry.register(_UQCollector(counts))

    def watch_sync(
        self,
        running: Callable[[], int],
        abandoned: Callable[[], dict[str, int]],
        stopped: Callable[[], dict[str, int]],
    ) -> None:
        """Register the synchronous requests' gauge and counters (read at scrape time)."""
        self.registry.register(_SyncCollector(running, abandoned, stopped))

    def render(self) -> bytes:
        """The text exposition format."""
        return generate_latest(self.registry)
