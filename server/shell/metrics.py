"""The service's metrics, with prometheus_client (one registry per service, so several
services in one process, as in the tests, keep their own counts)."""

from __future__ import annotations

from collections.abc import Callable, Iterator

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest
from prometheus_client.core import CounterMetricFamily
from prometheus_client.registry import Collector

_FAST = (0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 1.0)


class Tally(Collector):
    """A counter for the per-message paths, bumped as a plain int by the event loop's
    thread alone and read when scraped: prometheus_client's ``Counter.inc`` takes a lock
    each time (1.5 us here, a tenth of parsing the pose it counts)."""

    def __init__(self, name: str, doc: str, registry: CollectorRegistry) -> None:
        self.name, self.doc, self.count = name, doc, 0
        registry.register(self)

    def inc(self) -> None:
        self.count += 1

    def collect(self) -> Iterator[CounterMetricFamily]:
        yield CounterMetricFamily(self.name, self.doc, value=self.count)


class Metrics:
    def __init__(self) -> None:
        r = self.registry = CollectorRegistry()
        self.messages_in = Tally("fairwalk_messages_in", "Messages received from players.", r)
        self.messages_out = Tally("fairwalk_messages_out", "Messages sent to players.", r)
        self.errors_sent = Counter(
            "fairwalk_errors_sent", "Error messages sent to players.", registry=r
        )
        self.dropped_slow = Counter(
            "fairwalk_slow_consumers", "Connections closed for not reading.", registry=r
        )
        self.resets = Counter("fairwalk_resets", "Common resets started.", registry=r)
        self.fallback_resets = Counter(
            "fairwalk_fallback_resets",
            "Resets that fell back: their decisions were late or failed.",
            registry=r,
        )
        self.decision_seconds = Histogram(
            "fairwalk_decision_seconds",
            "Controller decision latency, queueing in the room's lane included.",
            ["kind"],
            buckets=_FAST,
            registry=r,
        )
        self.reset_seconds = Histogram(
            "fairwalk_reset_duration_seconds",
            "Common resets from their start to the resume.",
            buckets=(0.5, 1, 2, 3, 5, 8, 13, 20, 30),
            registry=r,
        )
        self.loop_lag = Histogram(
            "fairwalk_event_loop_lag_seconds",
            "Lateness of the room clock's ticks (how long the event loop was busy).",
            buckets=_FAST,
            registry=r,
        )
        self.build_seconds = Histogram(
            "fairwalk_table_build_seconds",
            "Skeleton table builds in the build pool.",
            buckets=(0.1, 1.0, 10.0, 60.0, 300.0, 900.0),
            registry=r,
        )

    def gauge(self, name: str, doc: str, read: Callable[[], float]) -> None:
        """A gauge read when scraped (rooms, players, connections)."""
        Gauge(name, doc, registry=self.registry).set_function(read)

    def value(self, name: str, **labels: str) -> float:
        """One sample's current value (0 when never set), for tests and benchmarks."""
        found = self.registry.get_sample_value(name, labels)
        return 0.0 if found is None else found

    def render(self) -> bytes:
        return generate_latest(self.registry)
