"""What every delivery run must keep, whatever flew it: shared by the replay and physics tests."""

from __future__ import annotations


def assert_no_pad_held_twice(result) -> None:
    """No two stays on one pad overlap: each drone lands after the one before it has left."""
    stays: dict[tuple[str, int], list[tuple[float, float]]] = {}
    for outcome in result.outcomes:
        for leg in outcome.legs:
            stays.setdefault((leg.dst, leg.pad), []).append((leg.landing_s, leg.leave_s))
    for pad, intervals in stays.items():
        intervals.sort()
        for (_, end), (start, _) in zip(intervals, intervals[1:]):
            assert start >= end - 1e-9, f"pad {pad} held by two drones at {start:.1f} s"
