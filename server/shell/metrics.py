"""Counters and gauges, rendered in the Prometheus text exposition format."""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

_BUCKETS = (0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 1.0)


@dataclass
class Histogram:
    buckets: tuple[float, ...] = _BUCKETS
    counts: list[int] = field(default_factory=list)
    total: float = 0.0
    n: int = 0

    def __post_init__(self) -> None:
        self.counts = self.counts or [0] * (len(self.buckets) + 1)

    def observe(self, value: float) -> None:
        self.counts[bisect.bisect_left(self.buckets, value)] += 1
        self.total += value
        self.n += 1


@dataclass
class Metrics:
    messages_in: int = 0
    messages_out: int = 0
    resets: int = 0
    errors_sent: int = 0
    dropped_slow: int = 0
    fallback_resets: int = 0
    loop_lag: float = 0.0
    build_seconds: Histogram = field(
        default_factory=lambda: Histogram(buckets=(0.1, 1.0, 10.0, 60.0, 300.0, 900.0))
    )
    decision_seconds: dict[str, Histogram] = field(
        default_factory=lambda: {"reset": Histogram(), "segment": Histogram()}
    )

    def render(self, rooms: int, players: int, connected: int) -> str:
        lines = [
            "# HELP fairwalk_rooms Live rooms.",
            "# TYPE fairwalk_rooms gauge",
            f"fairwalk_rooms {rooms}",
            "# HELP fairwalk_players Seated players.",
            "# TYPE fairwalk_players gauge",
            f"fairwalk_players {players}",
            "# HELP fairwalk_connections Open player connections.",
            "# TYPE fairwalk_connections gauge",
            f"fairwalk_connections {connected}",
            "# HELP fairwalk_messages_in_total Messages received from players.",
            "# TYPE fairwalk_messages_in_total counter",
            f"fairwalk_messages_in_total {self.messages_in}",
            "# HELP fairwalk_messages_out_total Messages sent to players.",
            "# TYPE fairwalk_messages_out_total counter",
            f"fairwalk_messages_out_total {self.messages_out}",
            "# HELP fairwalk_errors_sent_total Error messages sent to players.",
            "# TYPE fairwalk_errors_sent_total counter",
            f"fairwalk_errors_sent_total {self.errors_sent}",
            "# HELP fairwalk_slow_consumers_total Connections closed for not reading.",
            "# TYPE fairwalk_slow_consumers_total counter",
            f"fairwalk_slow_consumers_total {self.dropped_slow}",
            "# HELP fairwalk_resets_total Common resets started.",
            "# TYPE fairwalk_resets_total counter",
            f"fairwalk_resets_total {self.resets}",
            "# HELP fairwalk_fallback_resets_total Resets whose decisions missed the deadline.",
            "# TYPE fairwalk_fallback_resets_total counter",
            f"fairwalk_fallback_resets_total {self.fallback_resets}",
            "# HELP fairwalk_event_loop_lag_seconds Lateness of the last room tick.",
            "# TYPE fairwalk_event_loop_lag_seconds gauge",
            f"fairwalk_event_loop_lag_seconds {self.loop_lag:.6f}",
            "# HELP fairwalk_decision_seconds Controller decision latency.",
            "# TYPE fairwalk_decision_seconds histogram",
        ]
        for kind, h in self.decision_seconds.items():
            cumulative = 0
            for bound, count in zip((*h.buckets, float("inf")), h.counts, strict=True):
                cumulative += count
                le = "+Inf" if bound == float("inf") else repr(bound)
                lines.append(
                    f'fairwalk_decision_seconds_bucket{{kind="{kind}",le="{le}"}} {cumulative}'
                )
            lines.append(f'fairwalk_decision_seconds_sum{{kind="{kind}"}} {h.total:.6f}')
            lines.append(f'fairwalk_decision_seconds_count{{kind="{kind}"}} {h.n}')
        return "\n".join(lines) + "\n"
