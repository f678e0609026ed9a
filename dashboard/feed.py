"""The dashboard's Zenoh side: subscriptions into the :class:`~dashboard.store.LiveStore`, and queries.

:class:`ZenohFeed` subscribes ``rotorstate/*/measurements``, ``/truth``, ``/estimates``,
``/noise``, ``/status`` and ``/errors``. The Zenoh callbacks only queue ``(key, payload)``; one
decoding thread validates each payload against its wire model
(:func:`services.transport.streams.decode`, shared with the Foxglove bridge) and stores it.
A payload that is not a valid message of its key, or that its key does not name, is counted
(:meth:`LiveStore.count_invalid <dashboard.store.LiveStore.count_invalid>`) and
dropped: the dashboard never fails on bad input. A key names a message when its name
is the message's ``vehicle``; for an Error (whose ``vehicle`` is the service that
reports it, published on the errors key of the vehicle whose input it rejected) the
name may also be the one in its ``source_key``. If the decoder falls more than
``max_backlog`` samples behind, further samples are dropped and counted as
``backlog``.

It also implements :class:`dashboard.control.Bridge`: the observer's model queryable
(``rotorstate/observer/model``) and the simulator's control queryable
(``rotorstate/<vehicle>/sim/control``), through :func:`services.transport.query.query_json`.

Reconnection is Zenoh's: the session keeps retrying its connect endpoints, and the
declared subscribers receive again as soon as a peer with matching publishers is back.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
from typing import Any

import zenoh
from pydantic import BaseModel

from dashboard.control import ControlReply
from dashboard.store import LiveStore
from services.transport import keys
from services.transport.config import clean_zenoh_error
from services.transport.query import query_json
from services.transport.streams import STREAM_MODELS, decode

__all__ = ["STREAM_MODELS", "ZenohFeed", "decode"]

logger = logging.getLogger(__name__)

DEFAULT_MAX_BACKLOG = 50_000
"""Samples queued for decoding before new ones are dropped [-]."""


def store_message(store: LiveStore, kind: str, message: BaseModel, raw: bytes | None = None) -> None:
    """Put a decoded message into the store by kind."""
    if kind == "measurements":
        store.add_measurement(message)  # type: ignore[arg-type]
    elif kind == "truth":
        store.add_truth(message)  # type: ignore[arg-type]
    elif kind == "estimates":
        store.add_estimate(message, raw)  # type: ignore[arg-type]
    elif kind == "noise":
        store.add_noise(message)  # type: ignore[arg-type]
    elif kind == "status":
        store.add_status(message)  # type: ignore[arg-type]
    elif kind == "errors":
        store.add_error(message)  # type: ignore[arg-type]


class ZenohFeed:
    """Subscriptions of the dashboard and its queries (see the module docstring).

    Args:
        session: Open Zenoh session (closed by its owner, after :meth:`close`).
        store: Where messages go.
        max_backlog: Samples queued before dropping.
    """

    def __init__(self, session: zenoh.Session, store: LiveStore, *, max_backlog: int = DEFAULT_MAX_BACKLOG):
        self._session = session
        self._store = store
        self._queue: queue.Queue[tuple[str, bytes] | None] = queue.Queue()
        self._max_backlog = max_backlog
        self._subscribers: list[Any] = []
        self._thread: threading.Thread | None = None
        self.received = 0
        """Samples received [-]."""
        self.invalid = 0
        """Samples dropped as invalid [-]."""
        self.backlog_dropped = 0
        """Samples dropped because the decoder was behind [-]."""
        self.backlog_max = 0
        """Most samples that waited to be decoded at once so far [-]: the queue's high-water mark,
        which sets the memory it took (about 1 kB a sample; at most ``max_backlog``)."""

    def _on_sample(self, sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.PUT:
            return
        waiting = self._queue.qsize()
        if waiting >= self._max_backlog:
            self.backlog_dropped += 1
            return
        if waiting >= self.backlog_max:
            self.backlog_max = waiting + 1
        self._queue.put((str(sample.key_expr), sample.payload.to_bytes()))

    def handle(self, key: str, payload: bytes) -> bool:
        """Decode and store one sample; return whether it was stored (never raises on bad input)."""
        self.received += 1
        try:
            decoded = decode(key, payload)
        except ValueError as exc:
            self.invalid += 1
            parsed = keys.parse_key(key)
            self._store.count_invalid(parsed.kind if parsed else "other")
            logger.debug("dropped %s", exc)
            return False
        if decoded is None:
            return False
        kind, message = decoded
        store_message(self._store, kind, message, payload if kind == "estimates" else None)
        return True

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            try:
                self.handle(*item)
            except Exception:  # the feed must survive anything a sample can do
                logger.exception("failed to store a sample of %s", item[0])

    def start(self) -> ZenohFeed:
        """Declare the subscribers and start the decoding thread."""
        if self._thread is not None:
            return self
        self._thread = threading.Thread(target=self._run, name="dashboard-feed", daemon=True)
        self._thread.start()
        for kind in STREAM_MODELS:
            self._subscribers.append(
                self._session.declare_subscriber(f"{keys.ROOT}/*/{kind}", self._on_sample)
            )
        logger.info("subscribed to %s/*/{%s}", keys.ROOT, ",".join(STREAM_MODELS))
        return self

    def close(self) -> None:
        """Undeclare the subscribers and stop the decoding thread."""
        for subscriber in self._subscribers:
            try:
                subscriber.undeclare()
            except zenoh.ZError as exc:
                logger.debug("undeclare: %s", clean_zenoh_error(exc))
        self._subscribers.clear()
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join(timeout=5.0)
            self._thread = None

    def backlog(self) -> int:
        """Samples waiting to be decoded."""
        return self._queue.qsize()

    # ------------------------------------------------------------------ queries (Bridge)

    def _query(self, key: str, timeout_s: float, request: Any = None) -> ControlReply:
        """First reply to a JSON query (an ok reply before an error reply); never raises."""
        try:
            replies = query_json(self._session, key, request, timeout_s=timeout_s)
        except zenoh.ZError as exc:
            logger.warning("query %s failed: %s", key, clean_zenoh_error(exc))
            return ControlReply(False)
        if not replies:
            return ControlReply(False)
        reply = next((r for r in replies if r.ok), replies[0])
        return ControlReply(True, reply.value, is_error=not reply.ok)

    def query_model(self, timeout_s: float) -> ControlReply:
        """Ask the observer for its model summary (first reply wins)."""
        return self._query(keys.OBSERVER_MODEL, timeout_s)

    def send_control(self, vehicle: str, command: dict[str, Any], timeout_s: float) -> ControlReply:
        """Send ``command`` (already validated) to the vehicle's control queryable."""
        key = keys.sim_control(vehicle)
        logger.info("sending %s to %s", json.dumps(command)[:200], key)
        return self._query(key, timeout_s, command)
