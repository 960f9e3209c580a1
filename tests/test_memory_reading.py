"""The available memory is read at most once a second (reading /proc cost 5% of a run)."""

from __future__ import annotations

import crnsim.limits as limits


def test_the_reading_is_reused_for_a_second_then_read_again(monkeypatch):
    reads = []
    clock = [1000.0]
    monkeypatch.setattr(limits, "_read_available_memory", lambda: reads.append(1) or 7 * 2**30)
    monkeypatch.setattr(limits.time, "monotonic", lambda: clock[0])
    monkeypatch.setattr(limits, "_last_read", [])
    assert limits.available_memory() == 7 * 2**30
    clock[0] += 0.5
    assert limits.available_memory() == 7 * 2**30
    assert len(reads) == 1
    clock[0] += limits.MEMORY_READ_SECONDS
    limits.available_memory()
    assert len(reads) == 2


def test_a_real_reading_is_positive():
    assert limits._read_available_memory() > 0
