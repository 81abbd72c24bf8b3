"""The service's table cache keeps its budget of bytes, dropping the least recently used."""

from __future__ import annotations

from server.shell.table_cache import TableCache, table_bytes
from tests.spaces import rectangle_table


def test_the_cache_drops_the_least_recently_used_past_its_budget() -> None:
    a, b, c = (rectangle_table(w, w) for w in (3.0, 4.0, 5.0))
    cache = TableCache(max_bytes=table_bytes(a) + table_bytes(b) + table_bytes(c) - 1)
    cache.put(a)
    cache.put(b)
    assert cache.get(a.key) is a  # a is now the more recent of the two
    cache.put(c)  # over budget by a byte: b, the least recently used, goes
    assert b.key not in cache and cache.get(a.key) is a and cache.get(c.key) is c
    assert cache.bytes == table_bytes(a) + table_bytes(c)
    cache.put(c)  # putting a table again counts it once
    assert cache.bytes == table_bytes(a) + table_bytes(c) and len(cache) == 2


def test_a_table_over_the_whole_budget_is_still_kept_alone() -> None:
    big = rectangle_table(8.0, 8.0)
    cache = TableCache(max_bytes=1)
    cache.put(rectangle_table(3.0, 3.0))
    cache.put(big)  # the seat that asked for it gets it; everything older goes
    assert len(cache) == 1 and cache.get(big.key) is big
