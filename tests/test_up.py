"""``rotorstate up``: every service starts and reports healthy, every measurement is answered
and recorded, and the launcher stops everything cleanly on SIGTERM or when a service dies."""

from __future__ import annotations

import collections
import json
import signal
from pathlib import Path

import pytest
from mcap.reader import make_reader
from typer.testing import CliRunner

from services.cli import app
from services.contract.messages import Status
from services.launcher import UpSettings, child_transport_args, plan, split_fleet
from services.transport.config import TransportSettings, free_tcp_port, loopback_endpoint
from services.transport.process import ProcessGroup, wait_until


def _up(group: ProcessGroup, tmp_path: Path, *extra: str):
    port = free_tcp_port()
    return group.spawn(
        "up",
        [
            "up",
            "--vehicles", "2",
            "--no-dashboard",
            "--record-dir", str(tmp_path / "rec"),
            "--log-dir", str(tmp_path / "logs"),
            "--listen", loopback_endpoint(port),
            "--foxglove-port", str(free_tcp_port()),
            *extra,
        ],
    )  # fmt: skip


def test_child_transport_args() -> None:
    assert child_transport_args(None) == []
    assert child_transport_args(TransportSettings()) == []
    explicit = TransportSettings(listen=("tcp/0.0.0.0:9000",))
    assert child_transport_args(explicit) == [
        "--connect",
        "tcp/127.0.0.1:9000",
        "--listen",
        "tcp/127.0.0.1:0",
    ]
    routed = TransportSettings(mode="client", connect=("tcp/router:7447",))
    assert child_transport_args(routed) == ["--mode", "client", "--connect", "tcp/router:7447"]


def test_the_fleet_is_split_into_contiguous_blocks() -> None:
    assert split_fleet(4, 2) == [(1, 2), (3, 2)]
    assert split_fleet(7, 3) == [(1, 3), (4, 2), (6, 2)]
    assert split_fleet(1, 1) == [(1, 1)]


def test_a_mixed_fleet_gives_each_sim_process_the_airframes_of_its_vehicles() -> None:
    settings = UpSettings(
        vehicles=4,
        sim_processes=2,
        record_dir=None,
        dashboard=False,
        airframe="prouty_example",
        vehicle_airframes=(("sim2", "uh60a"), ("sim3", "uh60a")),
    )
    sims = [item.args for item in plan(settings) if item.role == "sim"]
    airframes = [[a[i + 1] for i, token in enumerate(a) if token == "--airframe"] for a in sims]
    assert airframes == [["prouty_example", "sim2=uh60a"], ["prouty_example", "sim3=uh60a"]]
    observers = [item.args for item in plan(settings) if item.role == "observer"]
    assert all("--model" not in args for args in observers)  # each airframe's model, chosen live


def test_the_recorder_starts_a_new_file_every_ten_minutes_unless_told_otherwise() -> None:
    """``up`` rotates the recording (which bounds the recorder's memory, docs/benchmarks.md "Soak");
    ``--record-file-s 0`` keeps one file per run; a bad value is a one-line error."""

    def recorder_args(settings: UpSettings) -> list[str]:
        (recorder,) = [item.args for item in plan(settings) if item.role == "recorder"]
        return recorder

    assert recorder_args(UpSettings())[-2:] == ["--max-seconds", "600.0"]
    assert "--max-seconds" not in recorder_args(UpSettings(record_file_s=None))
    for bad in ("-1", "nan", "inf"):
        result = CliRunner().invoke(app, ["up", "--record-file-s", bad])
        assert result.exit_code == 2 and "--record-file-s must be" in result.output, result.output


@pytest.mark.slow
def test_up_runs_a_flight_and_records_every_answer(tmp_path: Path) -> None:
    with ProcessGroup(tmp_path) as group:
        proc = _up(group, tmp_path, "--duration-s", "8", "--speedup", "1")
        assert proc.wait(timeout=240) == 0, group.log("up")
    log = group.log("up")
    assert "rotorstate is up" in log and "stopped" in log
    (recording,) = (tmp_path / "rec").glob("*.mcap")
    with open(recording, "rb") as stream:
        topics = collections.Counter(ch.topic for _, ch, _ in make_reader(stream).iter_messages())
    for vehicle in ("sim1", "sim2"):
        n = topics[f"rotorstate/{vehicle}/measurements"]
        assert n == 400  # 8 s at 50 Hz
        assert topics[f"rotorstate/{vehicle}/truth"] == n
        assert topics[f"rotorstate/{vehicle}/estimates"] == n
        assert topics[f"rotorstate/{vehicle}/noise"] == n  # the noise service answers every estimate
    for service in ("sim", "observer", "noise", "foxglove", "recorder"):
        assert topics[f"rotorstate/{service}/status"] >= 1


@pytest.mark.slow
def test_sigterm_stops_everything(tmp_path: Path) -> None:
    with ProcessGroup(tmp_path) as group:
        proc = _up(group, tmp_path)
        assert wait_until(lambda: "rotorstate is up" in group.log("up") or proc.poll() is not None, 240)
        assert proc.poll() is None, group.log("up")
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 0, group.log("up")
    logs = tmp_path / "logs"
    for service in ("sim", "observer", "noise", "foxglove", "recorder"):
        text = (logs / f"{service}.log").read_text()
        assert "Traceback" not in text, text
    # The recording was finished (indexed) by the recorder's clean stop.
    (recording,) = (tmp_path / "rec").glob("*.mcap")
    with open(recording, "rb") as stream:
        assert make_reader(stream).get_summary() is not None


@pytest.mark.slow
def test_a_dying_service_stops_the_launcher_with_status_1(tmp_path: Path) -> None:
    with ProcessGroup(tmp_path) as group:
        proc = _up(group, tmp_path, "--model", str(tmp_path / "up.log"))  # not a model file
        assert proc.wait(timeout=240) == 1, group.log("up")
    assert "observer exited with status" in group.log("up")


@pytest.mark.slow
def test_observers_and_sims_split_the_fleet_and_every_measurement_is_answered_once(tmp_path: Path) -> None:
    with ProcessGroup(tmp_path) as group:
        proc = _up(
            group,
            tmp_path,
            "--vehicles",
            "4",
            "--observers",
            "2",
            "--sim-processes",
            "2",
            "--duration-s",
            "6",
        )
        assert proc.wait(timeout=400) == 0, group.log("up")
    (recording,) = (tmp_path / "rec").glob("*.mcap")
    seqs: dict[str, list[int]] = collections.defaultdict(list)
    last_status: dict[str, Status] = {}
    with open(recording, "rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages():
            if channel.topic.endswith("/status"):
                status = Status.model_validate_json(message.data)
                last_status[status.vehicle] = status
            elif not channel.topic.startswith("_raw"):
                seqs[channel.topic].append(json.loads(message.data)["seq"])
    for vehicle in ("sim1", "sim2", "sim3", "sim4"):
        measured = seqs[f"rotorstate/{vehicle}/measurements"]
        assert len(measured) == 300  # 6 s at 50 Hz
        assert sorted(seqs[f"rotorstate/{vehicle}/estimates"]) == sorted(measured)  # each exactly once
        assert sorted(seqs[f"rotorstate/{vehicle}/truth"]) == sorted(measured)
    observers = [last_status[f"observer-{i}"].counters for i in range(2)]
    assert [c["estimates"] for c in observers] == [600, 600]  # sim1, sim3 | sim2, sim4
    assert [c["other_shard"] for c in observers] == [600, 600]
    assert last_status["sim-0"].detail["vehicles"] == "sim1,sim2"
    assert last_status["sim-1"].detail["vehicles"] == "sim3,sim4"
    assert last_status["launcher"].counters["restarts"] == 0
