"""What is derived from frozen objects (vehicles, their arms, configs, winds), kept for the next
use of the same objects: keyed on their identities (they are kept, so an id stays its own) and
on plain values."""

from __future__ import annotations

import threading

import numpy as np

__all__ = ["IdentityMemo"]


class IdentityMemo:
    """``get(objs, values, make)``: ``make()``, or what it returned for the same ``objs`` (by
    identity) and ``values`` (by equality); the oldest of ``maxsize`` entries goes first, and more
    than ``limit`` objects in a key are not kept.  With ``copy`` a hit is a copy (arrays, and
    tuples of them), for callers that write what they get; a ``make`` that raises keeps nothing."""

    def __init__(self, limit: int = 64, maxsize: int = 32, copy: bool = True):
        self.limit, self.maxsize, self.copy = limit, maxsize, copy
        self._store: dict = {}
        self._lock = threading.Lock()       # a cluster worker's threads share it

    def get(self, objs, values, make):
        if len(objs) > self.limit:
            return make()
        key = (tuple(map(id, objs)), values)
        hit = self._store.get(key)
        if hit is None or any(a is not b for a, b in zip(hit[0], objs)):
            hit = (tuple(objs), make())
            with self._lock:
                while len(self._store) >= self.maxsize:
                    self._store.pop(next(iter(self._store)), None)
                self._store[key] = hit
        return _copied(hit[1]) if self.copy else hit[1]


def _copied(value):
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, tuple):
        return tuple(_copied(v) for v in value)
    return value
