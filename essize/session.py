"""What essize remembers between calls in one process, held on one object you can see.

A :class:`Session` holds the in-memory caches of the library: the latest profiles (network
simulations) by their physics key, the studies' key texts, the timetables, the scenario
studies and the sizing's site programs. Each is a bounded :class:`LruCache`: the least
recently used entry goes first. Nothing else in essize keeps results between calls (the
on-disk timetable cache, :mod:`essize.disk_cache`, is a folder the user owns).

The library reads the *current* session (:func:`current`): by default one per process,
made at import. A notebook or a test that wants to start afresh clears it
(``essize.session.current().clear()``) or runs in a session of its own::

    with essize.session.use(Session()):
        essize.sizing.size(study)     # computes everything again, keeps it in that session

:func:`use` sets it for the calling thread's context (:mod:`contextvars`), so threads and
asyncio tasks started inside see it too. A worker process forked by :mod:`essize.workers`
inherits a copy of its parent's session, as any process memory.
"""

from __future__ import annotations

import contextlib
import contextvars
from collections import OrderedDict
from collections.abc import Callable, Hashable, Iterator
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

K = TypeVar("K", bound=Hashable)
V = TypeVar("V")


class LruCache(Generic[K, V]):
    """A mapping bounded by its entries' count and, optionally, by their summed weight.

    Parameters
    ----------
    max_items : at most this many entries.
    min_items : with ``weight``, at least this many of the latest are kept whatever they
        weigh (default ``max_items``).
    weight, max_weight : beyond ``min_items``, entries are kept only while the sum of
        ``weight(value)`` stays within ``max_weight``.
    """

    def __init__(self, max_items: int, *, min_items: int | None = None,
                 weight: Callable[[V], float] | None = None,
                 max_weight: float = float("inf")) -> None:
        self.max_items = max_items
        self.min_items = max_items if min_items is None else min_items
        self.weight = weight
        self.max_weight = max_weight
        self._data: OrderedDict[K, V] = OrderedDict()

    def get(self, key: K) -> V | None:
        """The value kept for ``key`` (then the most recently used), or None."""
        value = self._data.get(key)
        if value is not None:
            self._data.move_to_end(key)
        return value

    def put(self, key: K, value: V) -> None:
        """Keep ``value`` for ``key``; the least recently used entries go beyond the
        bounds."""
        self._data[key] = value
        self._data.move_to_end(key)
        while len(self._data) > self.min_items and (
                len(self._data) > self.max_items or self._too_heavy()):
            self._data.popitem(last=False)

    def _too_heavy(self) -> bool:
        if self.weight is None:
            return False
        return sum(map(self.weight, self._data.values())) > self.max_weight

    def __getitem__(self, key: K) -> V:
        """The value kept for ``key`` (KeyError if none), without using it: a look that
        changes no entry's recency."""
        return self._data[key]

    def keys(self) -> list[K]:
        """The keys, least recently used first."""
        return list(self._data.keys())

    def __contains__(self, key: object) -> bool:
        return key in self._data

    def __len__(self) -> int:
        return len(self._data)

    def values(self) -> list[V]:
        """The values, least recently used first."""
        return list(self._data.values())

    def items(self) -> list[tuple[K, V]]:
        """The entries, least recently used first (reading them uses none)."""
        return list(self._data.items())

    def clear(self) -> None:
        """Forget every entry."""
        self._data.clear()


def _profile_steps(prof: Any) -> int:
    """Network steps a profile result holds (its runs' time steps)."""
    return sum(len(run.t_s) for run in prof.runs.values())


# profiles kept: the latest 2 at least, and up to 8 while all of them hold no more than two
# service days at 1 s of three load scenarios (a day holds tens of MB; the example's
# steady-state windows are 3,000 steps). Evaluating an ESS plan uses three profiles (the
# network, the network with the plan's ESS sites bonded, the plan): with two kept, they
# evicted each other and every evaluation simulated the bonded network again.
PROFILES_MIN = 2
PROFILES_MAX = 8
PROFILES_MAX_STEPS = 2 * 3 * 70_400
KEY_TEXTS_KEPT = 64          # studies' key texts (a dump of a whole study each)
TIMETABLES_KEPT = 8          # timetables (one per load scenario)
SCENARIO_STUDIES_KEPT = 32   # scenario studies (each a validation of the whole study)
PROGRAMS_KEPT = 64           # the sizing's built site programs (CVXPY problems)


@dataclass
class Session:
    """The in-memory caches of one process (or of one ``with use(...)`` block).

    Attributes
    ----------
    profiles : profile results by physics key (:func:`essize.profiles.profile_cached`).
    key_texts : a study's key text and its SHA-256, by the study's identity and the fields
        left out (:func:`essize.profiles.physics_key`).
    timetables : timetables by key (:func:`essize.profiles.timetable_cached`).
    scenario_studies : the study of each (study, scenario) pair
        (:func:`essize.config.scenario_study`).
    programs : anything the sizing keeps between its calls (its built site programs), by
        a key of its own.
    """

    profiles: LruCache = field(default_factory=lambda: LruCache(
        PROFILES_MAX, min_items=PROFILES_MIN, weight=_profile_steps,
        max_weight=PROFILES_MAX_STEPS))
    key_texts: LruCache = field(default_factory=lambda: LruCache(KEY_TEXTS_KEPT))
    timetables: LruCache = field(default_factory=lambda: LruCache(TIMETABLES_KEPT))
    scenario_studies: LruCache = field(
        default_factory=lambda: LruCache(SCENARIO_STUDIES_KEPT))
    programs: LruCache = field(default_factory=lambda: LruCache(PROGRAMS_KEPT))

    def caches(self) -> dict[str, LruCache]:
        """Every cache of the session, by name."""
        return {"profiles": self.profiles, "key_texts": self.key_texts,
                "timetables": self.timetables, "scenario_studies": self.scenario_studies,
                "programs": self.programs}

    def clear(self) -> None:
        """Forget everything remembered: the next calls compute afresh."""
        for c in self.caches().values():
            c.clear()


#: the process's own session, current unless :func:`use` sets another
PROCESS = Session()
_CURRENT: contextvars.ContextVar[Session | None] = contextvars.ContextVar(
    "essize_session", default=None)


def current() -> Session:
    """The session the library reads and fills (:data:`PROCESS` unless :func:`use` set
    another)."""
    return _CURRENT.get() or PROCESS


@contextlib.contextmanager
def use(session: Session) -> Iterator[Session]:
    """Run the block in ``session``: what the library computes there is kept there, and
    nothing it kept elsewhere is read."""
    token = _CURRENT.set(session)
    try:
        yield session
    finally:
        _CURRENT.reset(token)
