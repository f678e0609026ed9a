"""Status heartbeats: every service says periodically that it lives and what it counted.

A :class:`Heartbeat` publishes a :class:`services.contract.messages.Status`
on ``rotorstate/<name>/status`` every ``period_s`` from a daemon thread:
``vehicle`` is the service's name, ``seq`` counts the heartbeats, ``t_s`` is
the service's clock (Unix time [s]), ``uptime_s`` the time since the heartbeat
was created. ``counters`` and ``detail`` come from callables the service
provides; ``detail`` always carries ``host`` (the host name: in a container,
the container's) and ``pid``, which ``rotorstate probe --local`` uses as a
container health check, and ``python_blocks`` (:func:`sys.getallocatedblocks`, the
objects the interpreter's allocator holds: a soak tells from it whether a rise of the
process's resident memory is Python objects or memory outside them), and with glibc
``malloc_in_use_kb`` and ``malloc_free_kb`` (:mod:`services.transport.memory`: what the C
allocator handed out, and what it keeps after a free). When the session was opened with
:func:`~services.transport.session.open_session`, the counters also carry
``zenoh_transports_opened`` / ``zenoh_transports_closed`` and ``detail``
``zenoh_transports`` (links open now) from its
:class:`~services.transport.watch.TransportWatch`.

:func:`wait_for_status` is the other side: the launcher and the health probe
wait with it until a service reports ``running``.
"""

from __future__ import annotations

import contextlib
import logging
import os
import queue
import socket
import sys
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

import zenoh
from pydantic import ValidationError

from services.contract.messages import Status
from services.transport import keys
from services.transport.memory import allocator_kb
from services.transport.publish import encode, json_publisher
from services.transport.watch import watch_of

__all__ = ["DEFAULT_PERIOD_S", "Heartbeat", "wait_for_status"]

logger = logging.getLogger(__name__)

DEFAULT_PERIOD_S = 1.0
"""Heartbeat period [s]."""

Counters = Callable[[], Mapping[str, int]]
Detail = Callable[[], Mapping[str, str | int | float]]


class Heartbeat:
    """Periodic Status publisher of one service.

    Args:
        session: Open Zenoh session.
        name: Service instance name, a key level (e.g. ``"recorder"``, ``"observer-2"``).
        service: Service kind (``"recorder"``, ``"observer"``, ``"sim"`` ...).
        period_s: Period [s].
        counters: Returns the monotonic counters to report (name -> count >= 0).
        detail: Returns free-form values (units in the key names).

    Use as a context manager (``start()`` on enter, ``stop()`` on exit), or
    call :meth:`start`/:meth:`stop`. The state starts as ``"starting"``; set
    ``"running"`` with :meth:`set_state` once the service is ready (each state
    change is published at once). :meth:`stop` publishes a last
    ``"stopping"`` beat.
    """

    def __init__(
        self,
        session: zenoh.Session,
        name: str,
        service: str,
        *,
        period_s: float = DEFAULT_PERIOD_S,
        counters: Counters | None = None,
        detail: Detail | None = None,
    ) -> None:
        if not period_s > 0:
            raise ValueError(f"period_s must be > 0, got {period_s!r}")
        self.name = keys.check_name(name)
        self.service = service
        self.key = keys.status(name)
        self.period_s = float(period_s)
        self._counters = counters or dict
        self._detail = detail or dict
        self._publisher = json_publisher(session, self.key)
        self._state = "starting"
        self._seq = 0
        self._started = time.monotonic()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._thread: threading.Thread | None = None
        self._host = socket.gethostname()
        self._watch = watch_of(session)

    @property
    def state(self) -> str:
        """Current life-cycle state."""
        return self._state

    def status(self) -> Status:
        """The Status message a beat would publish now (advances ``seq``)."""
        counters = {str(k): int(v) for k, v in self._counters().items()}
        detail: dict[str, str | int | float] = {"host": self._host, "pid": os.getpid()}
        detail["python_blocks"] = sys.getallocatedblocks()
        detail.update(allocator_kb())
        if self._watch is not None:
            counters.update(self._watch.counters())
            detail["zenoh_transports"] = self._watch.transports
        detail.update(self._detail())
        with self._lock:
            seq = self._seq
            self._seq += 1
        return Status(
            vehicle=self.name,
            seq=seq,
            t_s=time.time(),
            service=self.service,
            state=self._state,  # type: ignore[arg-type]
            uptime_s=max(0.0, time.monotonic() - self._started),
            counters=counters,
            detail=detail,
        )

    def beat(self) -> None:
        """Publish one Status now (errors are logged, never raised)."""
        try:
            self._publisher.put(encode(self.status()))
        except (zenoh.ZError, ValidationError, ValueError, TypeError) as exc:
            logger.warning("heartbeat %s not published: %s", self.key, exc)

    def set_state(self, state: str) -> None:
        """Change the state (``starting``, ``running``, ``stopping``) and beat at once."""
        self._state = state
        if self._thread is not None and self._thread.is_alive():
            self._wake.set()
        else:
            self.beat()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.beat()
            self._wake.wait(self.period_s)
            self._wake.clear()

    def start(self) -> Heartbeat:
        """Start the beating thread (idempotent)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=f"heartbeat-{self.name}", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread and publish a last ``stopping`` beat."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        self._state = "stopping"
        self.beat()
        with contextlib.suppress(zenoh.ZError):
            self._publisher.undeclare()

    def __enter__(self) -> Heartbeat:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def wait_for_status(
    session: zenoh.Session,
    key: str = keys.ALL_STATUS,
    *,
    timeout_s: float,
    state: str | None = "running",
    accept: Callable[[Status], bool] | None = None,
) -> Status | None:
    """Wait for a Status on ``key`` (a key expression) that satisfies the filters.

    Args:
        session: Open session.
        key: Key expression, e.g. ``rotorstate/recorder/status`` or ``rotorstate/*/status``.
        timeout_s: Give up after this long [s].
        state: Required state, None for any.
        accept: Further filter on the message.

    Returns:
        The first matching Status, or None on timeout. Invalid payloads are ignored.
    """
    found: queue.SimpleQueue[Status] = queue.SimpleQueue()

    def on_sample(sample: zenoh.Sample) -> None:
        try:
            status = Status.model_validate_json(sample.payload.to_bytes())
        except (ValidationError, ValueError):
            return
        if (state is None or status.state == state) and (accept is None or accept(status)):
            found.put(status)

    subscriber: Any = session.declare_subscriber(key, on_sample)
    try:
        return found.get(timeout=timeout_s)
    except queue.Empty:
        return None
    finally:
        subscriber.undeclare()
