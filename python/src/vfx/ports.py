"""A topic's two iceoryx2 services as one port: a publisher that notifies after each send,
and a subscriber that waits on the event listener and then drains.

Ports only open services; the Rust processes create them (with the limits the contract's JSON
lists), so a client never makes a service with iceoryx2's defaults that the run cannot use.
"""

from __future__ import annotations

import ctypes
import time
from typing import Generic, List, Optional, Type, TypeVar

import iceoryx2 as iox2

from . import contract

T = TypeVar("T", bound=ctypes.Structure)


class Gone(Exception):
    """A process of the run, or the run's services, went away (the message says which)."""


def _open(node: "iox2.Node", sample_type: Type[T], deadline: float):
    """Opens the topic's publish-subscribe and event services, waiting until a process of
    the run has created them or `deadline` (time.monotonic) passes."""
    name = iox2.ServiceName.new(sample_type.SERVICE)
    last: Optional[Exception] = None
    while True:
        try:
            data = node.service_builder(name).publish_subscribe(sample_type).open()
            event = node.service_builder(name).event().open()
            return data, event
        except (iox2.PublishSubscribeOpenError, iox2.EventOpenError) as e:
            last = e
        if time.monotonic() > deadline:
            raise Gone(f"{sample_type.SERVICE}: not created by the run's processes in time ({last!r})")
        time.sleep(0.01)


class Publisher(Generic[T]):
    """Publishes `sample_type` samples, numbering them (`sample`) and notifying event id 0."""

    def __init__(self, node: "iox2.Node", sample_type: Type[T], deadline: float):
        self.type = sample_type
        data, event = _open(node, sample_type, deadline)
        self._pub = data.publisher_builder().create()
        self._notifier = event.notifier_builder().create()
        self.sent = 0

    def publish(self, value: T) -> None:
        """Sends `value` (its `publish_ns` set to now, its `sample` number, if it has one, to
        this publisher's count) and notifies the listeners."""
        value.publish_ns = time.monotonic_ns()
        if hasattr(value, "sample"):
            value.sample = self.sent
        out = self._pub.loan_uninit().write_payload(value)
        out.send()
        self.sent += 1
        self._notifier.notify()

    def close(self) -> None:
        self._notifier.delete()
        self._pub.delete()


class Subscriber(Generic[T]):
    """Receives `sample_type` samples (copied out of shared memory) and waits for them."""

    def __init__(self, node: "iox2.Node", sample_type: Type[T], deadline: float, buffer: int = 4):
        self.type = sample_type
        data, event = _open(node, sample_type, deadline)
        self._sub = data.subscriber_builder().buffer_size(buffer).create()
        self._listener = event.listener_builder().create()

    def receive(self) -> Optional[T]:
        """The oldest sample not yet received, or None."""
        s = self._sub.receive()
        if s is None:
            return None
        out = self.type()
        ctypes.memmove(ctypes.byref(out), s.payload_ptr, ctypes.sizeof(out))
        s.delete()
        return out

    def drain(self) -> List[T]:
        """Every sample waiting, oldest first."""
        out = []
        while (s := self.receive()) is not None:
            out.append(s)
        return out

    def wait(self, timeout_s: float) -> None:
        """Waits at most `timeout_s` for a notification (returns at once if samples wait)."""
        if self._sub.has_samples():
            return
        self._listener.timed_wait(iox2.Duration.from_secs_f64(max(timeout_s, 0.0)))

    def close(self) -> None:
        self._listener.delete()
        self._sub.delete()


def node(run_id: str, name: str) -> "iox2.Node":
    """A node of the run (it leaves signals to Python: Ctrl-C is a KeyboardInterrupt)."""
    from .naming import config

    return (
        iox2.NodeBuilder.new()
        .name(iox2.NodeName.new(name))
        .config(config(run_id))
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )


__all__ = ["Gone", "Publisher", "Subscriber", "node", "contract"]
