"""One dashboard process: Zenoh feed, viser server, FastAPI app under uvicorn, and the update loop.

:func:`run_dashboard` opens the Zenoh session (closing it on SIGTERM/SIGINT, see
:mod:`services.transport.session`), starts the :class:`~dashboard.feed.ZenohFeed`,
the viser server (its own HTTP/WebSocket thread, ``viser_port``) with the
:class:`~dashboard.scene.Scene` and :class:`~dashboard.panel.Panel`, and uvicorn
serving :func:`dashboard.app.create_app` in a thread (``port``). The main thread
runs :class:`LiveView`: at ``update_hz`` it pushes new data to the charts and the
3D scene, at ``readout_hz`` the HTML readouts, at ``trail_hz`` the trails. A Status
heartbeat on ``rotorstate/<name>/status`` (service ``dashboard``) reports
``running`` once both servers listen, so ``rotorstate up`` and ``rotorstate probe``
see it.

The FastAPI server binds ``host`` (default loopback only); bound to any other address it
needs credentials (:func:`dashboard.access.check_exposure`). The viser server always binds
loopback: browsers reach the 3D view through the FastAPI server (``/viser``, under the same
authentication, Origin check and client cap), never directly. A port already in use is an
error (:class:`DashboardError`), not a silent move to another port.

uvicorn runs with :class:`_WebSocketProtocol`: a WebSocket whose handler has ended (a client
dropped as too slow, say) is aborted after :data:`ABORT_AFTER_S` if its peer still has not
read what is queued, instead of holding the connection open for as long as the peer likes.
"""

from __future__ import annotations

import logging
import math
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import uvicorn
import viser
import zenoh
from uvicorn.protocols.websockets.websockets_sansio_impl import WebSocketsSansIOProtocol

from dashboard.access import AccessSettings, Credentials, ExposureError, check_exposure
from dashboard.app import AppSettings, create_app
from dashboard.clients import ClientSlots
from dashboard.control import ControlPath
from dashboard.feed import ZenohFeed
from dashboard.noise_panel import NoisePanel
from dashboard.panel import Panel, PanelSettings
from dashboard.scene import Scene, SceneSettings, VehicleView
from dashboard.store import LiveStore, StoreSettings
from services.transport.config import TransportSettings
from services.transport.heartbeat import Heartbeat
from services.transport.memory import release_free_memory
from services.transport.session import open_session
from services.transport.shutdown import Shutdown

__all__ = ["DashboardError", "DashboardSettings", "LiveView", "bind_socket", "http_server", "run_dashboard"]

logger = logging.getLogger(__name__)

VISER_HOST = "127.0.0.1"
"""Where the viser server listens, whatever ``host`` is (reached through ``/viser``)."""
TRIM_EVERY_S = 60.0
"""Period of handing the C allocator's free pages back to the system [s] (its freed memory
otherwise stays resident: services/transport/memory.py)."""
ABORT_AFTER_S = 5.0
"""A WebSocket still open this long after its handler ended is aborted [s]."""


class _WebSocketProtocol(WebSocketsSansIOProtocol):
    """uvicorn's WebSocket protocol, aborting a connection its handler is done with.

    After the handler returns uvicorn closes the transport, which waits until the peer has
    read every byte queued; a peer that never reads would keep the connection for ever.
    """

    async def run_asgi(self) -> None:
        try:
            await super().run_asgi()
        finally:
            self.loop.call_later(ABORT_AFTER_S, self.transport.abort)


class DashboardError(RuntimeError):
    """The dashboard cannot start (a port in use, a server that did not come up); for users."""


@dataclass(frozen=True)
class DashboardSettings:
    """Everything ``rotorstate dashboard`` can set.

    Attributes:
        host: Address both servers bind (``0.0.0.0``: every interface).
        port: FastAPI port (0: any free port).
        viser_port: viser port (0: any free port).
        recordings_dir: Recorder directory served by ``/api/recordings``.
        update_hz: Chart and scene refresh rate [Hz].
        readout_hz: HTML readout refresh rate [Hz].
        trail_hz: Trail refresh rate [Hz].
        name: Service name (status key ``rotorstate/<name>/status``).
        credentials: Required of every client (required when ``host`` is not loopback).
        allowed_origins: Origins allowed besides the page's own (a reverse proxy's).
        max_clients: WebSocket clients at once [-].
        max_body_bytes: Longest request body [B].
        store, panel, scene: Options of the parts.
    """

    host: str = "127.0.0.1"
    port: int = 8000
    viser_port: int = 8080
    recordings_dir: Path | None = None
    update_hz: float = 20.0
    readout_hz: float = 4.0
    trail_hz: float = 4.0
    name: str = "dashboard"
    credentials: Credentials | None = None
    allowed_origins: tuple[str, ...] = ()
    max_clients: int = 32
    max_body_bytes: int = 64 * 1024
    store: StoreSettings = field(default_factory=StoreSettings)
    panel: PanelSettings = field(default_factory=PanelSettings)
    scene: SceneSettings = field(default_factory=SceneSettings)


def http_server(app: Any) -> uvicorn.Server:
    """The uvicorn server of the dashboard's app (run it with ``sockets=[bind_socket(...)]``)."""
    config = uvicorn.Config(app, log_level="warning", access_log=False, lifespan="off", ws=_WebSocketProtocol)
    return uvicorn.Server(config)


def bind_socket(host: str, port: int) -> socket.socket:
    """A listening TCP socket on ``(host, port)``.

    Raises:
        DashboardError: The address is in use or cannot be bound.
    """
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise DashboardError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    sock.listen(128)
    sock.set_inheritable(True)
    return sock


def _free_check(host: str, port: int) -> None:
    """Fail early if ``port`` is taken (viser would silently move to the next port)."""
    if port != 0:
        bind_socket(host, port).close()


class LiveView:
    """Pushes the store's state to the panel and the scene at fixed rates.

    Args:
        server: viser server.
        store: Live state.
        panel: GUI.
        scene: 3D scene.
        settings: Rates and trail options.
        noise_panel: The rotor-noise panel (None: not shown).
    """

    def __init__(
        self,
        server: viser.ViserServer,
        store: LiveStore,
        panel: Panel,
        scene: Scene,
        settings: DashboardSettings,
        noise_panel: NoisePanel | None = None,
    ) -> None:
        self.server = server
        self.store = store
        self.panel = panel
        self.scene = scene
        self.settings = settings
        self.frames = 0
        """Frames drawn [-]."""
        self.failures = 0
        """Frames that failed [-] (logged with their traceback the 1st, 10th, 100th ... time)."""
        self.noise_panel = noise_panel
        self._next_readout = 0.0
        self._next_trail = 0.0
        self._next_prune = 0.0

    def frame(self, now: float | None = None) -> None:
        """Draw one frame (never raises: a drawing problem is logged and the loop goes on)."""
        now = time.monotonic() if now is None else now
        readouts = now >= self._next_readout
        trails = now >= self._next_trail
        if readouts:
            self._next_readout = now + 1.0 / self.settings.readout_hz
        if trails:
            self._next_trail = now + 1.0 / self.settings.trail_hz
        try:
            if now >= self._next_prune:
                self._next_prune = now + 1.0
                self.store.prune()
            with self.server.atomic():
                self.panel.update(readouts=readouts)
                if readouts and self.noise_panel is not None:
                    self.noise_panel.update(self.panel.selected(), now)
                views = {}
                for name, (truth, measurement, active) in self.store.poses().items():
                    trail = risk = None
                    if trails:
                        trail, risk = self.store.trail_risk(
                            name,
                            trail_s=self.settings.scene.trail_s,
                            trail_points=self.settings.scene.trail_points,
                        )
                    views[name] = VehicleView(truth, measurement, trail, active, risk)
                self.scene.update(views, self.panel.selected(), update_trails=trails)
            self.frames += 1
        except Exception:
            self.failures += 1
            if math.log10(self.failures).is_integer():
                logger.exception("dashboard frame failed (%d failures so far)", self.failures)


def run_dashboard(
    settings: DashboardSettings,
    transport: TransportSettings | zenoh.Config | None = None,
    *,
    on_ready: Callable[[str, str], None] | None = None,
) -> None:
    """Run the dashboard until SIGTERM/SIGINT.

    Args:
        settings: Ports, directories and rates.
        transport: How to reach Zenoh (default: the embedded loopback mesh).
        on_ready: Called with (page URL, viser URL) once both servers listen.

    Raises:
        DashboardError: A port is in use, a server did not start, or ``host`` is not
            loopback and no credentials are set.
        services.transport.config.TransportConfigError: The Zenoh session cannot open.
    """
    try:
        check_exposure(settings.host, settings.credentials)
    except ExposureError as exc:
        raise DashboardError(str(exc)) from None
    if settings.viser_port != 0 and settings.viser_port == settings.port:
        raise DashboardError(f"--port and --viser-port are both {settings.port}")
    http_socket = bind_socket(settings.host, settings.port)
    try:
        _free_check(VISER_HOST, settings.viser_port)
        with open_session(transport if transport is not None else TransportSettings()) as live:
            _serve(settings, live.session, live.shutdown, http_socket, on_ready)
    finally:
        http_socket.close()


def _serve(
    settings: DashboardSettings,
    session: zenoh.Session,
    shutdown: Shutdown,
    http_socket: socket.socket,
    on_ready: Callable[[str, str], None] | None,
) -> None:
    store = LiveStore(settings.store)
    feed = ZenohFeed(session, store).start()
    viser_server = viser.ViserServer(host=VISER_HOST, port=settings.viser_port, verbose=False)
    uv_server: uvicorn.Server | None = None
    thread: threading.Thread | None = None
    try:
        viser_port = viser_server.get_port()
        if settings.viser_port not in (0, viser_port):
            raise DashboardError(
                f"viser could not listen on port {settings.viser_port} (it took {viser_port})"
            )
        scene = Scene(viser_server, settings.scene)
        app_settings = AppSettings(
            recordings_dir=settings.recordings_dir,
            viser_port=viser_port,
            access=AccessSettings(
                credentials=settings.credentials,
                allowed_origins=settings.allowed_origins,
                max_body_bytes=settings.max_body_bytes,
            ),
            max_clients=settings.max_clients,
        )
        control = ControlPath(
            feed,
            store.has_vehicle,
            rate_hz=app_settings.control_rate_hz,
            burst=app_settings.control_burst,
            timeout_s=app_settings.command_timeout_s,
        )
        slots = ClientSlots(settings.max_clients)
        panel = Panel(
            viser_server,
            store,
            feed,
            settings.panel,
            on_follow=lambda on: setattr(scene, "follow", on),
            on_tilt_gain=lambda gain: setattr(scene, "tilt_gain", gain),
            control=control,
        )
        noise_panel = NoisePanel(viser_server, store)
        view = LiveView(viser_server, store, panel, scene, settings, noise_panel)
        app = create_app(store, feed, app_settings, control=control, slots=slots)
        uv_server = http_server(app)
        thread = threading.Thread(target=uv_server.run, kwargs={"sockets": [http_socket]}, daemon=True)
        thread.start()
        deadline = time.monotonic() + 15.0
        while not uv_server.started:
            if not thread.is_alive() or time.monotonic() > deadline:
                raise DashboardError("the HTTP server did not start")
            time.sleep(0.02)
        http_port = http_socket.getsockname()[1]
        shown = "127.0.0.1" if settings.host in ("0.0.0.0", "::") else settings.host
        page, viser_url = f"http://{shown}:{http_port}/", f"http://{VISER_HOST}:{viser_port}/"
        logger.info("dashboard on %s (viser on %s)", page, viser_url)

        memory_trims = [0]  # times the allocator released memory (the frame loop counts them)

        def counters() -> dict[str, int]:
            return {
                "memory_trims": memory_trims[0],
                "received": feed.received,
                "invalid": feed.invalid,
                "backlog_dropped": feed.backlog_dropped,
                "backlog_max": feed.backlog_max,
                "frames": view.frames,
                "chart_updates": panel.chart_updates,
                "frame_failures": view.failures,
                "vehicles": len(store.vehicle_names()),
                **slots.counters(),
                "control_rate_limited": control.limiter.refused,
                **{f"refused_{reason}": n for reason, n in app.state.refused.items()},
            }

        def detail() -> dict[str, str | int | float]:
            return {
                "http_port": http_port,
                "viser_port": viser_port,
                "clients": len(viser_server.get_clients()),
            }

        with Heartbeat(session, settings.name, "dashboard", counters=counters, detail=detail) as heartbeat:
            heartbeat.set_state("running")
            if on_ready is not None:
                on_ready(page, viser_url)
            period = 1.0 / settings.update_hz
            next_frame = time.monotonic()
            next_trim = next_frame + TRIM_EVERY_S
            while not shutdown.wait(max(0.0, next_frame - time.monotonic())):
                view.frame()
                next_frame += period
                now = time.monotonic()
                if next_frame < now - period:  # fell behind: do not try to catch up
                    next_frame = now
                if now >= next_trim:  # the allocator's freed pages back to the system
                    next_trim = now + TRIM_EVERY_S
                    if release_free_memory():
                        memory_trims[0] += 1
            logger.info("dashboard stopping (%s)", shutdown.reason)
    finally:
        if uv_server is not None:
            uv_server.should_exit = True
        if thread is not None:
            thread.join(timeout=5.0)
        viser_server.stop()
        feed.close()
