"""A bounded record of pushed messages that several readers follow at their own pace: each reader
keeps a position; one that falls more than `maxlen` behind skips the oldest (a gap, as the
gateway's own sequence numbers will show). Not locked: the clients hold their own lock."""

from __future__ import annotations

import itertools
from collections import deque
from typing import Deque, Generic, List, Tuple, TypeVar

T = TypeVar("T")


class Feed(Generic[T]):
    def __init__(self, maxlen: int):
        if maxlen < 1:
            raise ValueError(f"a feed keeps at least 1 message, got maxlen={maxlen}")
        self._items: Deque[T] = deque(maxlen=maxlen)
        self.count = 0  # messages ever appended: the position just past the newest

    def append(self, item: T) -> None:
        self._items.append(item)
        self.count += 1

    def latest(self):
        return self._items[-1] if self._items else None

    def since(self, position: int) -> Tuple[List[T], int]:
        """The messages from `position` on (or from the oldest kept), and the next position."""
        first = self.count - len(self._items)
        start = max(position, first)
        return list(itertools.islice(self._items, start - first, None)), self.count
