"""The observer service: one Estimate per valid Measurement, one Error per bad input, never a crash.

In process: :class:`ObserverCore` (answers equal the offline ``observe``, batching changes
nothing, a model without beta publishes null beta, non-finite outputs become Errors, key
routing), :class:`ObserverWorker` (queue bound, counters, a failing publisher) and the
``rotorstate observer`` argument checks. Multi-process on loopback with free ports: a replayed
flight file is answered sample by sample with the offline estimates; bad inputs in a live stream
get one Error each and the valid ones are still answered, with the Status counters to match;
a broad key expression ignores other streams; two instances split the vehicles by key; the model
queryable; SIGTERM stops the service cleanly. Timing is never asserted: waits have generous
timeouts.
"""

from __future__ import annotations

import json
import math
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh
from message_helpers import assert_same_answer
from test_observer_synthetic import identified_model, make_truth
from typer.testing import CliRunner

import services.commands.observer_service as observer_command
from services.cli import app
from services.contract.messages import MEASUREMENT_FIELDS, Error, Estimate, Measurement, Status
from services.flights import read_flight, write_flight
from services.observer.model_file import DEFAULT_MODEL_PATH, load_model
from services.observer.runtime import observe
from services.observer.service import ObserverCore, ObserverWorker, QueueSource, Received, model_summary
from services.observer.validation import DEFAULT_RANGES, ERROR_KINDS, Limits, limits_for_model
from services.transport.config import free_tcp_port, loopback_endpoint, session_config
from services.transport.heartbeat import wait_for_status
from services.transport.process import ProcessGroup, wait_until
from services.transport.query import query_json
from services.transport.session import open_session

runner = CliRunner()

GOLDEN = Path(__file__).parent / "data" / "golden"
GOLDEN_MODEL = GOLDEN / "model.json"
GOLDEN_FLIGHT = GOLDEN / "flight.mcap"
WAIT_S = 60.0
"""Generous bound of every wait on another process (never asserted as a speed)."""


@pytest.fixture(scope="module")
def model():
    return load_model(GOLDEN_MODEL)


@pytest.fixture(scope="module")
def golden_measurements() -> dict[str, np.ndarray]:
    return read_flight(GOLDEN_FLIGHT).measurements


def measurement(vehicle: str = "heli1", seq: int = 0, **changes: Any) -> Measurement:
    """A valid measurement within every range of the golden model."""
    base: dict[str, Any] = {
        "vehicle": vehicle,
        "seq": seq,
        "t_s": 0.25 * seq,
        "a0_rad": 0.07,
        "a1s_rad": 0.01,
        "b1s_rad": -0.004,
        "rho_kg_m3": 1.2,
        "weight_n": 85000.0,
        "theta_tr_rad": 0.12,
        "airspeed_m_s": 28.0,
        "altitude_m": 300.0,
        "oat_k": 286.0,
    }
    base.update(changes)
    return Measurement(**base)


def payload(message: Measurement) -> bytes:
    return message.model_dump_json(by_alias=True).encode()


def sample_messages(columns: dict[str, np.ndarray], vehicle: str, rows: range) -> list[Measurement]:
    """Measurement messages of rows of flight columns."""
    fields = ["seq", "t_s", *MEASUREMENT_FIELDS]
    out = []
    for i in rows:
        values = {name: columns[name][i].item() for name in fields}
        # NaN in a column of an optional field: not measured (the golden recording is contract 1).
        values = {k: v for k, v in values.items() if not (isinstance(v, float) and math.isnan(v))}
        out.append(Measurement(vehicle=vehicle, **values))
    return out


def assert_estimate_matches(estimate: Estimate, offline, i: int, model_id: str) -> None:
    """Every output and sigma to 1e-12 (absolute, the outputs are O(1e-2)); flags and model exactly."""
    for name, column in offline.values.items():
        assert getattr(estimate, name) == pytest.approx(float(column[i]), abs=1e-12, rel=0)
        assert getattr(estimate.sigma, name) == pytest.approx(float(offline.sigma[name][i]), abs=1e-12, rel=0)
    assert estimate.flags == offline.flags(i)
    assert estimate.model == model_id


# --------------------------------------------------------------------------
# In process: the core


def test_core_answers_each_measurement_with_the_offline_estimate(model, golden_measurements) -> None:
    core = ObserverCore(model, "observer")
    messages = sample_messages(golden_measurements, "golden1", range(0, 209, 7))
    answers = core.process([Received("rotorstate/golden1/measurements", payload(m), 0, 0) for m in messages])
    offline = observe(model, {k: v[0:209:7] for k, v in golden_measurements.items()})
    assert [a.key for a in answers] == ["rotorstate/golden1/estimates"] * len(messages)
    for i, (answer, m) in enumerate(zip(answers, messages, strict=True)):
        estimate = Estimate.model_validate_json(answer.payload)
        assert (estimate.vehicle, estimate.seq, estimate.t_s) == (m.vehicle, m.seq, m.t_s)
        assert_estimate_matches(estimate, offline, i, model.model_id)
    assert any("extrapolated" in Estimate.model_validate_json(a.payload).flags for a in answers)


def test_a_batch_gives_the_answers_of_single_samples(model, golden_measurements) -> None:
    core = ObserverCore(model, "observer")
    items = [
        Received("rotorstate/golden1/measurements", payload(m), 0, 0)
        for m in sample_messages(golden_measurements, "golden1", range(0, 209, 3))
    ]
    batched = [a.payload for a in core.process(items)]
    single = [core.process([item])[0].payload for item in items]
    assert len(batched) == len(single)
    for a, b in zip(batched, single, strict=True):
        assert_same_answer(a, b)


def test_a_model_without_beta_publishes_null_beta() -> None:
    model = identified_model(outputs=("alpha_tpp_rad", "c_t"))
    core = ObserverCore(model, "observer", Limits(ranges={}))
    m = measurement(weight_n=75000.0, airspeed_m_s=50 * 0.514444)
    (answer,) = core.process([Received("rotorstate/heli1/measurements", payload(m), 0, 0)])
    document = json.loads(answer.payload)
    assert document["beta_rad"] is None and document["sigma"]["beta_rad"] is None
    assert math.isfinite(document["alpha_tpp_rad"]) and math.isfinite(document["sigma"]["c_t"])


def test_a_non_finite_output_is_answered_by_an_invalid_input_error(model) -> None:
    core = ObserverCore(model, "observer", Limits(ranges={}))  # no physical ranges: outputs may overflow
    m = measurement(seq=4, a0_rad=1.7e308)
    (answer,) = core.process([Received("rotorstate/heli1/measurements", payload(m), 0, 0)])
    assert answer.key == "rotorstate/heli1/errors" and answer.error == "invalid_input"
    error = Error.model_validate_json(answer.payload)
    assert error.offending_seq == 4 and "non-finite" in error.detail


def test_keys_decide_where_answers_go(model) -> None:
    core = ObserverCore(model, "obs-7")
    good = payload(measurement())
    answers = core.process(
        [
            Received("rotorstate/heli1/truth", b"{}", 2, 0),
            Received("rotorstate/obs-7/errors", b"{}", 2, 0),
            Received("rotorstate/a/b/measurements", good, len(good), 0),
            Received("rotorstate/heli1/measurements", None, 10**6, 0),
            Received("rotorstate/heli1/measurements", good, len(good), 0),
        ]
    )
    assert [(a.key, a.error) for a in answers] == [
        (None, None),
        (None, None),
        ("rotorstate/obs-7/errors", "invalid_key"),
        ("rotorstate/heli1/errors", "too_large"),
        ("rotorstate/heli1/estimates", None),
    ]
    errors = [Error.model_validate_json(a.payload) for a in answers[2:4]]
    assert [e.seq for e in errors] == [0, 1]  # the service numbers its Errors
    assert all(e.vehicle == "obs-7" and e.service == "observer" for e in errors)
    assert errors[0].source_key == "rotorstate/a/b/measurements"


def test_the_weight_range_follows_the_model(model) -> None:
    low, high = limits_for_model(model).ranges["weight_n"]
    j = model.measurements.index("weight_n")
    assert low < 0.6 * model.regressor_mean[:, j].min() and high > 1.4 * model.regressor_mean[:, j].max()
    no_weight = identified_model(make_truth(measurements=("a0_rad", "a1s_rad", "b1s_rad")))
    assert limits_for_model(no_weight).ranges["weight_n"] == DEFAULT_RANGES["weight_n"]


def test_the_shipped_model_answers_a_typical_measurement() -> None:
    shipped = load_model(DEFAULT_MODEL_PATH)
    low, high = limits_for_model(shipped).ranges["weight_n"]
    assert low < 0.8 * 88964.0 and high > 88964.0  # the default airframe's design weight and lighter
    # The default observes the data bus too: a 60 kn level flight's load factors, controls,
    # attitudes, rates and vertical speed.
    bus = {"n_x": 0.0, "n_y": 0.0, "n_z": 1.0, "theta0_rad": 0.16, "theta1s_rad": -0.03, "theta1c_rad": 0.01}
    bus |= {"phi_rad": 0.0, "theta_rad": 0.0, "p_rad_s": 0.0, "q_rad_s": 0.0, "r_rad_s": 0.0}
    bus |= {"vertical_speed_m_s": 0.0}
    m = measurement(weight_n=88964.0, airspeed_m_s=60 * 0.514444, **bus)
    (answer,) = ObserverCore(shipped).process([Received("rotorstate/heli1/measurements", payload(m), 0, 0)])
    assert answer.error is None and Estimate.model_validate_json(answer.payload).model == shipped.model_id


def test_model_summary_describes_the_model(model) -> None:
    summary = model_summary(
        model, name="observer", key="rotorstate/*/measurements", limits=limits_for_model(model)
    )
    assert summary["model_id"] == model.model_id
    assert summary["nodes_kn"] == pytest.approx([40.0, 70.0])
    assert [m["name"] for m in summary["measurements"]] == list(model.measurements)
    assert summary["estimate_outputs"] == ["alpha_tpp_rad", "c_t", "beta_rad", "alpha_fus_rad", "mu"]
    assert summary["provenance"]["flights"] == len(model.provenance.flights) > 0
    json.dumps(summary)  # JSON-able


# --------------------------------------------------------------------------
# In process: the worker


def test_the_worker_answers_what_arrived_together_and_counts_everything(model) -> None:
    published: list[tuple[str, bytes]] = []
    source = QueueSource()
    worker = ObserverWorker(ObserverCore(model), source, lambda k, p: published.append((k, p)), max_batch=2)
    good = payload(measurement())
    for _ in range(3):
        source.put("rotorstate/heli1/measurements", good)
    source.put("rotorstate/heli1/measurements", b"not json")
    source.put("rotorstate/heli1/measurements", None, size=10**6)
    source.put("rotorstate/heli1/truth", b"{}")
    source.close()
    worker.start().join()
    assert not worker.is_alive() and worker.error is None
    counters = worker.counters()
    assert counters["received"] == 6 and counters["ignored"] == 1
    assert counters["estimates"] == 3 and counters["errors"] == 2
    assert counters["errors_malformed_json"] == 1 and counters["errors_too_large"] == 1
    assert {f"errors_{kind}" for kind in ERROR_KINDS} <= set(counters)
    assert [k for k, _ in published] == ["rotorstate/heli1/estimates"] * 3 + ["rotorstate/heli1/errors"] * 2
    assert worker.latency_us() is not None


def test_the_worker_survives_a_failing_publisher(model) -> None:
    def publish(key: str, data: bytes) -> None:
        raise zenoh.ZError("session closed")

    source = QueueSource()
    worker = ObserverWorker(ObserverCore(model), source, publish).start()
    source.put("rotorstate/heli1/measurements", payload(measurement()))
    source.put("rotorstate/heli1/measurements", b"[]")
    source.close()
    worker.join()
    counters = worker.counters()
    assert counters["publish_failed"] == 2 and counters["estimates"] == 1 and counters["errors"] == 1


# --------------------------------------------------------------------------
# Command line (argument checks only: no session is opened)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--key", "rotorstate/**/**/["], "not a valid Zenoh key expression"),
        (["--key", "rotorstate/heli1/truth"], "matches no measurement key"),
        (["--key", "rotorstate/sim[1-2]/measurements"], "no character classes"),
        (["--name", "a/b"], "--name"),
        (["--shard", "2/2"], "INDEX must be within 0..COUNT - 1"),
        (["--shard", "first"], "expected INDEX/COUNT"),
        (["--model", "no-such-model.json"], "no-such-model.json"),
        (["--connect", "127.0.0.1:7447"], "invalid Zenoh endpoint"),
    ],
)
def test_user_mistakes_give_one_error_line(args: list[str], message: str) -> None:
    if "--model" not in args:
        args = [*args, "--model", str(GOLDEN_MODEL)]
    result = runner.invoke(app, ["observer", *args])
    assert result.exit_code == 2, result.output
    assert result.output.startswith("error: ") and message in result.output
    assert "Traceback" not in result.output and result.output.count("\n") == 1


def test_a_damaged_model_file_is_refused(tmp_path: Path) -> None:
    bad = tmp_path / "model.json"
    bad.write_text(GOLDEN_MODEL.read_text().replace('"band_m_s": ', '"band_m_s": 1+', 1))
    result = runner.invoke(app, ["observer", "--model", str(bad)])
    assert result.exit_code == 2 and result.output.startswith("error: ")


def test_without_a_shipped_model_the_error_says_how_to_make_one(monkeypatch, tmp_path: Path) -> None:
    monkeypatch.setattr(observer_command, "DEFAULT_MODEL_PATH", tmp_path / "missing.json")
    result = runner.invoke(app, ["observer"])
    assert result.exit_code == 2 and "rotorstate identify --preset default --out" in result.output


# --------------------------------------------------------------------------
# Live: processes on loopback


class Hub:
    """The test's own Zenoh session: listens on a free port, records answers and heartbeats."""

    def __init__(self, session: zenoh.Session, endpoint: str) -> None:
        self.session = session
        self.endpoint = endpoint
        self.samples: list[tuple[str, bytes]] = []
        self.encodings: set[str] = set()
        # estimates, errors and status only: a replay's "wait for subscribers" then waits for
        # the observer, the only subscriber of its measurement keys
        for key in ("rotorstate/*/estimates", "rotorstate/*/errors", "rotorstate/*/status"):
            session.declare_subscriber(key, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self.samples.append((str(sample.key_expr), sample.payload.to_bytes()))
        self.encodings.add(str(sample.encoding))

    def on(self, key: str) -> list[bytes]:
        return [p for k, p in list(self.samples) if k == key]

    def estimates(self, vehicle: str) -> list[Estimate]:
        return [Estimate.model_validate_json(p) for p in self.on(f"rotorstate/{vehicle}/estimates")]

    def errors(self, name: str) -> list[Error]:
        return [Error.model_validate_json(p) for p in self.on(f"rotorstate/{name}/errors")]

    def status(self, name: str) -> Status | None:
        beats = self.on(f"rotorstate/{name}/status")
        return Status.model_validate_json(beats[-1]) if beats else None

    def put(self, key: str, data: bytes | str) -> None:
        self.session.put(key, data, congestion_control=zenoh.CongestionControl.BLOCK)

    def counters_reach(self, name: str, expected: dict[str, int]) -> bool:
        status = self.status(name)
        return status is not None and all(status.counters.get(k) == v for k, v in expected.items())


@pytest.fixture
def hub() -> Iterator[Hub]:
    endpoint = loopback_endpoint(free_tcp_port())
    with open_session(session_config("peer", listen=[endpoint]), handle_signals=False) as live:
        yield Hub(live.session, endpoint)


def start_observer(group: ProcessGroup, hub: Hub, name: str, *extra: str, model: Path = GOLDEN_MODEL) -> None:
    """Spawn ``rotorstate observer`` connected to the hub; wait until it reports running."""
    group.spawn(name, ["observer", "--model", str(model), "--name", name, "--connect", hub.endpoint, *extra])
    status = wait_for_status(hub.session, f"rotorstate/{name}/status", timeout_s=WAIT_S)
    assert status is not None, group.log(name)


def stop_cleanly(group: ProcessGroup, name: str, sig: int = signal.SIGTERM) -> None:
    """One SIGTERM (or SIGINT): the service must exit 0 and say what it did."""
    assert group.stop(name, sig=sig) == 0, group.log(name)
    assert f"observer {name} stopped:" in group.log(name)


@pytest.mark.slow
def test_a_replayed_flight_is_answered_sample_by_sample_with_the_offline_estimates(
    tmp_path: Path, hub: Hub, model, golden_measurements
) -> None:
    flight = read_flight(GOLDEN_FLIGHT)
    rows = slice(80, 140)  # the deceleration: interpolated between the nodes
    columns = {k: v[rows] for k, v in {**flight.truth, **flight.measurements}.items()}
    columns["truth.airspeed_m_s"] = flight.truth["airspeed_m_s"][rows]  # the measured airspeed is noisy
    path = tmp_path / "live1.mcap"
    write_flight(path, "live1", columns, metadata=flight.metadata, start_time_ns=10**18)
    offline = observe(model, {k: v[rows] for k, v in flight.measurements.items()})
    n = len(columns["seq"])
    with ProcessGroup(tmp_path) as group:
        start_observer(group, hub, "observer")
        replay = group.spawn(
            "replay", ["replay", str(path), "--rate", "5", "--wait-s", "30", "--connect", hub.endpoint]
        )
        assert replay.wait(timeout=WAIT_S) == 0, group.log("replay")
        assert wait_until(lambda: len(hub.on("rotorstate/live1/estimates")) >= n, WAIT_S), group.log(
            "observer"
        )
        estimates = hub.estimates("live1")
        assert [e.seq for e in estimates] == columns["seq"].tolist()
        for i, estimate in enumerate(estimates):
            assert estimate.vehicle == "live1" and estimate.t_s == columns["t_s"][i]
            assert_estimate_matches(estimate, offline, i, model.model_id)
        assert wait_until(
            lambda: hub.counters_reach("observer", {"received": n, "estimates": n, "errors": 0}), WAIT_S
        )
        (reply,) = query_json(hub.session, "rotorstate/observer/model", timeout_s=WAIT_S)
        assert reply.ok and reply.value["model_id"] == model.model_id and reply.value["name"] == "observer"
        stop_cleanly(group, "observer")
    assert hub.status("observer").state == "stopping"
    assert hub.errors("live1") == []
    assert hub.encodings == {"application/json"}  # estimates and heartbeats


BAD_INPUTS: list[tuple[str, bytes | str]] = [
    ("malformed_json", '{"schema": "rotorstate.Measurement", "seq": 3,'),
    ("malformed_json", b"\x00\xff\xfe binary \x80 garbage"),
    ("schema_violation", payload(measurement(seq=11)).replace(b',"weight_n":85000.0', b"")),
    ("schema_violation", payload(measurement(seq=12)).replace(b'"seq":12', b'"seq":"12"')),
    ("schema_violation", b"[1, 2, 3]"),
    ("non_finite", payload(measurement(seq=13)).replace(b'"a1s_rad":0.01', b'"a1s_rad":NaN')),
    ("non_finite", payload(measurement(seq=14)).replace(b'"rho_kg_m3":1.2', b'"rho_kg_m3":Infinity')),
    ("out_of_range", payload(measurement(seq=15, rho_kg_m3=2.5))),
    ("out_of_range", payload(measurement(seq=16, airspeed_m_s=300.0))),
    ("out_of_range", payload(measurement(seq=17)).replace(b'"weight_n":85000.0', b'"weight_n":-5.0')),
    ("wrong_vehicle", payload(measurement("heli2", seq=18))),
    ("too_large", b'{"pad": "' + b"x" * 1_000_000 + b'"}'),
]


@pytest.mark.slow
def test_bad_inputs_get_one_error_each_and_valid_ones_are_still_answered(tmp_path: Path, hub: Hub) -> None:
    key = "rotorstate/heli1/measurements"
    valid_seqs = []
    with ProcessGroup(tmp_path) as group:
        start_observer(group, hub, "observer")
        for i, (_kind, data) in enumerate(BAD_INPUTS):
            hub.put(key, data)
            valid_seqs.append(100 + i)
            hub.put(key, payload(measurement(seq=100 + i)))
        n = len(BAD_INPUTS)
        assert wait_until(lambda: len(hub.on("rotorstate/heli1/errors")) >= n, WAIT_S), group.log("observer")
        assert wait_until(lambda: len(hub.on("rotorstate/heli1/estimates")) >= n, WAIT_S), group.log(
            "observer"
        )
        errors = hub.errors("heli1")
        assert [e.error for e in errors] == [kind for kind, _ in BAD_INPUTS]
        assert all(
            e.source_key == key and e.vehicle == "observer" and e.service == "observer" for e in errors
        )
        assert [e.offending_seq for e in errors][5:11] == [13, 14, 15, 16, 17, 18]
        assert "'weight_n'" in errors[2].detail and "'a1s_rad'" in errors[5].detail
        assert "'rho_kg_m3'" in errors[7].detail and "1.6" in errors[7].detail
        assert [e.seq for e in hub.estimates("heli1")] == valid_seqs
        expected = {"received": 2 * n, "estimates": n, "errors": n, "publish_failed": 0}
        for kind in {k for k, _ in BAD_INPUTS}:
            expected[f"errors_{kind}"] = sum(1 for k, _ in BAD_INPUTS if k == kind)
        assert wait_until(lambda: hub.counters_reach("observer", expected), WAIT_S), hub.status("observer")
        assert group.processes["observer"].poll() is None
        stop_cleanly(group, "observer")


@pytest.mark.slow
def test_a_broad_key_ignores_other_streams_and_reports_keys_without_a_vehicle(
    tmp_path: Path, hub: Hub
) -> None:
    with ProcessGroup(tmp_path) as group:
        start_observer(group, hub, "obs-wide", "--key", "rotorstate/**")
        hub.put("rotorstate/heli1/truth", b'{"not": "a measurement"}')
        hub.put("rotorstate/x/y/measurements", payload(measurement()))
        hub.put("rotorstate/heli1/measurements", payload(measurement(seq=1)))
        assert wait_until(lambda: len(hub.on("rotorstate/heli1/estimates")) >= 1, WAIT_S), group.log(
            "obs-wide"
        )
        assert wait_until(lambda: len(hub.on("rotorstate/obs-wide/errors")) >= 1, WAIT_S), group.log(
            "obs-wide"
        )
        (error,) = hub.errors("obs-wide")
        assert error.error == "invalid_key" and error.source_key == "rotorstate/x/y/measurements"
        # its own estimates, errors and heartbeats come back to it and are ignored, not answered
        assert wait_until(lambda: hub.status("obs-wide").counters["ignored"] >= 3, WAIT_S)
        counters = hub.status("obs-wide").counters
        assert counters["estimates"] == 1 and counters["errors"] == 1 and counters["errors_invalid_key"] == 1
        assert len(hub.estimates("heli1")) == 1 and hub.errors("heli1") == []
        stop_cleanly(group, "obs-wide", signal.SIGINT)


@pytest.mark.slow
def test_two_instances_split_the_vehicles_by_key(tmp_path: Path, hub: Hub) -> None:
    with ProcessGroup(tmp_path) as group:
        start_observer(group, hub, "obs-a", "--key", "rotorstate/va/measurements")
        start_observer(group, hub, "obs-b", "--key", "rotorstate/vb/measurements")
        for seq in range(10):
            hub.put("rotorstate/va/measurements", payload(measurement("va", seq)))
            hub.put("rotorstate/vb/measurements", payload(measurement("vb", seq)))
        for vehicle in ("va", "vb"):
            assert wait_until(lambda v=vehicle: len(hub.on(f"rotorstate/{v}/estimates")) >= 10, WAIT_S)
        for name in ("obs-a", "obs-b"):
            assert wait_until(lambda n=name: hub.counters_reach(n, {"received": 10, "estimates": 10}), WAIT_S)
        assert [e.seq for e in hub.estimates("va")] == list(range(10))
        assert [e.seq for e in hub.estimates("vb")] == list(range(10))
        # every instance answers the model query; Zenoh's default consolidation keeps one reply
        # per key, so reaching all of them takes target ALL and no consolidation
        replies = hub.session.get(
            "rotorstate/observer/model",
            target=zenoh.QueryTarget.ALL,
            consolidation=zenoh.ConsolidationMode.NONE,
            timeout=WAIT_S,
        )
        names = sorted(json.loads(r.ok.payload.to_bytes())["name"] for r in replies)
        assert names == ["obs-a", "obs-b"]
        stop_cleanly(group, "obs-a")
        stop_cleanly(group, "obs-b")


@pytest.mark.slow
def test_sim_to_observer_every_measurement_is_answered_with_the_offline_estimate(
    tmp_path: Path, model
) -> None:
    """``rotorstate sim`` (2 vehicles, speedup 4) -> ``rotorstate observer`` -> the test's subscriber.

    The test session is a Zenoh router and both services are its clients, so everything passes
    through one routing table: when the sim sees its first subscriber, the observer's subscription
    is already known and no measurement can miss it.
    """
    endpoint = loopback_endpoint(free_tcp_port())
    measurements: list[bytes] = []
    estimates: list[bytes] = []
    errors: list[bytes] = []
    statuses: list[bytes] = []
    observer_statuses: list[bytes] = []
    client = ["--mode", "client", "--connect", endpoint]
    with (
        open_session(session_config("router", listen=[endpoint]), handle_signals=False) as router,
        ProcessGroup(tmp_path) as group,
    ):
        session = router.session
        for key, sink in (
            ("rotorstate/*/measurements", measurements),
            ("rotorstate/*/estimates", estimates),
            ("rotorstate/*/errors", errors),
            ("rotorstate/sim/status", statuses),
            ("rotorstate/observer/status", observer_statuses),
        ):
            session.declare_subscriber(key, lambda s, sink=sink: sink.append(s.payload.to_bytes()))
        group.spawn("observer", ["observer", "--model", str(GOLDEN_MODEL), *client])
        assert wait_for_status(session, "rotorstate/observer/status", timeout_s=WAIT_S), group.log("observer")
        sim = group.spawn("sim", ["sim", "--vehicles", "2", "--speedup", "4", "--duration-s", "6", *client])
        assert sim.wait(timeout=120) == 0, group.log("sim")
        last = Status.model_validate_json(statuses[-1])
        assert last.state == "stopping"
        published = last.counters["published"]
        assert published > 0 and wait_until(lambda: len(measurements) >= published, WAIT_S)
        assert len(measurements) == published
        assert wait_until(lambda: len(estimates) + len(errors) >= published, WAIT_S), group.log("observer")
        expected = {"received": published, "estimates": published, "errors": 0}

        def observer_counted() -> bool:
            beats = [Status.model_validate_json(b) for b in list(observer_statuses)]
            return bool(beats) and all(beats[-1].counters[k] == v for k, v in expected.items())

        assert wait_until(observer_counted, WAIT_S), observer_statuses[-1:]
        stop_cleanly(group, "observer")
    assert errors == []
    by_vehicle: dict[str, list[Measurement]] = {}
    for data in measurements:
        m = Measurement.model_validate_json(data)
        by_vehicle.setdefault(m.vehicle, []).append(m)
    answers: dict[tuple[str, int], Estimate] = {}
    for data in estimates:
        e = Estimate.model_validate_json(data)
        assert (e.vehicle, e.seq) not in answers  # one estimate per measurement
        answers[(e.vehicle, e.seq)] = e
    assert sorted(by_vehicle) == ["sim1", "sim2"]
    for vehicle, ms in by_vehicle.items():
        assert sorted(m.seq for m in ms) == sorted(seq for v, seq in answers if v == vehicle)
        columns = {name: np.array([getattr(m, name) for m in ms]) for name in model.required_inputs}
        offline = observe(model, columns)
        for i, m in enumerate(ms):
            estimate = answers[(vehicle, m.seq)]
            assert estimate.t_s == m.t_s
            assert_estimate_matches(estimate, offline, i, model.model_id)
