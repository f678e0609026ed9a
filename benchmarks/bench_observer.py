"""Observer service speed on loopback: latency measurement -> estimate and throughput, against a bare echo.

Run: ``.venv/bin/python benchmarks/bench_observer.py [--model MODEL.json] [--duration-s 10]
[--rounds N] [--only 1x1kHz] [--baseline CHECKOUT]`` (prints one JSON object; the figures are
recorded in docs/benchmarks.md, "Observer service").

The driver (this process) opens a Zenoh session listening on a free loopback port and
publishes Measurement payloads (pre-encoded, congestion control BLOCK) on
``rotorstate/<vehicle>/measurements``; it subscribes ``rotorstate/*/estimates`` and notes the
monotonic receive time of every answer. Two targets run in turn as separate processes
connected to it:

* ``echo``: a bare Zenoh echo, a minimal Python subscriber whose callback republishes each
  payload unchanged on ``rotorstate/<vehicle>/estimates`` (this script with ``--serve-echo``);
* ``observer``: ``rotorstate observer`` with the given model (default: the shipped model, else
  the golden test model).

Scenarios, for each target: paced streams (every vehicle publishes one sample per tick,
vehicles of a tick back to back) at 4 x 50 Hz, 10 x 50 Hz and 1 x 1 kHz, latency = receive
time of the answer minus send time of its measurement (matched by vehicle and seq), p50 /
p99 / max; and a burst of ``--burst`` messages sent as fast as the driver can, throughput =
messages / (last answer - first send), with the number answered (lost = sent - answered). The
observer's own Status heartbeat, read after each scenario, gives its in-process latency
(worker dequeue to publish, over its last 2048 samples) and its counters. The machine's load
average is recorded: other work on the machine shows up directly in these numbers.

On a shared machine one run's overhead moves by tens of microseconds with the machine's state,
so ``--rounds N`` runs the targets N times, interleaved, and reports each round's overhead
(target p50 minus the same round's echo p50) and their median; ``--baseline CHECKOUT`` adds the
observer of another rotorstate checkout (a ``git worktree`` of an older commit, run with this
interpreter and the same model) to every round, so a change is measured against its parent
under the same conditions.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import threading
import time
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import zenoh
from common import load_average, machine_info

from services.contract.messages import Measurement, Status
from services.observer.model_file import DEFAULT_MODEL_PATH
from services.observer.service import LATENCY_WINDOW
from services.transport.config import free_tcp_port, loopback_endpoint, session_config
from services.transport.heartbeat import wait_for_status
from services.transport.process import cli_command, stop_process, wait_until
from services.transport.publish import json_publisher, wait_for_subscribers
from services.transport.session import open_session

GOLDEN_MODEL = Path(__file__).resolve().parents[1] / "tests" / "data" / "golden" / "model.json"
SCENARIOS = (("4x50Hz", 4, 50.0), ("10x50Hz", 10, 50.0), ("1x1kHz", 1, 1000.0))
WAIT_S = 60.0


DATA_BUS = {"n_x": 0.0, "n_y": 0.0, "n_z": 1.0, "theta0_rad": 0.16, "theta1s_rad": -0.03, "theta1c_rad": 0.01}
DATA_BUS |= {"phi_rad": 0.0, "theta_rad": 0.0, "p_rad_s": 0.0, "q_rad_s": 0.0, "r_rad_s": 0.0}
DATA_BUS |= {"vertical_speed_m_s": 0.0}
"""Data-bus fields of a level flight: the shipped data-bus default reads them (without them it
answers every measurement with an Error, and the paced scenarios wait for estimates in vain)."""


def measurement_payload(vehicle: str, seq: int) -> bytes:
    """A valid measurement (30 m/s, sea-level-ish, level flight) of ``vehicle`` with ``seq``."""
    return (
        Measurement(
            vehicle=vehicle,
            seq=seq,
            t_s=0.02 * seq,
            a0_rad=0.07,
            a1s_rad=0.01 + 1e-7 * (seq % 1000),
            b1s_rad=-0.004,
            rho_kg_m3=1.2,
            weight_n=85000.0,
            theta_tr_rad=0.12,
            airspeed_m_s=30.0 + 0.001 * (seq % 1000),
            altitude_m=300.0,
            oat_k=286.0,
            **DATA_BUS,
        )
        .model_dump_json(by_alias=True)
        .encode()
    )


# --------------------------------------------------------------------------
# The bare echo (child process)


def serve_echo(endpoint: str, mode: str | None = "peer", config_file: Path | None = None) -> None:
    """Republish every measurement on the vehicle's estimates key until SIGTERM/SIGINT
    (a peer connecting to ``endpoint``, or the given mode and Zenoh configuration file)."""
    with open_session(session_config(mode, connect=[endpoint], config_file=config_file)) as live:
        session = live.session
        publishers: dict[str, zenoh.Publisher] = {}
        lock = threading.Lock()

        def on_sample(sample: zenoh.Sample) -> None:
            key = str(sample.key_expr)
            out = key[: -len("measurements")] + "estimates"
            publisher = publishers.get(out)
            if publisher is None:
                with lock:
                    publisher = publishers.get(out) or json_publisher(session, out)
                    publishers[out] = publisher
            publisher.put(sample.payload.to_bytes())

        subscriber = session.declare_subscriber("rotorstate/*/measurements", on_sample)
        try:
            live.shutdown.wait()
        finally:
            subscriber.undeclare()
            for publisher in publishers.values():
                publisher.undeclare()


# --------------------------------------------------------------------------
# The driver


class Driver:
    """Publishes measurements and times the answers."""

    def __init__(self, session: zenoh.Session) -> None:
        self.session = session
        self.answers: list[tuple[str, bytes, int]] = []
        self.status: list[bytes] = []
        session.declare_subscriber(
            "rotorstate/*/estimates",
            lambda s: self.answers.append((str(s.key_expr), s.payload.to_bytes(), time.monotonic_ns())),
        )
        session.declare_subscriber(
            "rotorstate/observer/status", lambda s: self.status.append(s.payload.to_bytes())
        )
        self.publishers: dict[str, zenoh.Publisher] = {}

    def in_process_latency(self) -> dict[str, Any]:
        """The observer's own dequeue-to-publish p50/p99 [us] from its next heartbeat."""
        seen = len(self.status)
        wait_until(lambda: len(self.status) > seen, 5.0)
        detail = Status.model_validate_json(self.status[-1]).detail
        return {
            "p50": round(float(detail.get("latency_p50_us", float("nan"))), 1),
            "p99": round(float(detail.get("latency_p99_us", float("nan"))), 1),
            "window_samples": LATENCY_WINDOW,
        }

    def publisher(self, vehicle: str) -> zenoh.Publisher:
        if vehicle not in self.publishers:
            self.publishers[vehicle] = json_publisher(self.session, f"rotorstate/{vehicle}/measurements")
        return self.publishers[vehicle]

    def _collect(self, sent: dict[tuple[str, int], int]) -> tuple[np.ndarray, int]:
        """Latencies [us] of the answers to ``sent``; and the number answered."""
        wait_until(lambda: len(self.answers) >= len(sent), WAIT_S, poll_s=0.01)
        time.sleep(0.2)  # late duplicates would show up here
        latencies = []
        for key, payload, received in self.answers:
            vehicle = key.split("/")[1]
            seq = json.loads(payload)["seq"]
            t = sent.get((vehicle, seq))
            if t is not None:
                latencies.append((received - t) / 1e3)
        return np.array(latencies), len(self.answers)

    def paced(self, vehicles: int, rate_hz: float, duration_s: float, seq0: int) -> dict[str, Any]:
        names = [f"v{i}" for i in range(vehicles)]
        ticks = round(duration_s * rate_hz)
        payloads = [[measurement_payload(v, seq0 + k) for v in names] for k in range(ticks)]
        pubs = [self.publisher(v) for v in names]
        self.answers.clear()
        sent: dict[tuple[str, int], int] = {}
        start = time.monotonic()
        for k in range(ticks):
            delay = start + k / rate_hz - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            for name, pub, data in zip(names, pubs, payloads[k], strict=True):
                sent[(name, seq0 + k)] = time.monotonic_ns()
                pub.put(data)
        latencies, answered = self._collect(sent)
        return {
            "sent": len(sent),
            "answered": answered,
            "p50_us": round(float(np.percentile(latencies, 50)), 1) if latencies.size else None,
            "p99_us": round(float(np.percentile(latencies, 99)), 1) if latencies.size else None,
            "max_us": round(float(latencies.max()), 1) if latencies.size else None,
        }

    def burst(self, n: int, vehicles: int, seq0: int) -> dict[str, Any]:
        names = [f"v{i}" for i in range(vehicles)]
        pubs = [self.publisher(v) for v in names]
        payloads = [measurement_payload(names[i % vehicles], seq0 + i // vehicles) for i in range(n)]
        self.answers.clear()
        start = time.monotonic_ns()
        for i, data in enumerate(payloads):
            pubs[i % vehicles].put(data)
        sent_done = time.monotonic_ns()
        wait_until(lambda: len(self.answers) >= n, WAIT_S, poll_s=0.01)
        time.sleep(0.2)
        answered = len(self.answers)
        last = max((t for _, _, t in self.answers), default=start)
        elapsed = (last - start) / 1e9
        return {
            "sent": n,
            "answered": answered,
            "lost": n - answered,
            "send_msgs_per_s": round(n / ((sent_done - start) / 1e9)),
            "msgs_per_s": round(answered / elapsed) if elapsed > 0 else None,
        }


def run_target(
    driver: Driver, args: argparse.Namespace, command: list[str], observer: bool
) -> dict[str, Any]:
    """Start a target process (``command``), measure every scenario, stop it with SIGTERM."""
    with tempfile.TemporaryFile() as log:
        process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)
        try:
            out = measure(driver, args, process, observer)
        finally:
            stop_process(process)
        if process.returncode != 0:
            log.seek(0)
            raise SystemExit(f"target exited with {process.returncode}: {log.read()[-2000:]!r}")
    return out


def measure(
    driver: Driver, args: argparse.Namespace, process: subprocess.Popen[bytes], observer: bool
) -> dict[str, Any]:
    """Every scenario against a running target."""
    if not wait_for_subscribers(driver.publisher("v0"), WAIT_S) or process.poll() is not None:
        raise SystemExit("the target did not subscribe")
    if observer and wait_for_status(driver.session, "rotorstate/observer/status", timeout_s=WAIT_S) is None:
        raise SystemExit("the observer did not report running")
    driver.paced(10, 50.0, 1.0, seq0=0)  # warm-up: publishers declared on both sides
    out: dict[str, Any] = {}
    for i, (label, vehicles, rate) in enumerate(SCENARIOS):
        if getattr(args, "only", None) and label not in args.only:
            continue
        out[label] = driver.paced(vehicles, rate, args.duration_s, seq0=(i + 1) * 10_000_000)
        if observer:
            out[label]["in_process_latency_us"] = driver.in_process_latency()
    out["burst"] = driver.burst(args.burst, 10, seq0=90_000_000)
    if observer:
        out["burst"]["in_process_latency_us"] = driver.in_process_latency()
        status = Status.model_validate_json(driver.status[-1])
        out["counters"] = {k: v for k, v in status.counters.items() if v}
    return out


def baseline_command(checkout: Path, args: list[str]) -> list[str]:
    """``rotorstate ARGS`` from the code of another checkout, with this interpreter."""
    code = f"import sys; sys.path.insert(0, {str(checkout)!r}); from services.cli import main; main()"
    return [sys.executable, "-c", code, *args]


def overheads(rounds: list[dict[str, Any]], target: str) -> dict[str, Any]:
    """Per scenario: ``target`` p50 minus the same round's echo p50 [us], each round and the median."""
    out: dict[str, Any] = {}
    for label, _, _ in SCENARIOS:
        each = [
            round(r[target][label]["p50_us"] - r["echo"][label]["p50_us"], 1)
            for r in rounds
            if label in r[target]
            and r[target][label]["p50_us"] is not None
            and r["echo"][label]["p50_us"] is not None
        ]
        if each:
            out[label] = {"median": round(float(np.median(each)), 1), "rounds": each}
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Observer service latency and throughput on loopback.")
    parser.add_argument("--model", type=Path, default=None, help="model file (default: shipped, else golden)")
    parser.add_argument("--duration-s", type=float, default=10.0, help="length of each paced scenario [s]")
    parser.add_argument("--burst", type=int, default=50_000, help="messages of the throughput burst")
    parser.add_argument("--rounds", type=int, default=1, help="interleaved rounds of the targets (medians)")
    labels = [label for label, _, _ in SCENARIOS]
    parser.add_argument("--only", action="append", choices=labels, help="paced scenario(s) to run")
    parser.add_argument(
        "--baseline", type=Path, default=None, help="also the observer of this checkout, in every round"
    )
    parser.add_argument("--serve-echo", metavar="ENDPOINT", help=argparse.SUPPRESS)
    parser.add_argument("--echo-mode", default="peer", help=argparse.SUPPRESS)
    parser.add_argument("--echo-config", type=Path, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.serve_echo:
        serve_echo(args.serve_echo, None if args.echo_config else args.echo_mode, args.echo_config)
        return
    model = args.model or (DEFAULT_MODEL_PATH if DEFAULT_MODEL_PATH.is_file() else GOLDEN_MODEL)
    endpoint = loopback_endpoint(free_tcp_port())
    result: dict[str, Any] = {
        "machine": {
            **machine_info(zenoh=metadata.version("eclipse-zenoh")),
            "load_average_before": load_average(),
        },
        "model": model.name,
        "duration_s": args.duration_s,
    }
    if args.rounds < 1:
        parser.error("--rounds must be >= 1")
    if args.baseline is not None and not (args.baseline / "services" / "cli.py").is_file():
        parser.error(f"--baseline {args.baseline}: not a rotorstate checkout")
    observer_args = ["--log-level", "WARNING", "observer", "--model", str(model), "--connect", endpoint]
    targets = {
        "echo": [sys.executable, str(Path(__file__).resolve()), "--serve-echo", endpoint],
        "observer": cli_command(observer_args),
    }
    if args.baseline is not None:
        targets["baseline"] = baseline_command(args.baseline.resolve(), observer_args)
        result["baseline"] = str(args.baseline)
    rounds: list[dict[str, Any]] = []
    with open_session(session_config("peer", listen=[endpoint]), handle_signals=False) as live:
        driver = Driver(live.session)
        for _ in range(args.rounds):
            rounds.append({name: run_target(driver, args, c, name != "echo") for name, c in targets.items()})
    result["machine"]["load_average_after"] = load_average()
    if args.rounds == 1:
        result.update(rounds[0])
    else:
        result["rounds"] = rounds
    for target in targets:
        if target == "echo":
            continue
        each = overheads(rounds, target)
        result[f"{target}_p50_overhead_us"] = {label: v["median"] for label, v in each.items()}
        if args.rounds > 1:
            result[f"{target}_p50_overhead_us_per_round"] = {label: v["rounds"] for label, v in each.items()}
        ratios = [
            r[target]["burst"]["msgs_per_s"] / r["echo"]["burst"]["msgs_per_s"]
            for r in rounds
            if r[target]["burst"]["msgs_per_s"] and r["echo"]["burst"]["msgs_per_s"]
        ]
        result[f"{target}_throughput_vs_echo"] = round(float(np.median(ratios)), 3) if ratios else None
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
