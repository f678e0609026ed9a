"""services.transport: Zenoh configuration, sessions closed on signals, keys, JSON publishing, heartbeats.

Multi-process tests run on loopback with free ports (never 7447) and stop
every process they start.
"""

from __future__ import annotations

import json
import os
import select
import signal
import socket
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import pytest
import zenoh
from message_helpers import measurement
from typer.testing import CliRunner

import services.commands.live_tools  # noqa: F401 - registers the commands
from services.cli import app
from services.contract.messages import Measurement, Status
from services.transport import keys
from services.transport.config import (
    CLIENT_CONNECT_TIMEOUT_MS,
    DEFAULT_ENDPOINT,
    TransportConfigError,
    TransportSettings,
    free_tcp_port,
    loopback_endpoint,
    session_config,
)
from services.transport.heartbeat import Heartbeat, wait_for_status
from services.transport.process import ProcessGroup, cli_command, wait_until
from services.transport.publish import encode, is_json_encoding, json_publisher, wait_for_subscribers
from services.transport.query import JsonReply, RequestError, query_json, serve_json
from services.transport.session import open_session, open_zenoh
from services.transport.shutdown import Shutdown, shutdown_on_signals

REPO = Path(__file__).resolve().parents[1]
runner = CliRunner()


# --------------------------------------------------------------------------
# Configuration


def test_embedded_default_is_a_loopback_peer_listening_on_7447_without_multicast() -> None:
    config = session_config()
    assert json.loads(config.get_json("mode")) == "peer"
    assert json.loads(config.get_json("listen/endpoints")) == [DEFAULT_ENDPOINT] == ["tcp/127.0.0.1:7447"]
    assert json.loads(config.get_json("connect/endpoints")) == []
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False


def test_a_peer_that_connects_listens_on_a_free_loopback_port() -> None:
    """Peers do not forward for each other, so a later peer must be reachable too."""
    config = session_config("peer", connect=["tcp/127.0.0.1:17447"])
    assert json.loads(config.get_json("listen/endpoints")) == ["tcp/127.0.0.1:0"]
    assert json.loads(config.get_json("connect/endpoints")) == ["tcp/127.0.0.1:17447"]


def test_client_and_router_defaults() -> None:
    client = session_config("client")
    assert json.loads(client.get_json("listen/endpoints")) == []
    assert json.loads(client.get_json("connect/endpoints")) == [DEFAULT_ENDPOINT]
    # Zenoh's default is one attempt: a client started with its router would fail.
    assert json.loads(client.get_json("connect/timeout_ms")) == CLIENT_CONNECT_TIMEOUT_MS
    assert json.loads(client.get_json("connect/retry"))["period_max_ms"] <= 1000
    router = session_config("router", listen=["tcp/0.0.0.0:7447"])
    assert json.loads(router.get_json("mode")) == "router"
    assert json.loads(router.get_json("listen/endpoints")) == ["tcp/0.0.0.0:7447"]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"mode": "broker"}, "unknown Zenoh mode"),
        ({"listen": ["127.0.0.1:7447"]}, "invalid Zenoh endpoint"),
        ({"connect": ["tcp"]}, "invalid Zenoh endpoint"),
        ({"mode": "client", "listen": ["tcp/127.0.0.1:1"]}, "does not listen"),
        ({"config_file": "no/such/file.json5"}, "no such Zenoh configuration file"),
    ],
)
def test_invalid_settings_are_refused_with_a_user_message(kwargs: dict, message: str) -> None:
    with pytest.raises(TransportConfigError, match=message):
        session_config(**kwargs)


def test_a_config_file_is_the_base_and_flags_override_it(tmp_path: Path) -> None:
    path = tmp_path / "zenoh.json5"
    path.write_text(
        textwrap.dedent(
            """\
            // Zenoh JSON5: comments and unquoted keys are allowed
            {
              mode: "client",
              connect: { endpoints: ["tcp/10.0.0.1:7447"] },
              scouting: { multicast: { enabled: false } },
            }
            """
        )
    )
    from_file = session_config(None, config_file=path)
    assert json.loads(from_file.get_json("mode")) == "client"
    assert json.loads(from_file.get_json("connect/endpoints")) == ["tcp/10.0.0.1:7447"]
    overridden = session_config("peer", connect=["tcp/127.0.0.1:9"], config_file=path)
    assert json.loads(overridden.get_json("mode")) == "peer"
    assert json.loads(overridden.get_json("connect/endpoints")) == ["tcp/127.0.0.1:9"]


def test_an_invalid_config_file_gives_one_line_without_rust_source_paths(tmp_path: Path) -> None:
    path = tmp_path / "bad.json5"
    path.write_text("{ mode: 3 ")
    with pytest.raises(TransportConfigError) as info:
        session_config(None, config_file=path)
    text = str(info.value)
    assert "invalid Zenoh configuration file" in text
    assert ".rs:" not in text


def test_settings_round_trip_through_command_line_arguments(tmp_path: Path) -> None:
    settings = TransportSettings(
        mode="client", connect=("tcp/127.0.0.1:9",), config_file=tmp_path / "z.json5"
    )
    assert settings.to_args() == [
        "--mode",
        "client",
        "--connect",
        "tcp/127.0.0.1:9",
        "--zenoh-config",
        str(tmp_path / "z.json5"),
    ]
    assert TransportSettings().is_auto
    assert not TransportSettings(listen=("tcp/127.0.0.1:1",)).is_auto


# --------------------------------------------------------------------------
# Keys


def test_keys_spell_the_contract() -> None:
    assert keys.measurements("heli1") == "rotorstate/heli1/measurements"
    assert keys.truth("heli1") == "rotorstate/heli1/truth"
    assert keys.estimates("heli1") == "rotorstate/heli1/estimates"
    assert keys.status("observer-2") == "rotorstate/observer-2/status"
    assert keys.errors("observer-2") == "rotorstate/observer-2/errors"
    assert keys.sim_control("heli1") == "rotorstate/heli1/sim/control"
    assert keys.OBSERVER_MODEL == "rotorstate/observer/model"
    assert keys.ALL == "rotorstate/**"
    for expression in (keys.ALL, keys.ALL_MEASUREMENTS, keys.ALL_STATUS, keys.OBSERVER_MODEL):
        zenoh.KeyExpr(expression)  # valid Zenoh key expressions
    assert zenoh.KeyExpr(keys.ALL_MEASUREMENTS).intersects(zenoh.KeyExpr(keys.measurements("x")))


def test_parse_key_splits_name_and_kind() -> None:
    assert keys.parse_key("rotorstate/heli1/truth") == keys.ParsedKey("heli1", "truth")
    assert keys.parse_key("rotorstate/heli1/sim/control") == keys.ParsedKey("heli1", "sim/control")
    assert keys.parse_key("rotorstate/observer/model") is None
    assert keys.parse_key("other/heli1/truth") is None


@pytest.mark.parametrize("name", ["", "a/b", "*", "x" * 65, "héli"])
def test_names_that_would_break_a_key_are_refused(name: str) -> None:
    with pytest.raises(ValueError, match="invalid name"):
        keys.measurements(name)


# --------------------------------------------------------------------------
# Shutdown latch and signals


def test_shutdown_latch_is_set_once_requested_and_stays_set() -> None:
    latch = Shutdown()
    try:
        assert not latch.is_set()
        assert latch.wait(0.0) is False
        waiter = threading.Thread(target=latch.wait)
        waiter.start()
        latch.request("test")
        waiter.join(10)
        assert not waiter.is_alive()
        assert latch.is_set() and latch.wait(None)
        assert latch.reason == "test"
    finally:
        latch.close()


def test_sigterm_in_process_requests_the_shutdown_and_handlers_are_restored() -> None:
    before = signal.getsignal(signal.SIGTERM)
    with shutdown_on_signals() as latch:
        os.kill(os.getpid(), signal.SIGTERM)
        assert latch.wait(10)
        assert latch.signal == signal.SIGTERM
        assert latch.reason == "signal SIGTERM"
    assert signal.getsignal(signal.SIGTERM) is before


def test_an_ignored_sigint_stays_ignored() -> None:
    """A job started with & by a non-interactive shell ignores SIGINT; so must the service."""
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with shutdown_on_signals():
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            assert signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL
    finally:
        signal.signal(signal.SIGINT, previous)


CHILD = """\
import sys
from services.transport.config import session_config
from services.transport.session import open_session

config = session_config("peer", listen=[sys.argv[1]])
with open_session(config) as live:
    # a callback subscriber: what makes an unclosed session hang at exit
    subscriber = live.session.declare_subscriber("rotorstate/**", lambda sample: None)
    print("ready", flush=True)
    live.shutdown.wait()
    print("stopping", live.shutdown.reason, flush=True)
print("closed", live.session.is_closed(), flush=True)
"""


def _start_child(tmp_path: Path, ignore_sigint: bool = False) -> subprocess.Popen[str]:
    script = tmp_path / "child.py"
    script.write_text(CHILD)

    def preexec() -> None:
        if ignore_sigint:
            signal.signal(signal.SIGINT, signal.SIG_IGN)

    child = subprocess.Popen(
        [sys.executable, str(script), loopback_endpoint(free_tcp_port())],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=REPO,
        preexec_fn=preexec,
    )
    assert child.stdout is not None
    ready, _, _ = select.select([child.stdout], [], [], 60)
    line = child.stdout.readline() if ready else ""
    if line.strip() != "ready":
        child.kill()
        pytest.fail(f"child did not start: {line!r} {child.communicate()[0]!r}")
    return child


def _signal_child(child: subprocess.Popen[str], *signals: int) -> str:
    """Send the signals, wait for the exit (a liveness bound of 20 s); return the output."""
    try:
        for sig in signals:
            child.send_signal(sig)
        out, _ = child.communicate(timeout=20)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    return out


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_process_holding_a_session_exits_cleanly_on_a_signal(tmp_path: Path, sig: int) -> None:
    child = _start_child(tmp_path)
    out = _signal_child(child, sig)
    assert child.returncode == 0, out
    assert f"stopping signal {signal.Signals(sig).name}" in out
    assert "closed True" in out


def test_a_background_process_ignoring_sigint_still_stops_on_sigterm(tmp_path: Path) -> None:
    child = _start_child(tmp_path, ignore_sigint=True)
    out = _signal_child(child, signal.SIGINT, signal.SIGTERM)  # SIGINT ignored: the reason is SIGTERM
    assert child.returncode == 0, out
    assert "stopping signal SIGTERM" in out


# --------------------------------------------------------------------------
# Sessions, publishing, the embedded mesh


def test_open_session_closes_the_session_on_exit_and_on_error() -> None:
    config = session_config("peer", listen=[loopback_endpoint(free_tcp_port())])
    with open_session(config, handle_signals=False) as live:
        session = live.session
        assert not session.is_closed()
    assert session.is_closed()
    with pytest.raises(RuntimeError), open_session(config, handle_signals=False) as live:
        session = live.session
        raise RuntimeError("boom")
    assert session.is_closed()


def test_an_endpoint_in_use_is_a_transport_error_not_a_traceback() -> None:
    endpoint = loopback_endpoint(free_tcp_port())
    with open_session(session_config("peer", listen=[endpoint]), handle_signals=False):
        with pytest.raises(TransportConfigError, match="cannot open Zenoh session") as info:
            open_zenoh(session_config("peer", listen=[endpoint]))
        assert ".rs:" not in str(info.value)


def test_json_messages_travel_between_two_sessions_with_the_json_encoding() -> None:
    endpoint = loopback_endpoint(free_tcp_port())
    received: list[tuple[str, bytes, str]] = []
    with (
        open_session(session_config("peer", listen=[endpoint]), handle_signals=False) as hub,
        open_session(session_config("peer", connect=[endpoint]), handle_signals=False) as other,
    ):
        hub.session.declare_subscriber(
            keys.ALL_MEASUREMENTS,
            lambda s: received.append((str(s.key_expr), s.payload.to_bytes(), str(s.encoding))),
        )
        publisher = json_publisher(other.session, keys.measurements("heli1"))
        assert wait_for_subscribers(publisher, 20)
        for seq in range(50):
            publisher.put(encode(measurement(seq)))
        assert wait_until(lambda: len(received) == 50, 60)
    assert [Measurement.model_validate_json(p).seq for _, p, _ in received] == list(range(50))
    assert {k for k, _, _ in received} == {"rotorstate/heli1/measurements"}
    assert all(is_json_encoding(e) for _, _, e in received)
    assert json.loads(received[0][1])["schema"] == "rotorstate.Measurement"


def test_embedded_default_first_process_listens_and_later_ones_join_a_full_mesh() -> None:
    """Three default sessions: B's messages reach C although both only know A's port."""
    settings = TransportSettings(default_port=free_tcp_port())
    sessions = []
    try:
        a, b, c = (open_zenoh(settings) for _ in range(3))
        sessions = [a, b, c]
        with socket.socket() as probe, pytest.raises(OSError):  # the first one holds the port
            probe.bind(("127.0.0.1", settings.default_port))
        received: list[bytes] = []
        c.declare_subscriber("rotorstate/**", lambda s: received.append(s.payload.to_bytes()))
        publisher = json_publisher(b, keys.measurements("heli1"))
        assert wait_for_subscribers(publisher, 20)
        publisher.put(encode(measurement(7)))
        assert wait_until(lambda: len(received) == 1, 60)
        assert Measurement.model_validate_json(received[0]).seq == 7
    finally:
        for session in sessions:
            session.close()


def test_json_queryable_answers_requests_and_refuses_bad_ones_without_dying() -> None:
    endpoint = loopback_endpoint(free_tcp_port())

    def handler(request: object) -> dict:
        if request is None:
            return {"maneuvers": ["descent", "turn"]}
        if not isinstance(request, dict) or "maneuver" not in request:
            raise RequestError("need a 'maneuver' field")
        if request["maneuver"] == "crash":
            raise RuntimeError("bug in the handler")
        return {"started": request["maneuver"]}

    with (
        open_session(session_config("peer", listen=[endpoint]), handle_signals=False) as server,
        open_session(session_config("peer", connect=[endpoint]), handle_signals=False) as client,
    ):
        serve_json(server.session, "rotorstate/*/sim/control", handler)
        key = keys.sim_control("heli1")
        assert wait_until(lambda: bool(query_json(client.session, key, timeout_s=2)), 60)
        (listing,) = query_json(client.session, key)
        assert listing == JsonReply(key, True, {"maneuvers": ["descent", "turn"]})
        (started,) = query_json(client.session, key, {"maneuver": "turn"})
        assert started.ok and started.value == {"started": "turn"}
        (refused,) = query_json(client.session, key, {"speed": 3})
        assert not refused.ok and refused.value == {
            "error": "invalid_request",
            "detail": "need a 'maneuver' field",
        }
        (broken,) = query_json(client.session, key, {"maneuver": "crash"})  # one reply, no timeout
        assert not broken.ok and broken.value["error"] == "internal_error"
        (again,) = query_json(client.session, key, {"maneuver": "descent"})  # still serving
        assert again.value == {"started": "descent"}
        assert query_json(client.session, keys.OBSERVER_MODEL, timeout_s=0.5) == []  # no queryable


def test_json_queryable_refuses_requests_beyond_the_limits_before_the_handler() -> None:
    """issue 10: a 14 MB control request of 200,000 segments grew the sim to 8 GB; 100k-deep
    JSON and a 5000-digit integer raised inside the handler's JSON parsing."""
    endpoint = loopback_endpoint(free_tcp_port())
    seen: list[object] = []
    with (
        open_session(session_config("peer", listen=[endpoint]), handle_signals=False) as server,
        open_session(session_config("peer", connect=[endpoint]), handle_signals=False) as client,
    ):
        serve_json(
            server.session, "rotorstate/*/sim/control", lambda request: seen.append(request) or {"ok": 1}
        )
        key = keys.sim_control("heli1")
        assert wait_until(lambda: bool(query_json(client.session, key, timeout_s=2)), 60)
        seen.clear()
        hostile = {
            "too_large": b'{"maneuver": "' + b"a" * 14_000_000 + b'"}',
            "too_deep": b"[" * 30_000 + b"]" * 30_000,  # 100k deep would be refused as too large
            "number_out_of_range": b'{"speed_kn": ' + b"9" * 5000 + b"}",
            "malformed_json": b"{not json",
        }
        for kind, payload in hostile.items():
            replies = list(client.session.get(key, payload=payload, timeout=10.0))
            assert len(replies) == 1 and replies[0].err is not None, kind
            body = json.loads(replies[0].err.payload.to_bytes())
            assert body["error"] == kind and body["detail"], body
        assert seen == []
        (fine,) = query_json(client.session, key, {"maneuver": "descent"})
        assert fine.ok and seen == [{"maneuver": "descent"}]


def test_a_query_nobody_answers_in_time_has_no_reply_not_an_error_reply() -> None:
    """issue 10: Zenoh's own "Timeout" error reply was taken for the simulator's refusal (409,
    where the docs promise 504)."""
    endpoint = loopback_endpoint(free_tcp_port())
    release = threading.Event()

    def slow(request: object) -> dict:
        release.wait(10.0)
        return {"late": True}

    with (
        open_session(session_config("peer", listen=[endpoint]), handle_signals=False) as server,
        open_session(session_config("peer", connect=[endpoint]), handle_signals=False) as client,
    ):
        serve_json(server.session, keys.sim_control("heli1"), slow)
        fast = serve_json(server.session, keys.sim_control("heli2"), lambda request: {"ok": True})
        assert wait_until(
            lambda: bool(query_json(client.session, keys.sim_control("heli2"), timeout_s=2)), 60
        )
        fast.undeclare()
        try:
            # Zenoh answers a time-out from the querier's session, or from the remote one when an
            # earlier query still occupies its queryable: neither is a reply.
            for _ in range(3):
                assert query_json(client.session, keys.sim_control("heli1"), {"x": 1}, timeout_s=0.3) == []
        finally:
            release.set()


# --------------------------------------------------------------------------
# Heartbeats


def test_heartbeat_publishes_valid_status_with_counters_host_and_states() -> None:
    endpoint = loopback_endpoint(free_tcp_port())
    states: list[str] = []
    with (
        open_session(session_config("peer", listen=[endpoint]), handle_signals=False) as hub,
        open_session(session_config("peer", connect=[endpoint]), handle_signals=False) as service,
    ):
        hub.session.declare_subscriber(
            keys.status("recorder-7"),
            lambda s: states.append(Status.model_validate_json(s.payload.to_bytes()).state),
        )
        heartbeat = Heartbeat(
            service.session,
            "recorder-7",
            "recorder",
            period_s=0.05,
            counters=lambda: {"written": 3},
            detail=lambda: {"file": "a.mcap"},
        )
        with heartbeat:
            heartbeat.set_state("running")
            status = wait_for_status(hub.session, keys.status("recorder-7"), timeout_s=20)
            assert status is not None
            assert status.vehicle == "recorder-7" and status.service == "recorder"
            assert status.counters["written"] == 3
            assert status.counters["zenoh_transports_opened"] >= 1
            assert status.detail["zenoh_transports"] >= 1
            assert status.detail["file"] == "a.mcap"
            assert status.detail["pid"] == os.getpid()
            assert isinstance(status.detail["host"], str) and status.detail["host"]
            blocks = status.detail["python_blocks"]
            assert isinstance(blocks, int) and blocks > 1000  # this interpreter's objects
            # glibc (this machine, the images): the C allocator's memory in use and kept free
            assert status.detail["malloc_in_use_kb"] > 0 and status.detail["malloc_free_kb"] >= 0
        assert wait_until(lambda: "stopping" in states, 60)
    assert "running" in states


def test_wait_for_status_gives_none_when_nobody_reports() -> None:
    with open_session(
        session_config("peer", listen=[loopback_endpoint(free_tcp_port())]), handle_signals=False
    ) as live:
        assert wait_for_status(live.session, keys.status("nobody"), timeout_s=0.2) is None


# --------------------------------------------------------------------------
# Router and probe (processes)


def test_router_forwards_between_clients_and_answers_the_probe(tmp_path: Path) -> None:
    endpoint = loopback_endpoint(free_tcp_port())
    client = session_config("client", connect=[endpoint])
    with ProcessGroup(tmp_path) as group:
        group.spawn("router", ["router", "--listen", endpoint])
        probe = subprocess.run(
            cli_command(
                [
                    *("probe", "--key", "rotorstate/router/status", "--timeout-s", "30"),
                    *("--mode", "client", "--connect", endpoint),
                ]
            ),
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )
        assert probe.returncode == 0, probe.stderr + group.log("router")
        assert "router (router) running" in probe.stdout
        received: list[int] = []
        with (
            open_session(client, handle_signals=False) as one,
            open_session(client, handle_signals=False) as two,
        ):
            one.session.declare_subscriber(
                keys.ALL_MEASUREMENTS,
                lambda s: received.append(Measurement.model_validate_json(s.payload.to_bytes()).seq),
            )
            publisher = json_publisher(two.session, keys.measurements("heli1"))
            assert wait_for_subscribers(publisher, 20)
            for seq in range(20):
                publisher.put(encode(measurement(seq)))
            assert wait_until(lambda: len(received) == 20, 60)
        assert received == list(range(20))
        assert group.stop("router") == 0, group.log("router")


def test_a_client_started_before_its_router_waits_for_it(tmp_path: Path) -> None:
    """Compose and launchers start clients and router together: the client must retry."""
    endpoint = loopback_endpoint(free_tcp_port())
    probe_args = ["probe", "--key", "rotorstate/router/status", "--timeout-s", "30"]
    probe = subprocess.Popen(
        cli_command([*probe_args, "--mode", "client", "--connect", endpoint]),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        with ProcessGroup(tmp_path) as group:
            # The probe runs (its session is connecting) before the router starts listening.
            assert probe.poll() is None
            group.spawn("router", ["router", "--listen", endpoint])
            out, err = probe.communicate(timeout=120)
            assert probe.returncode == 0, err + group.log("router")
            assert "router (router) running" in out
    finally:
        if probe.poll() is None:
            probe.kill()
            probe.communicate()


def test_probe_fails_when_no_service_runs() -> None:
    endpoint = loopback_endpoint(free_tcp_port())
    with open_session(session_config("peer", listen=[endpoint]), handle_signals=False):
        result = runner.invoke(
            app, ["probe", "--service", "recorder", "--timeout-s", "0.3", "--connect", endpoint]
        )
    assert result.exit_code == 1
    assert "no running service" in result.output


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["recorder", "--dir", "x", "--connect", "localhost:7447"], "invalid Zenoh endpoint"),
        (["probe", "--mode", "broker"], "unknown Zenoh mode"),
        (["recorder", "--dir", "x", "--key", "a//b"], "not a valid Zenoh key expression"),
        (["recorder", "--dir", "x", "--name", "a/b"], "invalid name"),
        (["recorder", "--dir", "x", "--fsync-s", "0"], "--fsync-s must be"),
        (["replay", "f.mcap", "--rate", "fast"], "--rate must be"),
    ],
)
def test_command_line_mistakes_give_one_error_line(args: list[str], message: str) -> None:
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    assert message in result.output
    assert "Traceback" not in result.output


def test_router_on_a_port_in_use_exits_1_with_a_message() -> None:
    endpoint = loopback_endpoint(free_tcp_port())
    with open_session(session_config("peer", listen=[endpoint]), handle_signals=False):
        result = runner.invoke(app, ["router", "--listen", endpoint])
    assert result.exit_code == 1, result.output
    assert "cannot open Zenoh session" in result.output
    assert "Traceback" not in result.output
