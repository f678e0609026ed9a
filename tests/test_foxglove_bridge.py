"""The Foxglove bridge: Zenoh keys served on the Foxglove WebSocket protocol, one channel per key
with the key's JSON Schema (the channels of our MCAP files), bad payloads counted and dropped;
the shipped layout names only topics and fields that exist; ``rotorstate up`` plans the bridge.

The protocol test is a real one: the bridge runs as a process joined to the test's own Zenoh
peer on loopback, and a ``websockets`` client speaks the Foxglove WebSocket protocol to it
(serverInfo, advertise, subscribe, binary message data: opcode 0x01, subscription id u32,
log time u64, payload), then validates the payload with ``jsonschema`` against the schema the
server advertised.
"""

from __future__ import annotations

import asyncio
import json
import re
import socket
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import foxglove
import jsonschema
import pytest
import websockets
from mcap.reader import make_reader
from test_noise_service import estimate
from test_observer_service import WAIT_S, Hub
from typer.testing import CliRunner

from services.cli import app
from services.contract.messages import MESSAGE_MODELS, Estimate, schema_name
from services.contract.schemas import schema_json
from services.flights import read_flight, write_flight
from services.foxglove_bridge import DEFAULT_HOST, DEFAULT_PORT
from services.foxglove_bridge.channels import MAX_PAYLOAD_BYTES, FoxgloveChannels, foxglove_schema
from services.launcher import UpSettings, plan
from services.recorder.channels import classify
from services.transport.config import free_tcp_port, loopback_endpoint, session_config
from services.transport.heartbeat import wait_for_status
from services.transport.process import ProcessGroup, wait_until
from services.transport.publish import encode
from services.transport.security import SecureDir, SecureSystem
from services.transport.session import open_session
from services.transport.streams import STREAM_MODELS

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = ROOT / "docs" / "foxglove-layout.json"
GOLDEN_FLIGHT = ROOT / "tests" / "data" / "golden" / "flight.mcap"
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_HEADER_BYTES = struct.calcsize("<BIQ")
"""Header of a binary message-data frame: opcode, subscription id, log time [ns]; the payload follows."""
"""What the client offers: the SDK's name of the protocol, and its former name."""
runner = CliRunner()


# --- channels: the same topics and schemas as our MCAP files ---------------------------------


def test_the_channel_schemas_are_those_of_our_mcap_files(tmp_path: Path) -> None:
    golden = read_flight(GOLDEN_FLIGHT)
    path = tmp_path / "sim1.mcap"
    write_flight(path, "sim1", {**golden.truth, **golden.measurements}, metadata=golden.metadata)
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    assert sorted(c.topic for c in summary.channels.values()) == [
        "rotorstate/sim1/measurements",
        "rotorstate/sim1/truth",
    ]
    for channel in summary.channels.values():
        stored = summary.schemas[channel.schema_id]
        schema = foxglove_schema(STREAM_MODELS[channel.topic.rsplit("/", 1)[1]])  # type: ignore[arg-type]
        assert (schema.name, schema.encoding, schema.data) == (stored.name, stored.encoding, stored.data)
        assert channel.message_encoding == "json"
    for kind, model in STREAM_MODELS.items():
        key = f"rotorstate/sim1/{kind}"
        assert classify(key, schema_json(model).encode()).topic == key  # the recorder's topic is the key
        assert foxglove_schema(model).name == schema_name(model)  # type: ignore[arg-type]
    assert set(STREAM_MODELS.values()) == set(MESSAGE_MODELS.values())


def test_samples_go_to_one_channel_per_key_and_bad_ones_are_counted_and_dropped(tmp_path: Path) -> None:
    context = foxglove.Context()
    channels = FoxgloveChannels(context, max_channels=2)
    key = "rotorstate/heli1/estimates"
    good = encode(estimate(seq=1))
    # no sink yet: a valid sample creates the channel, and is not sent anywhere
    assert channels.forward(key, good, len(good), 1) == "unwatched"
    assert channels.forward(key, b"not json", 8, 2) == "unwatched"  # unwatched samples are not parsed
    path = tmp_path / "bridge.mcap"
    writer = foxglove.open_mcap(path, context=context)  # a sink: every channel is now watched
    outcomes = [
        channels.forward(key, good, len(good), 10),
        channels.forward(key, b'{"schema": "rotorstate.Estimate", "seq": 3,', 43, 11),
        channels.forward(key, encode(estimate(seq=4, vehicle="heli2")), 100, 12),  # not this key's
        channels.forward(key, encode(estimate(seq=5)).replace(b'"seq":5', b'"seq":"5"'), 100, 13),
        channels.forward(key, None, MAX_PAYLOAD_BYTES + 1, 14),
        channels.forward("rotorstate/heli1/sim/control", good, len(good), 15),
        channels.forward("elsewhere/heli1/estimates", good, len(good), 16),
        channels.forward("rotorstate/heli2/estimates", encode(estimate(seq=6, vehicle="heli2")), 100, 17),
        channels.forward("rotorstate/heli3/estimates", encode(estimate(seq=7, vehicle="heli3")), 100, 18),
    ]
    assert outcomes == [
        "forwarded",
        "invalid",
        "invalid",
        "invalid",
        "too_large",
        "ignored",
        "ignored",
        "forwarded",
        "too_many_channels",
    ]
    counters = channels.counters()
    assert counters["received"] == 11 and counters["channels"] == 2 and counters["unwatched"] == 2
    assert channels.topics == [key, "rotorstate/heli2/estimates"]
    writer.close()
    channels.close()
    with open(path, "rb") as stream:
        read = [
            (c.topic, s.name, s.encoding, m.log_time, m.data)
            for s, c, m in make_reader(stream).iter_messages()
        ]
    assert read == [
        (key, "rotorstate.Estimate", "jsonschema", 10, good),
        ("rotorstate/heli2/estimates", "rotorstate.Estimate", "jsonschema", 17, encode(estimate(6, "heli2"))),
    ]


# --- the bridge as a process, spoken to over the Foxglove WebSocket protocol -----------------


async def _recv_json(ws: Any, op: str, timeout_s: float) -> dict[str, Any]:
    """The next text message with ``op`` (binary frames and other ops are skipped)."""
    async with asyncio.timeout(timeout_s):
        while True:
            frame = await ws.recv()
            if isinstance(frame, str) and json.loads(frame).get("op") == op:
                return json.loads(frame)


async def _session(port: int, hub: Hub, key: str) -> dict[str, Any]:
    """Connect, find ``key``'s channel, subscribe, publish bad payloads then a valid one, and
    return what the protocol carried (the first frame that is not one of the probes sent to get
    the channel advertised: under load a probe still in flight can arrive after the subscribe)."""
    probe = encode(estimate(seq=1))
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS) as ws:
        info = await _recv_json(ws, "serverInfo", WAIT_S)
        channel = None
        async with asyncio.timeout(WAIT_S):
            while channel is None:
                hub.put(key, probe)  # advertised once a valid sample was seen
                try:
                    advertise = await _recv_json(ws, "advertise", 1.0)
                except TimeoutError:
                    continue
                channel = next((c for c in advertise["channels"] if c["topic"] == key), None)
        await ws.send(
            json.dumps({"op": "subscribe", "subscriptions": [{"id": 42, "channelId": channel["id"]}]})
        )
        await asyncio.sleep(0.5)  # the subscription reaches the server
        hub.put(key, b'{"schema": "rotorstate.Estimate", "seq": 3,')
        hub.put(key, b"\x00\xff garbage")
        hub.put(key, encode(estimate(seq=4, vehicle="heli2")))
        sent = encode(estimate(seq=5))
        hub.put(key, sent)
        async with asyncio.timeout(WAIT_S):
            while True:
                frame = await ws.recv()
                if isinstance(frame, bytes) and frame[MESSAGE_HEADER_BYTES:] != probe:
                    break
        return {"subprotocol": ws.subprotocol, "info": info, "channel": channel, "frame": frame, "sent": sent}


@pytest.fixture
def peer() -> Iterator[Hub]:
    """The test's Zenoh peer on a free loopback port (the observer tests' hub)."""
    endpoint = loopback_endpoint(free_tcp_port())
    with open_session(session_config("peer", listen=[endpoint]), handle_signals=False) as live:
        yield Hub(live.session, endpoint)


@pytest.mark.slow
def test_a_foxglove_client_subscribes_and_receives_messages_that_validate(tmp_path: Path, peer: Hub) -> None:
    hub = peer
    key = "rotorstate/heli1/estimates"
    with ProcessGroup(tmp_path) as group:
        group.spawn("foxglove", ["foxglove", "--port", "0", "--connect", hub.endpoint])
        status = wait_for_status(hub.session, "rotorstate/foxglove/status", timeout_s=WAIT_S)
        assert status is not None, group.log("foxglove")
        assert status.detail["ws_host"] == "127.0.0.1"
        got = asyncio.run(_session(int(status.detail["ws_port"]), hub, key))

        assert got["subprotocol"] == "foxglove.sdk.v1"
        assert got["info"]["name"] == "rotorstate"
        assert "clientPublish" not in got["info"]["capabilities"]  # read-only: nothing goes into Zenoh
        channel = got["channel"]
        assert channel["encoding"] == "json" and channel["schemaEncoding"] == "jsonschema"
        assert channel["schemaName"] == "rotorstate.Estimate"
        assert channel["schema"] == schema_json(Estimate)  # the schema of our MCAP files, as text
        frame: bytes = got["frame"]
        opcode, subscription, log_time_ns = struct.unpack_from("<BIQ", frame)
        payload = frame[MESSAGE_HEADER_BYTES:]
        assert (opcode, subscription) == (0x01, 42)
        assert log_time_ns > 1_600_000_000 * 10**9  # the bridge's receive time, Unix [ns]
        message = json.loads(payload)
        jsonschema.Draft202012Validator(json.loads(channel["schema"])).validate(message)
        assert payload == got["sent"] and message["seq"] == 5  # the bad payloads never reached the client

        assert wait_until(lambda: hub.counters_reach("foxglove", {"invalid": 3}), WAIT_S), hub.status(
            "foxglove"
        )
        counters = hub.status("foxglove").counters
        assert counters["forwarded"] >= 1 and counters["internal_errors"] == 0
        assert group.processes["foxglove"].poll() is None  # still serving
        assert group.stop("foxglove") == 0, group.log("foxglove")
    log = group.log("foxglove")
    assert "Foxglove bridge foxglove stopped:" in log and "Traceback" not in log


# --- command line -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--port", "70000"], "--port must be within"),
        (["--key", "other/**"], "matches no rotorstate key"),
        (["--name", "bad name"], "--name"),
    ],
)
def test_bad_options_are_one_line_errors(args: list[str], message: str) -> None:
    result = runner.invoke(app, ["foxglove", *args])
    assert result.exit_code == 2 and message in result.output and "Traceback" not in result.output


def test_a_port_in_use_is_an_error_with_status_1() -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        result = runner.invoke(app, ["foxglove", "--port", str(taken.getsockname()[1])])
    assert result.exit_code == 1 and "cannot serve Foxglove on 127.0.0.1:" in result.output


# --- rotorstate up -----------------------------------------------------------------------------


def test_up_plans_the_bridge_on_loopback_and_not_in_secure_mode(tmp_path: Path) -> None:
    (bridge,) = [p for p in plan(UpSettings()) if p.role == "foxglove"]
    assert bridge.args == ["foxglove", "--host", DEFAULT_HOST, "--port", str(DEFAULT_PORT)]
    assert DEFAULT_HOST == "127.0.0.1" and DEFAULT_PORT == 8765
    assert "--port" in (p := plan(UpSettings(foxglove_port=9001)))[[x.role for x in p].index("foxglove")].args
    assert not [p for p in plan(UpSettings(foxglove=False)) if p.role == "foxglove"]
    secure = SecureSystem(SecureDir(tmp_path))
    assert not [p for p in plan(UpSettings(secure=secure)) if p.role == "foxglove"]


# --- the shipped layout -------------------------------------------------------------------------

_PATH_RE = re.compile(r"^(rotorstate/([A-Za-z0-9_-]+)/([a-z]+))((?:\.[A-Za-z0-9_]+)+)$")
"""An unquoted Foxglove message path on one of our topics: ``rotorstate/<name>/<kind>.a.b``."""


def _layout_paths(layout: dict[str, Any]) -> list[tuple[str, str]]:
    """(panel id, message path) of every Plot series and RawMessages panel."""
    out = []
    for panel, config in layout["configById"].items():
        if panel.startswith("Plot!"):
            out += [(panel, p["value"]) for p in config["paths"]]
        elif panel.startswith("RawMessages!"):
            out.append((panel, config["topicPath"]))
    return out


def _mosaic_leaves(node: Any) -> list[str]:
    return [node] if isinstance(node, str) else _mosaic_leaves(node["first"]) + _mosaic_leaves(node["second"])


def _field(schema: dict[str, Any], path: list[str]) -> dict[str, Any]:
    for name in path:
        assert name in schema.get("properties", {}), name
        schema = schema["properties"][name]
    return schema


def test_the_layout_names_only_topics_and_fields_that_exist() -> None:
    layout = json.loads(LAYOUT.read_text(encoding="utf-8"))
    assert sorted(_mosaic_leaves(layout["layout"])) == sorted(layout["configById"])
    paths = _layout_paths(layout)
    topics = set()
    for panel, path in paths:
        match = _PATH_RE.fullmatch(path)
        assert match, (panel, path)  # no leading slash: our topics are the Zenoh keys as they are
        topic, vehicle, kind, fields = match.groups()
        topics.add(topic)
        assert vehicle == "sim1"  # the vehicle `rotorstate up` and the campaign flights fly
        model = STREAM_MODELS[kind]
        schema = json.loads((ROOT / "schemas" / f"{model.__name__}.json").read_text(encoding="utf-8"))
        leaf = _field(schema, fields[1:].split("."))
        types = leaf["type"] if isinstance(leaf["type"], list) else [leaf["type"]]
        if panel.startswith("Plot!"):
            assert "number" in types, (panel, path)  # a plotted series is a number (or null)
    assert topics == {"rotorstate/sim1/estimates", "rotorstate/sim1/truth"}
    plotted = {p for panel, p in paths if panel.startswith("Plot!")}
    for output in ("alpha_tpp_rad", "beta_rad", "c_t"):
        assert {f"rotorstate/sim1/estimates.{output}", f"rotorstate/sim1/truth.{output}"} <= plotted
        assert f"rotorstate/sim1/estimates.sigma.{output}" in plotted
    assert ("RawMessages!flags", "rotorstate/sim1/estimates.flags") in paths
