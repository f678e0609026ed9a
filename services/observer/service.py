"""The stateless observer service (``rotorstate observer``): one Estimate per Measurement on Zenoh.

It subscribes a key expression (default ``rotorstate/*/measurements``) and answers every
sample on ``rotorstate/<vehicle>/measurements``:

* a valid Measurement (:func:`services.observer.validation.validate_measurement`) gives one
  :class:`~services.contract.messages.Estimate` on ``rotorstate/<vehicle>/estimates`` with the
  measurement's ``vehicle``, ``seq`` and ``t_s``, the outputs, sigmas and flags of
  :func:`services.observer.runtime.observe` for that sample alone, and ``model`` = the model id.
  The model is the one of the airframe the measurement names
  (:class:`~services.observer.catalogue.ModelCatalogue`: ``<airframe>.json`` among the models,
  the default model for a measurement without airframe), or the one model given; a measurement
  no model may answer gets an Error ``unknown_airframe`` or ``airframe_mismatch``;
* anything else gives one :class:`~services.contract.messages.Error` (``vehicle`` = the
  service's name, ``error`` one of :data:`~services.observer.validation.ERROR_KINDS`) on
  ``rotorstate/<vehicle>/errors``, or on ``rotorstate/<name>/errors`` when the key names no
  vehicle. A sample whose outputs come out non-finite is answered by an Error
  ``invalid_input`` (an Estimate cannot carry NaN).

Samples on other keys (truth, estimates, status ... when ``--key`` is broad) are counted as
``ignored`` and not answered, so the service never answers its own output. With a
:class:`~services.observer.shards.Shard` other than ``0/1`` the instance answers only the
vehicles of its shard (the others' samples are counted as ``other_shard``). The seq of every
vehicle's measurements is followed (:class:`~services.transport.gaps.SeqGaps`): what a vehicle
skipped is counted (``measurements_missed``) and logged, the answers stay stateless.

Design: there is no Python callback at all. The subscriber delivers into a Zenoh FIFO channel
(queued by Zenoh without taking the GIL, :data:`DEFAULT_CHANNEL_CAPACITY` samples; when it
is full Zenoh waits, and with congestion control BLOCK the publisher slows down: no sample is
dropped). One worker thread takes what arrived together (up to
:attr:`ObserverSettings.max_batch` samples), validates each one and runs the valid ones
through one vectorised :func:`observe` call: each sample still stands alone (``observe`` is
elementwise), so a batch gives exactly the numbers of per-sample calls, and nothing is kept
between samples. A Python callback plus queue was measured first: its callback needs the GIL
for every sample while the worker holds it, and throughput fell to a quarter of the bare
echo's. A Status heartbeat on ``rotorstate/<name>/status`` reports the counters
(``received``, ``estimates``, ``errors``, ``errors_<kind>`` per kind, ``ignored``,
``publish_failed``) and, in ``detail``, the model id, the key and the p50/p99 of the
in-process latency (worker dequeue to publish) over the last :data:`LATENCY_WINDOW` samples.
The queryable ``rotorstate/observer/model`` replies with :func:`model_summary`.
"""

from __future__ import annotations

import collections
import contextlib
import logging
import math
import queue
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import numpy as np
import pydantic_core
import zenoh
from pydantic import ValidationError

from services.contract.messages import Error, Estimate, Measurement, wire_header
from services.observer.catalogue import ModelCatalogue, NoModelError
from services.observer.model import KNOT_M_S, ObserverModel, unit_of
from services.observer.model_file import DEFAULT_MODEL_PATH, load_model
from services.observer.runtime import ESTIMATE_VALUE_NAMES, Estimates, observe
from services.observer.shards import Shard
from services.observer.single import kernel_state, observe_one, prepare_in_background
from services.observer.validation import (
    DEFAULT_MAX_PAYLOAD_BYTES,
    ERROR_KINDS,
    KEY_IGNORED,
    Limits,
    Rejection,
    check_limits,
    classify_key,
    extra_limits,
    limits_for_model,
    too_large,
    validate_measurement,
)
from services.transport import keys
from services.transport.config import TransportSettings
from services.transport.gaps import SeqGaps
from services.transport.heartbeat import Heartbeat
from services.transport.publish import encode, json_publisher, put_json
from services.transport.query import serve_json
from services.transport.session import open_session

__all__ = [
    "DEFAULT_CHANNEL_CAPACITY",
    "DEFAULT_MAX_BATCH",
    "SERVICE_KIND",
    "ObserverCore",
    "ObserverSettings",
    "ObserverWorker",
    "Outgoing",
    "QueueSource",
    "Received",
    "SampleSource",
    "SourceClosedError",
    "ZenohSource",
    "estimate_json",
    "model_summary",
    "run_observer",
]

logger = logging.getLogger(__name__)

SERVICE_KIND = "observer"
"""``service`` field of the observer's Status and Error messages."""
DEFAULT_MAX_BATCH = 1024
"""Most samples run through one ``observe`` call."""
DEFAULT_CHANNEL_CAPACITY = 16384
"""Samples the subscriber's FIFO channel holds; when it is full Zenoh waits (no sample is lost)."""
LATENCY_WINDOW = 2048
"""Samples over which the heartbeat's latency percentiles are taken."""
MAX_CACHED_PUBLISHERS = 1024
"""Output keys that get a declared publisher; further keys are put through the session."""
SINGLE_MAX = 128
"""Batches of at most this many valid samples are answered one sample at a time (the compiled
:func:`~services.observer.single.observe_one`); larger ones by the vectorised ``observe``
(whose cost per call hardly depends on the number of samples). With the compiled kernel the
one-sample path cost no more per sample than ``observe`` up to batches of 256 and more at 1024
(``ObserverCore.process``, shipped model; docs/benchmarks.md, "One compiled call per sample")."""
_MAX_SOURCE_KEY = 512
_MAX_CACHED_ROUTES = 4096
_STOP = object()
_ESTIMATE_HEADER = wire_header(Estimate)
_OTHER_SHARD = "other_shard"
BEHIND_LOG_EVERY_S = 10.0
"""Shortest interval between two "observer is behind" warnings [s]."""


@dataclass(frozen=True)
class ObserverSettings:
    """What ``rotorstate observer`` was asked to do.

    Attributes:
        model_path: Observer model JSON file.
        key: Key expression subscribed (``rotorstate/*/measurements``, or explicit vehicle keys).
        name: Service instance name (status key ``rotorstate/<name>/status``).
        status_period_s: Heartbeat period [s].
        max_batch: Most samples per ``observe`` call.
        channel_capacity: Samples the subscriber's FIFO channel holds.
        max_payload_bytes: Largest payload parsed [B].
        shard: The vehicles this instance answers (:mod:`services.observer.shards`).
        models_dir: Choose each measurement's model by the airframe it names, from this
            directory (:meth:`ModelCatalogue.by_airframe`; ``model_path`` is then unused);
            None: the one model of ``model_path`` answers every measurement.
    """

    model_path: Path = DEFAULT_MODEL_PATH
    key: str = keys.ALL_MEASUREMENTS
    name: str = "observer"
    status_period_s: float = 1.0
    max_batch: int = DEFAULT_MAX_BATCH
    channel_capacity: int = DEFAULT_CHANNEL_CAPACITY
    max_payload_bytes: int = DEFAULT_MAX_PAYLOAD_BYTES
    shard: Shard = field(default_factory=Shard)
    models_dir: Path | None = None


class Received(NamedTuple):
    """One queued sample (a named tuple: one is built per sample, in the worker's hot path).

    Attributes:
        key: Key it came on.
        payload: Its bytes, or None when it was larger than the payload limit (not copied).
        size: Payload size [B].
        received_ns: Monotonic time the worker took it [ns].
        deleted: A DELETE sample (no payload; ignored).
    """

    key: str
    payload: bytes | None
    size: int
    received_ns: int
    deleted: bool = False


class Outgoing(NamedTuple):
    """What the service publishes for one sample (``key`` None: ignored, nothing published).

    Attributes:
        key: Output key, or None.
        payload: JSON bytes of the Estimate or Error.
        error: Error kind, or None for an Estimate (or an ignored sample).
        received_ns: The sample's monotonic receive time [ns].
        other_shard: The sample's vehicle belongs to another instance's shard (not answered).
    """

    key: str | None
    payload: bytes
    error: str | None
    received_ns: int
    other_shard: bool = False


def estimate_json(
    vehicle: str,
    seq: int,
    t_s: float,
    values: Mapping[str, float | None],
    sigma: Mapping[str, float | None],
    flags: Sequence[str],
    model_id: str,
) -> bytes:
    """Wire bytes of an Estimate, serialised from a plain dict (about 5 times faster than the model).

    The result parses to exactly what ``encode(Estimate(...))`` gives for the same values
    (tested), fields in the same order. The caller guarantees what the model would check: a
    valid vehicle name (it came through Measurement validation), ``seq >= 0``, finite values,
    finite non-negative sigmas or None, flags from
    :data:`~services.contract.messages.ESTIMATE_FLAGS`. Floats are written in their shortest
    round-trip form, as pydantic writes them.
    """
    message = {
        **_ESTIMATE_HEADER,
        "vehicle": vehicle,
        "seq": seq,
        "t_s": t_s,
        **{name: values[name] for name in ESTIMATE_VALUE_NAMES},
        "sigma": {name: sigma[name] for name in ESTIMATE_VALUE_NAMES},
        "flags": list(flags),
        "model": model_id,
    }
    return pydantic_core.to_json(message)


def _clip_key(key: str) -> str:
    return key if len(key) <= _MAX_SOURCE_KEY else key[: _MAX_SOURCE_KEY - 3] + "..."


class ObserverCore:
    """The observer's answers, without Zenoh: samples in, Estimate/Error payloads out.

    Args:
        model: Observer model.
        name: Service instance name (the ``vehicle`` of its Error messages).
        limits: Payload limits (default: :func:`limits_for_model`).
        clock: Service clock for the ``t_s`` of Error messages (Unix time [s]).
        shard: The vehicles answered; samples of other vehicles are left to their instances
            (a key naming no vehicle is reported by shard 0 only).

    The answers keep no state. The Error ``seq`` counter numbers the Errors this instance
    publishes, and :attr:`gaps` counts the measurements each vehicle's seq skipped (monitoring
    only: a lost measurement is reported, it changes no estimate).
    """

    def __init__(
        self,
        model: ObserverModel,
        name: str = "observer",
        limits: Limits | None = None,
        clock: Callable[[], float] = time.time,
        shard: Shard | None = None,
        *,
        catalogue: ModelCatalogue | None = None,
    ) -> None:
        self.model = model
        self.catalogue = catalogue if catalogue is not None else ModelCatalogue.single(model)
        self.shard = shard if shard is not None else Shard()
        self.gaps = SeqGaps("measurements")
        self.name = keys.check_name(name)
        self.limits = limits if limits is not None else limits_for_model(model)
        # Every payload is validated before its model is known: against the one model's limits,
        # or, when the model follows the airframe, the contract's physical ranges; then against
        # what its model asks beyond them (_extra).
        per_airframe = self.catalogue.per_airframe
        self._checked = (
            Limits(max_payload_bytes=self.limits.max_payload_bytes) if per_airframe else self.limits
        )
        self._extra: dict[int, tuple[ObserverModel, Limits | None]] = {}
        self._clock = clock
        self._error_seq = 0
        self._routes: dict[str, tuple[str, str | None]] = {}
        self._estimate_keys: dict[str, str] = {}

    def error(self, vehicle: str | None, source_key: str, rejection: Rejection, received_ns: int) -> Outgoing:
        """The Error answering a rejected sample (on the vehicle's errors key, else the service's)."""
        message = Error(
            vehicle=self.name,
            seq=self._error_seq,
            t_s=self._clock(),
            service=SERVICE_KIND,
            source_key=_clip_key(source_key) or "?",
            error=rejection.kind,
            detail=rejection.detail,
            offending_seq=rejection.seq,
        )
        self._error_seq += 1
        return Outgoing(keys.errors(vehicle or self.name), encode(message), rejection.kind, received_ns)

    def _unusable(self, m: Measurement, est: Estimates, j: int, received_ns: int, model_id: str) -> Outgoing:
        """The invalid_input Error of sample ``j`` whose outputs an Estimate cannot carry."""
        bad = [name for name, column in est.values.items() if not math.isfinite(column[j])]
        bad += [f"sigma.{name}" for name, column in est.sigma.items() if not column[j] >= 0]
        listed = ", ".join(bad) or "outputs"
        detail = f"model {model_id} gives non-finite {listed} for this measurement"
        rejection = Rejection("invalid_input", detail, None, m.seq)
        return self.error(m.vehicle, keys.measurements(m.vehicle), rejection, received_ns)

    def _estimates_key(self, vehicle: str) -> str:
        key = self._estimate_keys.get(vehicle)
        if key is None:
            key = keys.estimates(vehicle)
            if len(self._estimate_keys) < _MAX_CACHED_ROUTES:
                self._estimate_keys[vehicle] = key
        return key

    def _route(self, key: str) -> tuple[str, str | None]:
        route = self._routes.get(key)
        if route is None:
            route = classify_key(key)
            kind, vehicle = route
            if kind == "measurement" and vehicle is not None and not self.shard.owns(vehicle):
                route = (_OTHER_SHARD, vehicle)
            elif kind == "invalid_key" and self.shard.index != 0:
                route = (_OTHER_SHARD, None)
            if len(self._routes) < _MAX_CACHED_ROUTES:
                self._routes[key] = route
        return route

    def _extra_limits(self, model: ObserverModel) -> Limits | None:
        """What ``model`` asks of a measurement beyond :attr:`_checked` (cached per model)."""
        known = self._extra.get(id(model))
        if known is None:
            own = (
                self.limits if model is self.model else limits_for_model(model, self.limits.max_payload_bytes)
            )
            known = self._extra[id(model)] = (model, extra_limits(own, self._checked))
        return known[1]

    def _model_for(self, m: Measurement) -> ObserverModel | Rejection:
        """The model answering ``m`` (its airframe's), or the rejection saying why none may."""
        try:
            model = self.catalogue.choose(m.airframe)
        except NoModelError as exc:
            return Rejection(exc.kind, exc.detail, "airframe", m.seq)
        extra = self._extra_limits(model)
        rejection = check_limits(m, extra) if extra is not None else None
        return model if rejection is None else rejection

    def process(self, batch: Sequence[Received]) -> list[Outgoing]:
        """Answer each sample of ``batch`` (in order; ignored samples get ``key=None``); never raises."""
        out: list[Outgoing | None] = [None] * len(batch)
        valid: list[tuple[int, Measurement, ObserverModel]] = []
        for i, item in enumerate(batch):
            try:
                route, vehicle = self._route(item.key)
                if route == KEY_IGNORED or item.deleted:
                    out[i] = Outgoing(None, b"", None, item.received_ns)
                    continue
                if route == _OTHER_SHARD:
                    out[i] = Outgoing(None, b"", None, item.received_ns, other_shard=True)
                    continue
                if route == "invalid_key":
                    detail = f"key {_clip_key(item.key)!r} is not rotorstate/<vehicle>/measurements"
                    out[i] = self.error(None, item.key, Rejection("invalid_key", detail), item.received_ns)
                    continue
                if item.payload is None:
                    out[i] = self.error(
                        vehicle, item.key, too_large(item.size, self.limits), item.received_ns
                    )
                    continue
                result = validate_measurement(item.payload, vehicle, self._checked)
                if isinstance(result, Rejection):
                    if result.seq is not None and vehicle is not None:
                        self.gaps.see(vehicle, result.seq)
                    out[i] = self.error(vehicle, item.key, result, item.received_ns)
                    continue
                self.gaps.see(result.vehicle, result.seq)
                model = self._model_for(result)
                if isinstance(model, Rejection):
                    out[i] = self.error(vehicle, item.key, model, item.received_ns)
                else:
                    valid.append((i, result, model))
            except Exception as exc:  # never raise into the worker
                out[i] = self._internal(item, exc)
        if valid:
            self._observe(batch, valid, out)
        return [o if o is not None else self._internal(batch[i], None) for i, o in enumerate(out)]

    def _observe(
        self,
        batch: Sequence[Received],
        valid: list[tuple[int, Measurement, ObserverModel]],
        out: list[Outgoing | None],
    ) -> None:
        """Answer the valid samples, each with its model (one ``observe`` call per model)."""
        groups: dict[int, tuple[ObserverModel, list[tuple[int, Measurement]]]] = {}
        for i, m, model in valid:
            groups.setdefault(id(model), (model, []))[1].append((i, m))
        for model, samples in groups.values():
            self._observe_with(model, batch, samples, out)

    def _observe_with(
        self,
        model: ObserverModel,
        batch: Sequence[Received],
        valid: list[tuple[int, Measurement]],
        out: list[Outgoing | None],
    ) -> None:
        if len(valid) <= SINGLE_MAX:
            valid = self._observe_singly(model, batch, valid, out)
            if not valid:
                return
        inputs = model.required_inputs
        try:
            # One (n, n_inputs) array whatever fields the model reads (validation guarantees
            # that a field it needs is present); its columns go to observe.
            table = np.array([[m.__dict__[name] for name in inputs] for _, m in valid], dtype=np.float64)
            columns = dict(zip(inputs, table.T, strict=True))
            with np.errstate(over="ignore", invalid="ignore"):  # overflows become invalid_input Errors
                est = observe(model, columns)
        except Exception as exc:
            logger.exception("observe failed on a batch of %d samples", len(valid))
            for i, _ in valid:
                out[i] = self._internal(batch[i], exc)
            return
        names = list(est.values)
        values = np.array(list(est.values.values()))  # (n_outputs, n)
        sigmas = np.array(list(est.sigma.values()))
        usable = np.isfinite(values).all(axis=0) & np.isfinite(sigmas).all(axis=0)
        usable &= (sigmas >= 0).all(axis=0) & ~est.invalid_input
        value_rows, sigma_rows = values.tolist(), sigmas.tolist()
        no_beta = "beta_rad" not in est.values  # a model without beta: null on the wire
        flags = est.flag_tuples()
        model_id = model.model_id
        for j, (i, m) in enumerate(valid):
            received_ns = batch[i].received_ns
            try:
                if not usable[j]:
                    out[i] = self._unusable(m, est, j, received_ns, model_id)
                    continue
                value = {name: row[j] for name, row in zip(names, value_rows, strict=True)}
                sigma = {name: row[j] for name, row in zip(names, sigma_rows, strict=True)}
                if no_beta:
                    value["beta_rad"] = sigma["beta_rad"] = None
                payload = estimate_json(m.vehicle, m.seq, m.t_s, value, sigma, flags[j], model_id)
                out[i] = Outgoing(self._estimates_key(m.vehicle), payload, None, received_ns)
            except (ValidationError, ValueError, TypeError) as exc:
                out[i] = self._internal(batch[i], exc)

    def _observe_singly(
        self,
        model: ObserverModel,
        batch: Sequence[Received],
        valid: list[tuple[int, Measurement]],
        out: list[Outgoing | None],
    ) -> list[tuple[int, Measurement]]:
        """Answer a few samples one by one with Python floats (:mod:`services.observer.single`);
        return those it leaves to the vectorised path (an invalid input, a non-finite result)."""
        rest: list[tuple[int, Measurement]] = []
        model_id = model.model_id
        for i, m in valid:
            try:
                one = observe_one(model, m.__dict__)
                if one is None:
                    rest.append((i, m))
                    continue
                values, sigma = one.values, one.sigma
                if "beta_rad" not in values:  # a model without beta: null on the wire
                    values["beta_rad"] = sigma["beta_rad"] = None  # type: ignore[assignment]
                payload = estimate_json(m.vehicle, m.seq, m.t_s, values, sigma, one.flags, model_id)
                out[i] = Outgoing(self._estimates_key(m.vehicle), payload, None, batch[i].received_ns)
            except Exception as exc:
                out[i] = self._internal(batch[i], exc)
        return rest

    def _internal(self, item: Received, exc: BaseException | None) -> Outgoing:
        _route, vehicle = self._route(item.key)
        detail = "internal error answering this sample"
        if exc is not None:
            detail = f"{detail}: {type(exc).__name__}: {exc}"[:400]
        try:
            return self.error(vehicle, item.key, Rejection("internal_error", detail), item.received_ns)
        except Exception:  # even the Error could not be built (e.g. a key that is no Error field)
            logger.exception("cannot report an internal error for key %r", item.key[:80])
            return Outgoing(None, b"", "internal_error", item.received_ns)


@dataclass
class _Counts:
    received: int = 0
    estimates: int = 0
    errors: int = 0
    ignored: int = 0
    other_shard: int = 0
    publish_failed: int = 0
    full_batches: int = 0
    by_kind: dict[str, int] = field(default_factory=lambda: dict.fromkeys(ERROR_KINDS, 0))


class SourceClosedError(Exception):
    """The sample source is closed and empty: the worker ends."""


class SampleSource(Protocol):
    """Where the worker takes its samples from (a Zenoh FIFO channel, or a queue in tests)."""

    def recv(self) -> Received:
        """Block until a sample arrives; raise :class:`SourceClosedError` once closed and empty."""
        ...

    def try_recv(self) -> Received | None:
        """A sample if one is waiting, else None."""
        ...


class ZenohSource:
    """The FIFO channel of a Zenoh subscriber as a :class:`SampleSource`.

    Zenoh queues the samples in the channel without calling Python (no GIL taken per sample);
    a full channel makes Zenoh wait, which with congestion control BLOCK slows the publisher
    down instead of losing samples. Undeclaring the subscriber closes the channel: the samples
    already queued are still delivered, then :meth:`recv` raises :class:`SourceClosedError`.
    """

    def __init__(self, handler: Any, max_payload_bytes: int) -> None:
        self._handler = handler
        self._max_payload = max_payload_bytes

    def _convert(self, sample: zenoh.Sample) -> Received:
        now = time.monotonic_ns()
        key = str(sample.key_expr)
        if sample.kind != zenoh.SampleKind.PUT:  # a DELETE carries no measurement
            return Received(key, None, 0, now, deleted=True)
        payload = sample.payload
        size = len(payload)
        return Received(key, payload.to_bytes() if size <= self._max_payload else None, size, now)

    def recv(self) -> Received:
        try:
            sample = self._handler.recv()
        except zenoh.ZError as exc:
            raise SourceClosedError(str(exc)) from None
        return self._convert(sample)

    def try_recv(self) -> Received | None:
        try:
            sample = self._handler.try_recv()
        except zenoh.ZError:  # closed
            return None
        return None if sample is None else self._convert(sample)


class QueueSource:
    """A :class:`SampleSource` fed by :meth:`put` (tests, benchmarks); :meth:`close` ends it."""

    def __init__(self) -> None:
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()

    def put(self, key: str, payload: bytes | None, *, size: int | None = None) -> None:
        """Queue one sample (``payload`` None with ``size``: a sample over the payload limit)."""
        length = len(payload) if payload is not None else int(size or 0)
        self._queue.put(Received(key, payload, length, time.monotonic_ns()))

    def close(self) -> None:
        """End the source after the samples already queued."""
        self._queue.put(_STOP)

    def recv(self) -> Received:
        item = self._queue.get()
        if item is _STOP:
            self._queue.put(_STOP)
            raise SourceClosedError("closed")
        return item

    def try_recv(self) -> Received | None:
        try:
            item = self._queue.get_nowait()
        except queue.Empty:
            return None
        if item is _STOP:
            self._queue.put(_STOP)
            return None
        return item


class ObserverWorker:
    """The worker thread: takes what arrived together from a :class:`SampleSource`, answers, publishes.

    Args:
        core: Produces the answers.
        source: Where samples come from.
        publish: ``publish(key, payload)`` puts one message (called from the worker thread).
        max_batch: Most samples per ``observe`` call.

    The thread ends when the source is closed and drained (:meth:`join`).
    """

    def __init__(
        self,
        core: ObserverCore,
        source: SampleSource,
        publish: Callable[[str, bytes], None],
        *,
        max_batch: int = DEFAULT_MAX_BATCH,
    ) -> None:
        if max_batch < 1:
            raise ValueError(f"max_batch must be >= 1, got {max_batch}")
        self.core = core
        self.source = source
        self._publish = publish
        self.max_batch = max_batch
        self._lock = threading.Lock()
        self._counts = _Counts()
        self._latency_ns: collections.deque[int] = collections.deque(maxlen=LATENCY_WINDOW)
        self._thread = threading.Thread(target=self._run, name="observer-worker", daemon=True)
        self._behind_logged_at = -math.inf
        self.error: BaseException | None = None

    def _run(self) -> None:
        recv, try_recv = self.source.recv, self.source.try_recv
        try:
            while True:
                try:
                    batch = [recv()]
                except SourceClosedError:
                    return
                while len(batch) < self.max_batch:
                    item = try_recv()
                    if item is None:
                        break
                    batch.append(item)
                if len(batch) == self.max_batch:
                    self._behind()
                self._handle(batch)
        except BaseException as exc:
            self.error = exc
            logger.exception("observer worker failed")

    def _behind(self) -> None:
        """A full batch: samples arrive faster than they are answered (count; warn now and then)."""
        with self._lock:
            self._counts.full_batches += 1
            full = self._counts.full_batches
        now = time.monotonic()
        if now - self._behind_logged_at >= BEHIND_LOG_EVERY_S:
            self._behind_logged_at = now
            logger.warning(
                "observer is behind: %d samples were waiting (a full batch; %d so far). Nothing is "
                "dropped: the channel holds them and, once full, Zenoh slows the publishers down",
                self.max_batch,
                full,
            )

    def _handle(self, batch: list[Received]) -> None:
        answers = self.core.process(batch)
        failed = ignored = other = estimates = 0
        kinds: list[str] = []
        done: list[int] = []
        for answer in answers:
            if answer.key is None:  # ignored, or an internal error that could not be reported
                if answer.other_shard:
                    other += 1
                elif answer.error is None:
                    ignored += 1
                else:
                    kinds.append(answer.error)
                continue
            try:
                self._publish(answer.key, answer.payload)
            except Exception as exc:  # zenoh.ZError, or a closed session during shutdown
                failed += 1
                logger.warning("cannot publish on %s: %s", answer.key, exc)
            if answer.error is None:
                estimates += 1
            else:
                kinds.append(answer.error)
            done.append(answer.received_ns)
        now = time.monotonic_ns()
        self._latency_ns.extend(now - t for t in done)
        with self._lock:
            c = self._counts
            c.received += len(batch)
            c.estimates += estimates
            c.errors += len(kinds)
            c.ignored += ignored
            c.other_shard += other
            c.publish_failed += failed
            for kind in kinds:
                c.by_kind[kind] = c.by_kind.get(kind, 0) + 1

    def start(self) -> ObserverWorker:
        """Start the worker thread."""
        self._thread.start()
        return self

    def join(self, timeout_s: float | None = 10.0) -> None:
        """Wait for the thread to end (close the source first)."""
        self._thread.join(timeout_s)

    def is_alive(self) -> bool:
        """True while the worker thread runs."""
        return self._thread.is_alive()

    def counters(self) -> dict[str, int]:
        """Status counters: received, estimates, errors, errors_<kind>, ignored, other_shard,
        publish_failed, full_batches and the measurement seq gaps (``measurements_missed`` ...)."""
        with self._lock:
            c = self._counts
            out = {
                "received": c.received,
                "estimates": c.estimates,
                "errors": c.errors,
                "ignored": c.ignored,
                "other_shard": c.other_shard,
                "publish_failed": c.publish_failed,
                "full_batches": c.full_batches,
            }
            out.update({f"errors_{kind}": n for kind, n in c.by_kind.items()})
        out.update(self.core.gaps.counters())
        return out

    def latency_us(self) -> tuple[float, float] | None:
        """p50 and p99 of dequeue-to-publish [us] over the last :data:`LATENCY_WINDOW` samples."""
        values = list(self._latency_ns)
        if not values:
            return None
        p50, p99 = np.percentile(np.array(values, dtype=np.float64), [50, 99]) / 1e3
        return float(p50), float(p99)


def model_summary(model: ObserverModel, *, name: str, key: str, limits: Limits) -> dict[str, Any]:
    """Reply of the ``rotorstate/observer/model`` queryable: what this instance runs.

    Keys: ``service``, ``name``, ``key`` (subscribed), ``model_id``, ``measurement_set``,
    ``measurements`` and ``outputs`` (``{"name", "unit"}``), ``estimate_outputs`` (Estimate
    fields filled), ``derived_outputs``, ``nodes_kn``, ``band_kn``, ``airframe``,
    ``provenance`` (software, campaigns, exclude_segments, number of flights and samples,
    flight names) and ``limits`` (:meth:`Limits.describe`).
    """
    estimate_outputs = [*model.outputs, "alpha_fus_rad", "mu"]
    return {
        "service": SERVICE_KIND,
        "name": name,
        "key": key,
        "model_id": model.model_id,
        "measurement_set": model.measurement_set,
        "measurements": [{"name": m, "unit": unit_of(m)} for m in model.measurements],
        "outputs": [{"name": o, "unit": unit_of(o)} for o in model.outputs],
        "estimate_outputs": [n for n in ESTIMATE_VALUE_NAMES if n in estimate_outputs],
        "derived_outputs": {
            "alpha_fus_rad": "alpha_tpp_rad + shaft_tilt_fwd_rad - a1s_rad (paper eq. 6)",
            "mu": "airspeed_m_s / rotor_tip_speed_m_s",
        },
        "nodes_kn": [float(v) for v in model.node_airspeed_kn],
        "band_kn": float(model.band_m_s / KNOT_M_S),
        "airframe": {
            "name": model.airframe,
            "rotor_tip_speed_m_s": model.tip_speed_m_s,
            "rotor_radius_m": model.rotor_radius_m,
            "shaft_tilt_fwd_rad": model.shaft_tilt_fwd_rad,
        },
        "provenance": {
            "software": model.provenance.software,
            "campaigns": list(model.provenance.campaigns),
            "exclude_segments": list(model.provenance.exclude_segments),
            "flights": len(model.provenance.flights),
            "samples": int(sum(f.samples for f in model.provenance.flights)),
            "flight_names": [f.name for f in model.provenance.flights],
        },
        "limits": limits.describe(),
    }


class _Publishers:
    """Declared JSON publishers per output key (a bounded cache)."""

    def __init__(self, session: zenoh.Session, max_cached: int = MAX_CACHED_PUBLISHERS) -> None:
        self._session = session
        self._max = max_cached
        self._cache: dict[str, zenoh.Publisher] = {}

    def put(self, key: str, payload: bytes) -> None:
        publisher = self._cache.get(key)
        if publisher is None:
            if len(self._cache) >= self._max:
                put_json(self._session, payload, key)
                return
            publisher = self._cache[key] = json_publisher(self._session, key)
        publisher.put(payload)

    def close(self) -> None:
        for publisher in self._cache.values():
            with contextlib.suppress(zenoh.ZError):
                publisher.undeclare()
        self._cache.clear()


def run_observer(
    settings: ObserverSettings,
    transport: TransportSettings | zenoh.Config | None = None,
    *,
    model: ObserverModel | None = None,
    handle_signals: bool = True,
) -> dict[str, int]:
    """Run the observer service until SIGTERM/SIGINT; return the final counters.

    Args:
        settings: Service settings.
        transport: Zenoh settings (default: the embedded default mesh).
        model: The model (default: loaded from ``settings.model_path``); with
            ``settings.models_dir``, the model of measurements that name no airframe (default:
            the directory's ``default.json``, else the shipped one).
        handle_signals: Install the SIGTERM/SIGINT handlers (main thread only).

    Raises:
        services.observer.model_file.ModelFileError: The model file cannot be loaded.
        services.transport.config.TransportConfigError: The session cannot open.
        RuntimeError: The worker thread died (a bug; logged).
    """
    if settings.models_dir is not None:
        catalogue = ModelCatalogue.by_airframe(settings.models_dir, model)
        model = catalogue.default
    else:
        model = model if model is not None else load_model(settings.model_path)
        catalogue = ModelCatalogue.single(model)
    limits = limits_for_model(model, settings.max_payload_bytes)
    core = ObserverCore(model, settings.name, limits, shard=settings.shard, catalogue=catalogue)
    summary = model_summary(model, name=settings.name, key=settings.key, limits=limits)
    with open_session(transport, handle_signals=handle_signals) as live:
        publishers = _Publishers(live.session)
        subscriber = live.session.declare_subscriber(
            settings.key, zenoh.handlers.FifoChannel(settings.channel_capacity)
        )
        source = ZenohSource(subscriber.handler, limits.max_payload_bytes)
        worker = ObserverWorker(core, source, publishers.put, max_batch=settings.max_batch)

        def detail() -> dict[str, str | int | float]:
            out: dict[str, str | int | float] = {
                "model": model.model_id,
                "key": settings.key,
                "shard": str(settings.shard),
                "channel_capacity": settings.channel_capacity,
                "kernel": kernel_state(),
            }
            gap = core.gaps.last_gap()
            if gap:
                out["last_gap"] = gap
            if catalogue.per_airframe:  # the models answering so far, by airframe
                out["models"] = ",".join(f"{a}={m}" for a, m in catalogue.loaded().items())
            latency = worker.latency_us()
            if latency is not None:
                out["latency_p50_us"], out["latency_p99_us"] = latency
            return out

        heartbeat = Heartbeat(
            live.session,
            settings.name,
            SERVICE_KIND,
            period_s=settings.status_period_s,
            counters=worker.counters,
            detail=detail,
        )
        worker.start()
        prepare_in_background((model,))  # the compiled one-sample path; observe answers meanwhile
        queryable = serve_json(live.session, keys.OBSERVER_MODEL, lambda _request: summary)
        try:
            heartbeat.start()
            heartbeat.set_state("running")
            logger.info(
                "observer %s: model %s%s on %s, shard %s",
                settings.name,
                model.model_id,
                f" (else each airframe's from {settings.models_dir})" if catalogue.per_airframe else "",
                settings.key,
                settings.shard,
            )
            while not live.shutdown.wait(0.5):
                if not worker.is_alive():
                    raise RuntimeError(f"observer worker died: {worker.error}")
            logger.info("stopping (%s)", live.shutdown.reason)
            heartbeat.set_state("stopping")
        finally:
            subscriber.undeclare()  # closes the channel: the worker answers what is queued, then ends
            worker.join()
            heartbeat.stop()
            with contextlib.suppress(zenoh.ZError):
                queryable.undeclare()
            publishers.close()
    counters = worker.counters()
    logger.info("observer %s done: %s", settings.name, counters)
    return counters
