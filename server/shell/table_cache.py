"""The service's skeleton tables kept in memory, by key, within a budget of bytes.

A table is built or loaded once and then shared by every seat that asks for the same
space and parameters. Without a bound, a client seating one space under ever new
parameters (every buffer value is a new table) grew the process by each table for good.
The least recently used tables go first; a table a live room's player holds stays alive
through that reference, whatever the cache drops.
"""

from __future__ import annotations

from collections import OrderedDict

from rdw_core.skeleton import SkeletonTable


def table_bytes(table: SkeletonTable) -> int:
    """The memory a table's arrays take."""
    return int(table.positions.nbytes + table.t_max.nbytes)


class TableCache:
    """Tables by key, least recently used first, within ``max_bytes`` (bar the newest)."""

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self.bytes = 0
        self._tables: OrderedDict[str, SkeletonTable] = OrderedDict()

    def __len__(self) -> int:
        return len(self._tables)

    def __contains__(self, key: object) -> bool:
        return key in self._tables

    def get(self, key: str) -> SkeletonTable | None:
        table = self._tables.get(key)
        if table is not None:
            self._tables.move_to_end(key)
        return table

    def drop(self, key: str) -> None:
        table = self._tables.pop(key, None)
        if table is not None:
            self.bytes -= table_bytes(table)

    def clear(self) -> None:
        self._tables.clear()
        self.bytes = 0

    def put(self, table: SkeletonTable) -> None:
        """Keep ``table`` (the newest), dropping the oldest ones past the budget; the
        newest always stays, so the seat that asked for it gets it."""
        old = self._tables.pop(table.key, None)
        if old is not None:
            self.bytes -= table_bytes(old)
        self._tables[table.key] = table
        self.bytes += table_bytes(table)
        while self.bytes > self.max_bytes and len(self._tables) > 1:
            _, dropped = self._tables.popitem(last=False)
            self.bytes -= table_bytes(dropped)
