"""The dashboard's Zenoh feed with real sessions on loopback (free ports): subscriptions, bad input,
queries to the simulator and observer queryables, and reconnection when the peer comes back.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh
from dashboard_helpers import error, estimate, measurement, status, truth

from dashboard.feed import ZenohFeed
from dashboard.store import LiveStore
from dashboard.traffic import SYNTHETIC_MODEL, TrafficPublisher, load_samples
from services.flights.flightfile import MEASUREMENT_COLUMNS, TRUTH_COLUMNS, write_flight
from services.transport import keys
from services.transport.config import free_tcp_port, loopback_endpoint, session_config
from services.transport.process import wait_until
from services.transport.publish import JSON_ENCODING, encode, json_publisher, wait_for_subscribers
from services.transport.query import RequestError, serve_json


@pytest.fixture
def endpoint() -> str:
    return loopback_endpoint(free_tcp_port())


@pytest.fixture
def hub(endpoint: str) -> Iterator[zenoh.Session]:
    """The publishing side: a peer listening on the test's endpoint."""
    session = zenoh.open(session_config("peer", listen=[endpoint]))
    try:
        yield session
    finally:
        session.close()


@pytest.fixture
def feed(endpoint: str, hub: zenoh.Session) -> Iterator[tuple[ZenohFeed, LiveStore]]:
    """The dashboard side: a peer connecting to the hub, its feed started."""
    session = zenoh.open(session_config("peer", connect=[endpoint]))
    store = LiveStore()
    live = ZenohFeed(session, store).start()
    try:
        yield live, store
    finally:
        live.close()
        session.close()


def _flight_file(tmp_path: Path, n: int = 30) -> Path:
    seq = np.arange(n)
    columns: dict[str, Any] = {"seq": seq, "t_s": 0.02 * seq}
    for name in (*MEASUREMENT_COLUMNS, *TRUTH_COLUMNS):
        if name not in columns and name != "segment":
            columns[name] = 1.0 + 0.001 * seq
    columns["state.x_n_m"] = 0.6 * seq
    columns["segment"] = np.array(["descent"] * n)
    path = tmp_path / "flight.mcap"
    write_flight(path, "sim1", columns, metadata={"maneuver": "test"})
    return path


def test_feed_stores_what_is_published(
    tmp_path: Path, hub: zenoh.Session, feed: tuple[ZenohFeed, LiveStore]
) -> None:
    live, store = feed
    publisher = TrafficPublisher(hub, load_samples(_flight_file(tmp_path)), ["heli1", "heli2"], rate_hz=200.0)
    assert publisher.wait_for_subscribers(10.0)
    for seq in range(40):  # more than one loop of the 30-sample flight
        publisher.publish(seq)

    def all_in() -> bool:
        vehicles = store.vehicles()
        return len(vehicles) == 2 and all(
            {c for k, c in v["counts"].items() if k != "noise"} == {40} for v in vehicles
        )

    assert wait_until(all_in, 10)
    latest = store.latest("heli2")
    assert latest is not None
    assert latest["measurement"]["seq"] == 39 and latest["truth"]["seq"] == 39
    assert latest["estimate"]["model"] == SYNTHETIC_MODEL
    assert latest["truth"]["t_s"] == pytest.approx(39 * 0.02)  # t_s goes on across loops
    snap = store.snapshot("heli1", span_s=60.0, max_points=100)
    assert snap is not None and snap.restarts == 0 and snap.pairs["alpha_tpp_rad"] == 40
    assert live.invalid == 0


def test_bad_payloads_are_counted_and_dropped(hub: zenoh.Session, feed: tuple[ZenohFeed, LiveStore]) -> None:
    live, store = feed
    key = keys.measurements("heli1")
    pub = json_publisher(hub, key)
    assert wait_for_subscribers(pub, 10.0)
    pub.put(b"{not json")
    pub.put(json.dumps({"vehicle": "heli1", "seq": 0}).encode())
    pub.put(encode(measurement("heli7", 0)))  # names another vehicle than its key
    pub.put(b"\xff\xfe")
    pub.put(encode(measurement("heli1", 1)))
    hub.put(keys.status("observer"), encode(status("observer", "observer")), encoding=JSON_ENCODING)
    assert wait_until(lambda: store.latest("heli1") is not None and live.invalid == 4, 10)
    assert store.invalid_counts() == {"measurements": 4}
    assert store.vehicle_names() == ["heli1"]
    assert wait_until(lambda: store.service_health("observer").state == "running", 10)


def test_the_observers_errors_count_against_the_vehicle_whose_input_they_reject(
    hub: zenoh.Session, feed: tuple[ZenohFeed, LiveStore]
) -> None:
    """issue 10: every observer Error was dropped as invalid (its ``vehicle`` is "observer", its
    key the vehicle's), so the per-vehicle error counts always showed 0."""
    live, store = feed
    pub = json_publisher(hub, keys.errors("heli1"))
    own = json_publisher(hub, keys.errors("observer"))
    other = json_publisher(hub, keys.errors("heli2"))
    assert wait_for_subscribers([pub, own, other], 10.0)
    json_publisher(hub, keys.measurements("heli1")).put(encode(measurement("heli1", 0)))
    pub.put(encode(error("observer", keys.measurements("heli1"), seq=0)))
    pub.put(encode(error("observer", keys.measurements("heli1"), seq=1)))
    own.put(encode(error("observer", "rotorstate/not-a-vehicle-key", seq=2)))  # the service's own key
    other.put(encode(error("observer", keys.measurements("heli1"), seq=3)))  # heli2's key, heli1's input
    assert wait_until(lambda: live.received == 5, 10)
    assert store.invalid_counts() == {"errors": 1}
    (heli1,) = store.vehicles()
    assert heli1["errors"] == 2
    snap = store.snapshot("heli1", span_s=60.0, max_points=10)
    assert snap is not None and snap.last_error is not None and snap.last_error.startswith("observer:")
    assert store.services() == {}


def test_a_seq_beyond_the_contract_is_invalid_not_a_crash(
    hub: zenoh.Session, feed: tuple[ZenohFeed, LiveStore], caplog: pytest.LogCaptureFixture
) -> None:
    """issue 10: a Measurement with seq 2^64 raised OverflowError in the dashboard's history."""
    live, store = feed
    pub = json_publisher(hub, keys.measurements("heli1"))
    assert wait_for_subscribers(pub, 10.0)
    for seq in (2**64, 2**53, -1):
        pub.put(encode(measurement("heli1", 0)).replace(b'"seq":0', b'"seq":%d' % seq))
    pub.put(encode(measurement("heli1", 5)))
    assert wait_until(lambda: store.latest("heli1") is not None and live.received == 4, 10)
    assert live.invalid == 3 and store.invalid_counts() == {"measurements": 3}
    assert "failed to store" not in caplog.text


def test_queries_reach_the_sim_and_observer_queryables(
    hub: zenoh.Session, feed: tuple[ZenohFeed, LiveStore]
) -> None:
    live, _ = feed
    received: list[Any] = []

    def on_control(request: Any) -> dict[str, Any]:
        received.append(request)
        if request["maneuver"]["segments"][0]["speed_kn"] > 100:
            raise RequestError("too fast for this test", "refused")
        return {"ok": True, "detail": "started"}

    control = serve_json(hub, keys.sim_control("heli1"), on_control)
    model = serve_json(hub, keys.OBSERVER_MODEL, lambda _: {"id": "m-7", "nodes": [20, 40]})
    try:
        command = {"maneuver": {"segments": [{"kind": "level", "speed_kn": 60}]}}
        reply = None
        for _ in range(50):  # until the queryable is known to the dashboard's session
            reply = live.send_control("heli1", command, 0.5)
            if reply.answered:
                break
        assert reply is not None and reply.answered and reply.body == {"ok": True, "detail": "started"}
        assert received[-1] == command
        assert live.query_model(2.0).body == {"id": "m-7", "nodes": [20, 40]}
        fast = {"maneuver": {"segments": [{"kind": "level", "speed_kn": 120}]}}
        refused = live.send_control("heli1", fast, 2.0)
        assert refused.is_error and refused.body == {"error": "refused", "detail": "too fast for this test"}
        assert not live.send_control("heli9", command, 0.3).answered  # nobody serves heli9
    finally:
        control.undeclare()
        model.undeclare()


def _latest_estimate_seq(store: LiveStore) -> int | None:
    latest = store.latest("heli1")
    return None if latest is None or latest["estimate"] is None else latest["estimate"]["seq"]


def test_feed_receives_again_when_the_peer_comes_back(endpoint: str) -> None:
    """The dashboard keeps its session; the publishing process dies and a new one listens again."""
    session = zenoh.open(session_config("peer", connect=[endpoint], listen=[loopback_endpoint(0)]))
    store = LiveStore()
    live = ZenohFeed(session, store).start()
    try:
        for round_ in range(2):
            hub = zenoh.open(session_config("peer", listen=[endpoint]))
            try:
                pub = json_publisher(hub, keys.truth("heli1"))
                assert wait_for_subscribers(pub, 20.0), f"round {round_}: the dashboard did not reconnect"
                seq = 100 * round_
                pub.put(encode(truth("heli1", seq)))
                est = json_publisher(hub, keys.estimates("heli1"))
                assert wait_for_subscribers(est, 10.0)
                est.put(encode(estimate("heli1", seq)))
                assert wait_until(lambda s=seq: _latest_estimate_seq(store) == s, 10)
            finally:
                hub.close()
    finally:
        live.close()
        session.close()


class _Sample:
    """What the feed's callback reads of a Zenoh sample."""

    kind = zenoh.SampleKind.PUT

    def __init__(self, key: str, payload: bytes) -> None:
        self.key_expr = key
        self.payload = zenoh.ZBytes(payload)


def test_a_decoder_behind_is_bounded_counted_and_its_high_water_mark_reported() -> None:
    """With the decoding thread not running, the queue fills to ``max_backlog``, then samples are
    dropped and counted; ``backlog_max`` keeps the most that waited at once (it sets the memory
    the queue took, what a soak's RSS step is read against)."""
    feed = ZenohFeed(None, LiveStore(), max_backlog=5)  # type: ignore[arg-type]  # no session: no thread
    payload = encode(measurement("heli1", 1))
    for _ in range(3):
        feed._on_sample(_Sample(keys.measurements("heli1"), payload))
    assert (feed.backlog(), feed.backlog_max, feed.backlog_dropped) == (3, 3, 0)
    for _ in range(4):
        feed._on_sample(_Sample(keys.measurements("heli1"), payload))
    assert (feed.backlog(), feed.backlog_max, feed.backlog_dropped) == (5, 5, 2)
    while feed.backlog():
        feed.handle(*feed._queue.get())
    assert feed.backlog_max == 5 and feed.received == 5
