"""What a process remembers (essize.session): bounded caches, least recently used first
out, and sessions kept apart."""

from __future__ import annotations

from essize import session
from essize.session import LruCache, Session


def test_the_least_recently_used_entry_goes_first() -> None:
    c: LruCache[str, int] = LruCache(2)
    c.put("a", 1)
    c.put("b", 2)
    assert c.get("a") == 1          # a is now the most recent
    c.put("c", 3)
    assert c.keys() == ["a", "c"]
    assert c.get("b") is None


def test_a_look_by_key_changes_no_recency() -> None:
    c: LruCache[str, int] = LruCache(2)
    c.put("a", 1)
    c.put("b", 2)
    assert c["a"] == 1
    c.put("c", 3)                   # a was still the least recent
    assert dict(c) == {"b": 2, "c": 3}


def test_a_weight_bound_keeps_at_least_min_items() -> None:
    c: LruCache[str, int] = LruCache(8, min_items=2, weight=float, max_weight=10.0)
    for k, w in zip("abcd", (4, 4, 4, 9), strict=True):
        c.put(k, w)
    # a, b, c weigh 12 > 10: a went; d (9) with c (4) is 13, but two are always kept
    assert c.keys() == ["c", "d"]


def test_sessions_are_kept_apart_and_cleared() -> None:
    mine = Session()
    with session.use(mine):
        assert session.current() is mine
        session.current().timetables.put("k", "v")
    assert session.current() is not mine
    assert session.current().timetables.get("k") is None
    assert mine.timetables.get("k") == "v"
    mine.clear()
    assert all(len(c) == 0 for c in mine.caches().values())
