"""``rotorstate up``: the whole live system as processes on one machine.

The launcher opens its own Zenoh session first (the embedded default: peer mode on loopback,
the first process listening on ``tcp/127.0.0.1:7447``), so every service it starts joins the
local mesh with no flags. It starts the recorder, the observer(s), the noise service, the
Foxglove bridge (not in secure mode, and on loopback only) and the dashboard, waits
until each reports ``running`` on its status key, then starts the sim process(es) (which wait
for subscribers of their measurements, so nothing is lost), prints what runs where, and
supervises (:mod:`services.supervisor`): a service that dies is started again, with a back-off
after fast failures, and only repeated fast failures stop everything with exit status 1. The
launcher publishes its own Status on ``rotorstate/launcher/status`` (restarts per service).
SIGTERM or Ctrl-C stops every service (SIGTERM, then SIGKILL after a grace period) and exits 0.

Scale-out: ``observers`` instances each answer one shard of the vehicles
(:mod:`services.observer.shards`: every vehicle exactly once), and ``sim_processes`` sims each
fly a contiguous block of the fleet (``--first-vehicle``), as one fleet would. A mixed fleet
(``UpSettings.vehicle_airframes``) passes each sim process the airframes of its own vehicles;
without ``model`` the observers choose each vehicle's model from the airframe its measurements
name (docs/live-system.md, "Mixed fleets").

Secure mode (``UpSettings.secure``, :mod:`services.transport.security`): the launcher's session
is the Zenoh router instead (a TLS listener only, mutual TLS, user/password, access control) and
every service, restarted ones included, connects to it as a client with its role's
configuration file.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import zenoh
from pydantic import ValidationError

from services.contract.messages import Status
from services.foxglove_bridge import DEFAULT_HOST as FOXGLOVE_HOST
from services.foxglove_bridge import DEFAULT_PORT as FOXGLOVE_PORT
from services.sim.airframe import DEFAULT_AIRFRAME
from services.sim.sensors import DEFAULT_PROFILE
from services.supervisor import GaveUpError, RestartPolicy, Supervisor
from services.transport import keys
from services.transport.config import TransportSettings
from services.transport.heartbeat import Heartbeat
from services.transport.process import ProcessGroup
from services.transport.security import SecureSystem
from services.transport.session import open_session

logger = logging.getLogger(__name__)

STOP_TIMEOUT_S = 5.0
"""Grace period of each service between SIGTERM and SIGKILL [s]."""
POLL_S = 0.1
"""Period of the supervision loop [s]."""
LAUNCHER_NAME = "launcher"
"""Status key name of the launcher (``rotorstate/launcher/status``)."""
MAX_OBSERVERS = 8
"""Most observer processes ``up`` starts."""
MAX_SIM_PROCESSES = 8
"""Most sim processes ``up`` starts."""
RECORD_FILE_S = 600.0
"""Length of each of the recorder's files under ``up`` [s] (``--record-file-s``): a file is
finished, indexed and closed every 10 minutes, which also bounds the recorder's memory (an MCAP
writer keeps each chunk's index, one a second, until the file's summary is written:
docs/benchmarks.md, "Soak")."""


class LaunchError(RuntimeError):
    """A service did not come up or died."""


@dataclass(frozen=True)
class UpSettings:
    """What ``rotorstate up`` starts (see the command's help for each option)."""

    vehicles: int = 1
    record_dir: Path | None = Path("flights/recordings")
    record_file_s: float | None = RECORD_FILE_S
    speedup: float = 1.0
    dashboard: bool = True
    host: str = "127.0.0.1"
    port: int = 8000
    viser_port: int = 8080
    foxglove: bool = True
    foxglove_port: int = FOXGLOVE_PORT
    model: Path | None = None
    models_dir: Path | None = None
    airframe: str = DEFAULT_AIRFRAME
    vehicle_airframes: tuple[tuple[str, str], ...] = ()
    log_dir: Path = Path("flights/logs")
    start_timeout_s: float = 60.0
    duration_s: float | None = None
    sensors: str = DEFAULT_PROFILE
    observers: int = 1
    sim_processes: int = 1
    restart: RestartPolicy = field(default_factory=RestartPolicy)
    extra_sim_args: tuple[str, ...] = field(default_factory=tuple)
    secure: SecureSystem | None = None


class StatusBoard:
    """Latest Status of every service, from a subscription to ``rotorstate/*/status``."""

    def __init__(self, session: zenoh.Session) -> None:
        self._latest: dict[str, Status] = {}
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber(keys.ALL_STATUS, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        try:
            status = Status.model_validate_json(sample.payload.to_bytes())
        except (ValidationError, ValueError):
            return
        with self._lock:
            self._latest[status.vehicle] = status

    def get(self, name: str) -> Status | None:
        with self._lock:
            return self._latest.get(name)

    def close(self) -> None:
        self._sub.undeclare()


def child_transport_args(transport: TransportSettings | None) -> list[str]:
    """Zenoh options of the services so that they join the launcher's session.

    Embedded default: none (each service finds the launcher on the default port). Explicit
    listen endpoints: the services connect to them and listen on a free loopback port. Otherwise
    (a router, a configuration file): the services get the launcher's own options.
    """
    if transport is None or transport.is_auto:
        return []
    if transport.listen and transport.mode in (None, "peer") and transport.config_file is None:
        args = []
        for endpoint in transport.listen:
            args += ["--connect", endpoint.replace("0.0.0.0", "127.0.0.1")]
        return [*args, "--listen", "tcp/127.0.0.1:0"]
    return transport.to_args()


@dataclass(frozen=True)
class Planned:
    """One service process of the plan: its name, ``rotorstate`` arguments and role."""

    name: str
    args: list[str]
    role: str


def instance_names(role: str, count: int) -> list[str]:
    """``[role]`` for one instance, else ``role-0`` .. ``role-(count-1)``."""
    return [role] if count == 1 else [f"{role}-{i}" for i in range(count)]


def split_fleet(vehicles: int, processes: int) -> list[tuple[int, int]]:
    """(first vehicle number, count) of each sim process: contiguous blocks, sizes differing by 1."""
    base, extra = divmod(vehicles, processes)
    blocks, first = [], 1
    for i in range(processes):
        count = base + (1 if i < extra else 0)
        blocks.append((first, count))
        first += count
    return blocks


def plan(s: UpSettings) -> list[Planned]:
    """The service processes in start order; the sims come last."""
    out: list[Planned] = []
    if s.record_dir is not None:
        rotation = [] if s.record_file_s is None else ["--max-seconds", repr(s.record_file_s)]
        out.append(Planned("recorder", ["recorder", "--dir", str(s.record_dir), *rotation], "recorder"))
    for i, name in enumerate(instance_names("observer", s.observers)):
        args = ["observer", "--name", name, "--shard", f"{i}/{s.observers}"]
        if s.model is not None:
            args += ["--model", str(s.model)]
        if s.models_dir is not None:
            args += ["--models-dir", str(s.models_dir)]
        out.append(Planned(name, args, "observer"))
    out.append(Planned("noise", ["noise-service"], "noise"))
    if s.foxglove and not s.secure:  # no role for it in the secure system (docs/foxglove.md)
        bridge = ["foxglove", "--host", FOXGLOVE_HOST, "--port", str(s.foxglove_port)]
        out.append(Planned("foxglove", bridge, "foxglove"))
    if s.dashboard:
        dash = ["dashboard", "--host", s.host, "--port", str(s.port), "--viser-port", str(s.viser_port)]
        if s.record_dir is not None:
            dash += ["--recordings", str(s.record_dir)]
        out.append(Planned("dashboard", dash, "dashboard"))
    names = instance_names("sim", s.sim_processes)
    for name, (first, count) in zip(names, split_fleet(s.vehicles, s.sim_processes), strict=True):
        sim = ["sim", "--service-name", name, "--vehicles", str(count), "--first-vehicle", str(first)]
        sim += ["--speedup", str(s.speedup), "--sensors", s.sensors, "--airframe", s.airframe]
        block = {f"sim{k}" for k in range(first, first + count)}
        sim += [
            a for v, airframe in s.vehicle_airframes if v in block for a in ("--airframe", f"{v}={airframe}")
        ]
        sim += list(s.extra_sim_args)
        if s.duration_s is not None:
            sim += ["--duration-s", str(s.duration_s * s.speedup), "--no-loop"]
        out.append(Planned(name, sim, "sim"))
    return out


def _wait_running(board: StatusBoard, group: ProcessGroup, name: str, timeout_s: float) -> Status:
    deadline = time.monotonic() + timeout_s
    pid = group.processes[name].pid
    while time.monotonic() < deadline:
        status = board.get(name)
        if status is not None and status.state == "running" and status.detail.get("pid") == pid:
            return status
        code = group.processes[name].poll()
        if code is not None:
            raise LaunchError(f"{name} exited with status {code} while starting:\n{_tail(group, name)}")
        time.sleep(0.05)
    raise LaunchError(f"{name} did not report running within {timeout_s:.0f} s:\n{_tail(group, name)}")


def _tail(group: ProcessGroup, name: str, lines: int = 15) -> str:
    return "\n".join(group.log(name).splitlines()[-lines:])


def _where(s: UpSettings, item: Planned, status: Status) -> str:
    pid = status.detail.get("pid", "?")
    if item.role == "dashboard":
        return f"http://{s.host}:{s.port}/ (3D view on port {s.viser_port}), pid {pid}"
    if item.role == "foxglove":
        port = status.detail.get("ws_port", s.foxglove_port)
        return f"ws://{FOXGLOVE_HOST}:{port} (Foxglove: open connection, docs/foxglove.md), pid {pid}"
    if item.role == "recorder":
        return f"recording rotorstate/** into {s.record_dir}/, pid {pid}"
    if item.role == "sim":
        return f"{status.detail.get('vehicles', '?')} at 50 Hz, speedup {s.speedup:g}, pid {pid}"
    if item.role == "observer" and s.observers > 1:
        return f"shard {status.detail.get('shard', '?')} of the vehicles, pid {pid}"
    return f"pid {pid}"


def _recorder_hint(board: StatusBoard, s: UpSettings, name: str) -> None:
    """Log where the file a dead recorder left without its footer is, and how to repair it."""
    status = board.get(name)
    file = status.detail.get("file") if status is not None else None
    if s.record_dir is None or not isinstance(file, str) or not file:
        return
    path = s.record_dir / file
    fixed = path.with_name(path.stem + "-recovered.mcap")
    logger.warning(
        "%s left %s unfinished (no footer); `rotorstate mcap recover %s --out %s` restores it "
        "up to its last complete chunk; the restarted recorder writes a new file",
        name,
        path,
        path,
        fixed,
    )


def run_up(settings: UpSettings, transport: TransportSettings | None = None) -> int:
    """Run the live system until stopped; return the exit status (0 clean, 1 a service failed)."""
    settings.log_dir.mkdir(parents=True, exist_ok=True)
    if settings.record_dir is not None:
        settings.record_dir.mkdir(parents=True, exist_ok=True)
    items = plan(settings)
    roles = {item.name: item.role for item in items}
    secure = settings.secure
    session_settings = secure.router_config() if secure else transport
    with open_session(session_settings) as live, ProcessGroup(settings.log_dir) as group:
        board = StatusBoard(live.session)

        def is_running(name: str, pid: int) -> bool:
            status = board.get(name)
            return status is not None and status.state == "running" and status.detail.get("pid") == pid

        def on_death(name: str, _exit: str) -> None:
            if roles.get(name) == "recorder":
                _recorder_hint(board, settings, name)

        supervisor = Supervisor(
            group,
            settings.restart,
            is_running=is_running,
            tail=lambda name: _tail(group, name, 5),
            on_death=on_death,
        )
        heartbeat = Heartbeat(
            live.session, LAUNCHER_NAME, "launcher", counters=supervisor.counters, detail=supervisor.detail
        )
        heartbeat.start()
        started: list[tuple[Planned, Status]] = []
        sims = [item.name for item in items if item.role == "sim"]
        code = 0
        try:
            if secure:
                logger.info(
                    "Zenoh router on %s: mutual TLS, user/password, access control", ", ".join(secure.listen)
                )
            for item in items:
                if live.shutdown.is_set():
                    break
                logger.info("starting %s: rotorstate %s", item.name, " ".join(item.args))
                zenoh_args = secure.service_args(item.role) if secure else child_transport_args(transport)
                may_finish = item.role == "sim" and settings.duration_s is not None
                supervisor.start(item.name, [*item.args, *zenoh_args], may_finish=may_finish)
                started.append((item, _wait_running(board, group, item.name, settings.start_timeout_s)))
            if not live.shutdown.is_set():
                heartbeat.set_state("running")
                logger.info("rotorstate is up (logs in %s/):", settings.log_dir)
                for item, status in started:
                    logger.info("  %-11s %s", item.name, _where(settings, item, status))
                if secure:
                    logger.info(
                        "  outside consumers: --zenoh-config %s --connect %s",
                        secure.client_file("viewer"),
                        secure.connect,
                    )
                logger.info("a service that dies is restarted; stop with Ctrl-C or SIGTERM")
            while not live.shutdown.is_set():
                supervisor.poll()
                if settings.duration_s is not None and supervisor.all_finished(sims):
                    logger.info("flight finished")
                    break
                live.shutdown.wait(POLL_S)
        except (LaunchError, GaveUpError) as exc:
            logger.error("%s", exc)
            code = 1
        finally:
            heartbeat.set_state("stopping")
            board.close()
            logger.info("stopping %d service(s)", len(group.processes))
            # Stop the sims first so the recorder and observers see their last messages.
            order = ("sim", "dashboard", "foxglove", "observer", "noise", "recorder")
            for role in order:
                for name in (n for n, r in roles.items() if r == role and n in group.processes):
                    group.stop(name, STOP_TIMEOUT_S)
            codes = group.stop_all(STOP_TIMEOUT_S)
            heartbeat.stop()
            bad = {n: c for n, c in codes.items() if c not in (0, -15)}
            if bad and code == 0 and not live.shutdown.is_set():
                logger.warning("services stopped with status %s", bad)
            logger.info("stopped")
    return code
