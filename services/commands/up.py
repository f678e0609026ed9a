"""``rotorstate up``: start the whole live system (the README's first command)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

from services.cli import app
from services.commands.airframes import FleetAirframeOption, fleet_airframes
from services.commands.errors import user_error
from services.commands.secure import secure_system
from services.commands.sensor_options import SensorsOption
from services.commands.zenoh_options import transport_from_options
from services.foxglove_bridge import DEFAULT_PORT as FOXGLOVE_PORT
from services.launcher import MAX_OBSERVERS, MAX_SIM_PROCESSES, RECORD_FILE_S, UpSettings, run_up
from services.sim.sensors import DEFAULT_PROFILE
from services.transport.config import TransportConfigError
from services.transport.options import (
    ConnectOption,
    ListenOption,
    ModeOption,
    ZenohConfigOption,
)
from services.transport.security import DEFAULT_SECURE_DIR


@app.command("up")
def up_command(
    vehicles: Annotated[int, typer.Option(help="Number of simulated vehicles.")] = 1,
    record_dir: Annotated[Path, typer.Option(help="Directory of the recorder's MCAP files.")] = Path(
        "flights/recordings"
    ),
    no_recorder: Annotated[bool, typer.Option("--no-recorder", help="Do not record.")] = False,
    record_file_s: Annotated[
        float,
        typer.Option(help="Start a new recording file every this many seconds \\[s]; 0: one file per run."),
    ] = RECORD_FILE_S,
    speedup: Annotated[float, typer.Option(help="Simulated seconds per wall-clock second.")] = 1.0,
    no_dashboard: Annotated[bool, typer.Option("--no-dashboard", help="Do not start the dashboard.")] = False,
    host: Annotated[
        str, typer.Option(help="Dashboard address; 0.0.0.0 exposes it on the network.")
    ] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="Dashboard web port.")] = 8000,
    viser_port: Annotated[int, typer.Option(help="Dashboard 3D-view port.")] = 8080,
    foxglove_port: Annotated[
        int, typer.Option(help="Foxglove bridge WebSocket port (always on loopback; docs/foxglove.md).")
    ] = FOXGLOVE_PORT,
    no_foxglove: Annotated[
        bool, typer.Option("--no-foxglove", help="Do not start the Foxglove bridge.")
    ] = False,
    model: Annotated[
        Path | None,
        typer.Option(help="Observer model for every vehicle (default: each airframe's shipped model)."),
    ] = None,
    models_dir: Annotated[
        Path | None,
        typer.Option(
            help="Directory of the observer's per-airframe models <airframe>.json (default: the shipped "
            "services/observer/models/)."
        ),
    ] = None,
    airframe: FleetAirframeOption = None,
    sensors: SensorsOption = DEFAULT_PROFILE,
    duration_s: Annotated[
        float | None, typer.Option(help="Fly this long \\[s of wall clock], then stop everything.")
    ] = None,
    log_dir: Annotated[Path, typer.Option(help="Directory of the services' logs.")] = Path("flights/logs"),
    observers: Annotated[
        int, typer.Option(help="Observer processes; each answers its share of the vehicles.")
    ] = 1,
    sim_processes: Annotated[
        int, typer.Option(help="Sim processes; each flies a contiguous block of the vehicles.")
    ] = 1,
    mode: ModeOption = None,
    listen: ListenOption = None,
    connect: ConnectOption = None,
    zenoh_config: ZenohConfigOption = None,
    secure: Annotated[
        bool,
        typer.Option(
            "--secure",
            help="Zenoh with mutual TLS, user/password and access control: this process is the router "
            "(on --listen, default tls/127.0.0.1:7447), every service its client with its role.",
            rich_help_panel="Zenoh",
        ),
    ] = False,
    secure_dir: Annotated[
        Path,
        typer.Option(
            help="With --secure: PKI and per-role Zenoh files (created if empty, else reused and checked).",
            rich_help_panel="Zenoh",
        ),
    ] = DEFAULT_SECURE_DIR,
) -> None:
    """Start sim, observer, recorder, dashboard, Foxglove bridge; restart one that dies; Ctrl-C stops all."""
    if not 1 <= vehicles <= 16:
        user_error("--vehicles must be within 1..16")
    if not (math.isfinite(speedup) and 0.1 <= speedup <= 10.0):
        user_error("--speedup must be within 0.1..10")
    if model is not None and not model.is_file():
        user_error(f"--model {model}: no such file")
    if models_dir is not None and not models_dir.is_dir():
        user_error(f"--models-dir {models_dir}: no such directory")
    if model is not None and models_dir is not None:
        user_error("--model (one model for every vehicle) and --models-dir exclude each other")
    if duration_s is not None and not duration_s > 0:
        user_error("--duration-s must be positive")
    if not (math.isfinite(record_file_s) and record_file_s >= 0):
        user_error(f"--record-file-s must be a finite number >= 0 (0: one file per run), got {record_file_s}")
    default_airframe, vehicle_airframes = fleet_airframes(
        airframe, [f"sim{i}" for i in range(1, vehicles + 1)], sensors
    )
    if not 0 <= foxglove_port <= 65535:
        user_error("--foxglove-port must be within 0..65535")
    if not 1 <= observers <= MAX_OBSERVERS:
        user_error(f"--observers must be within 1..{MAX_OBSERVERS}")
    if not 1 <= sim_processes <= min(MAX_SIM_PROCESSES, vehicles):
        user_error(f"--sim-processes must be within 1..{MAX_SIM_PROCESSES} and at most --vehicles")
    if secure:
        if mode is not None or connect or zenoh_config is not None:
            user_error("--secure runs its own router: drop --mode, --connect and --zenoh-config")
        system = secure_system(secure_dir, listen)
    else:
        system = None
    transport = None if secure else transport_from_options(mode, listen, connect, zenoh_config)
    settings = UpSettings(
        vehicles=vehicles,
        record_dir=None if no_recorder else record_dir,
        record_file_s=record_file_s or None,
        speedup=speedup,
        dashboard=not no_dashboard,
        host=host,
        port=port,
        viser_port=viser_port,
        foxglove=not no_foxglove,
        foxglove_port=foxglove_port,
        model=model,
        models_dir=models_dir,
        airframe=default_airframe,
        vehicle_airframes=tuple(vehicle_airframes.items()),
        log_dir=log_dir,
        duration_s=duration_s,
        sensors=sensors,
        observers=observers,
        sim_processes=sim_processes,
        secure=system,
    )
    try:
        code = run_up(settings, transport)
    except TransportConfigError as exc:  # e.g. the listen port is taken
        user_error(str(exc), code=1)
    raise typer.Exit(code)
