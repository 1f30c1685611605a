"""Handing frames and run events on without ever making their producer wait.

A `FrameSource` is what the console's consumers (telemetry clients, the recorder, the safety
inputs, the 3D view) connect to. Two produce: the `Runner` itself, ticked by a loop in this process
(`simulate`, the tests), and the console's `RemoteRunner`, which republishes what the runner in the
motion process sends. Consumers cannot tell them apart.

Three kinds of consumer:
- a `Subscription`: a bounded queue another thread drains; the oldest frames go when it falls
  behind, and it is told how many;
- a sink: a callable given every frame, in the producing thread, so it must not block;
- a listener: a callable given every run event, likewise.
A consumer's exception is swallowed: a bug in a recorder must not stop the machine's loop.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING

from app.telemetry import Frame

if TYPE_CHECKING:
    from app.runner import RunEvent


class Subscription:
    """A bounded queue of frames for one consumer; the oldest go when it falls behind.

    The producer appends without blocking (a deque with maxlen); `drain` takes what is there and
    how many frames were lost since the last drain.
    """

    def __init__(self, maxlen: int) -> None:
        self._frames: deque[Frame] = deque(maxlen=maxlen)
        self._dropped = 0

    def put(self, frame: Frame) -> None:
        if len(self._frames) == self._frames.maxlen:
            self._dropped += 1
        self._frames.append(frame)

    def drain(self) -> tuple[list[Frame], int]:
        frames = []
        while self._frames:
            frames.append(self._frames.popleft())
        dropped, self._dropped = self._dropped, 0
        return frames, dropped


class FrameSource:
    """Frames and run events for any number of consumers, connected and disconnected from any
    thread (the lists are replaced, never changed in place, so the producer iterates safely)."""

    def __init__(self) -> None:
        self._subscriptions: list[Subscription] = []
        self._sinks: list[Callable[[Frame], None]] = []
        self._listeners: list[Callable[[RunEvent], None]] = []
        self.latest: Frame | None = None
        """The newest frame (an attribute read: safe from any thread)."""

    def subscribe(self, maxlen: int = 2000) -> Subscription:
        sub = Subscription(maxlen)
        self._subscriptions = [*self._subscriptions, sub]
        return sub

    def unsubscribe(self, sub: Subscription) -> None:
        self._subscriptions = [s for s in self._subscriptions if s is not sub]

    def add_sink(self, sink: Callable[[Frame], None]) -> None:
        """A callable given every frame in the producing thread: it must not block."""
        self._sinks = [*self._sinks, sink]

    def remove_sink(self, sink: Callable[[Frame], None]) -> None:
        self._sinks = [s for s in self._sinks if s is not sink]

    def on_event(self, listener: Callable[[RunEvent], None]) -> None:
        """A callable told of every run event in the producing thread: it must not block."""
        self._listeners = [*self._listeners, listener]

    def _publish(self, frame: Frame) -> None:
        self.latest = frame
        for sub in self._subscriptions:
            sub.put(frame)
        for sink in self._sinks:
            try:
                sink(frame)
            except Exception:  # a sink's bug (a recorder) must not stop the loop
                continue

    def _tell(self, event: RunEvent) -> None:
        for listener in self._listeners:
            try:
                listener(event)
            except Exception:  # a listener's bug must not stop the loop
                continue
