"""Soak: ``rotorstate up`` with 8 vehicles for 30 minutes; memory, loss and latency over time.

Run: ``.venv/bin/python benchmarks/bench_soak.py [--vehicles 8] [--minutes 30] [--sample-s 10]``
(not in CI: it takes the whole duration; prints one JSON object, docs/benchmarks.md "Soak").

It starts ``rotorstate up --vehicles N`` (sim, observer, recorder, dashboard, on a free port)
and joins its mesh with a Zenoh peer that subscribes every measurement and estimate:

* **Loss.** Per vehicle, measurements whose seq is missing (a gap in what the driver received)
  and measurements never answered by an estimate or an Error (counted from the vehicle's first
  answer; the last second of the run is left out, its answers may be in flight). The services'
  own counters are reported too: the observer's ``measurements_missed``, the recorder's
  ``messages_missed`` and ``backlog_dropped``, the dashboard's ``backlog_dropped`` and
  ``backlog_max`` (its decoding queue's high-water mark), the launcher's ``restarts`` and the
  sim's ``late_resyncs``.
* **Latency.** Estimate receive time minus measurement receive time, both at the driver: p50,
  p99, max per minute and over the run. The observer gets each measurement straight from the
  sim, like the driver, so an answer can reach the driver before its measurement does (then
  the figure is negative; how often is reported). The observer's own in-process p50/p99 (its
  Status, worker dequeue to publish) are sampled every minute too.
* **Memory.** RSS of every service (pids from their Status) and of the launcher, sampled every
  ``--sample-s``. Growth = median RSS of the last 5 minutes over the median of minutes 2-7
  (the first two minutes are warm-up: caches, the history buffers of the dashboard filling).
  ``largest_step`` gives each service's largest rise between two samples, with its heartbeat
  before and after: ``python_blocks`` (the interpreter's objects) and its own counters, to
  tell Python objects or a queue's high-water mark from memory outside them.
"""

from __future__ import annotations

import argparse
import array
import json
import signal
import sys
import tempfile
import threading
import time
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import zenoh
from common import cpu_seconds, load_average, machine_info

from services.contract.messages import Status
from services.transport.config import free_tcp_port, loopback_endpoint, session_config
from services.transport.process import ProcessGroup, wait_until
from services.transport.session import open_session

WARMUP_MIN = 2.0
WINDOW_MIN = 5.0
OWN_COUNTERS = (
    "measurements_missed",
    "messages_missed",
    "backlog_dropped",
    "backlog_max",
    "restarts",
    "late_resyncs",
)
"""Counters of the services' Status reported in ``loss.services``."""


MEMORY_DETAIL = ("python_blocks", "malloc_in_use_kb", "malloc_free_kb")
"""Heartbeat details of a service's memory, sampled with its RSS (``python_blocks_per_5_minutes``
and the like)."""


def rss_bytes(pid: int) -> int | None:
    """Resident set size of a process [B] (Linux /proc), None when it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


class Soak:
    """The driver's subscriptions and per-minute statistics."""

    def __init__(self, session: zenoh.Session) -> None:
        self.lock = threading.Lock()
        self.t0 = time.monotonic()
        self.pending: dict[tuple[str, int], float] = {}
        self.last_seq: dict[str, int] = {}
        self.first_answer: dict[str, int] = {}
        self.early: dict[tuple[str, int], float] = {}
        self.answered_first = 0
        self.gaps = 0
        self.measured = 0
        self.answered = 0
        self.latency_ms: dict[int, array.array[float]] = {}
        self.status: dict[str, Status] = {}
        session.declare_subscriber("rotorstate/*/measurements", self._on_measurement)
        session.declare_subscriber("rotorstate/*/estimates", self._on_answer)
        session.declare_subscriber("rotorstate/*/errors", self._on_answer)
        session.declare_subscriber("rotorstate/*/status", self._on_status)

    def _on_measurement(self, sample: zenoh.Sample) -> None:
        now = time.monotonic()
        vehicle = str(sample.key_expr).split("/")[1]
        seq = json.loads(sample.payload.to_bytes())["seq"]
        with self.lock:
            last = self.last_seq.get(vehicle)
            if last is not None and seq > last + 1:
                self.gaps += seq - last - 1
            self.last_seq[vehicle] = seq
            self.measured += 1
            answered_at = self.early.pop((vehicle, seq), None)
            if answered_at is not None:  # its answer came first (a shorter path): negative latency
                self.answered += 1
                self.answered_first += 1
                self._latency(answered_at, now)
            else:
                self.pending[(vehicle, seq)] = now

    def _on_answer(self, sample: zenoh.Sample) -> None:
        now = time.monotonic()
        message = json.loads(sample.payload.to_bytes())
        vehicle = str(sample.key_expr).split("/")[1]
        seq = message["seq"] if str(sample.key_expr).endswith("/estimates") else message.get("offending_seq")
        if seq is None:
            return
        with self.lock:
            self.first_answer.setdefault(vehicle, seq)
            sent = self.pending.pop((vehicle, seq), None)
            if sent is None:
                self.early[(vehicle, seq)] = now
            else:
                self.answered += 1
                self._latency(now, sent)

    def _latency(self, answered_at: float, measured_at: float) -> None:
        minute = int((answered_at - self.t0) // 60)
        self.latency_ms.setdefault(minute, array.array("d")).append((answered_at - measured_at) * 1e3)

    def _on_status(self, sample: zenoh.Sample) -> None:
        status = Status.model_validate_json(sample.payload.to_bytes())
        with self.lock:
            self.status[status.vehicle] = status

    def unanswered(self, older_than_s: float = 1.0) -> int:
        """Measurements from each vehicle's first answer on, unanswered after ``older_than_s``."""
        now = time.monotonic()
        with self.lock:
            return sum(
                1
                for (v, s), t in self.pending.items()
                if v in self.first_answer and s >= self.first_answer[v] and now - t > older_than_s
            )

    def pids(self) -> dict[str, int]:
        with self.lock:
            return {
                n: s.detail["pid"] for n, s in self.status.items() if isinstance(s.detail.get("pid"), int)
            }


def percentiles(values: Any) -> dict[str, float] | None:
    a = np.asarray(values, dtype=np.float64)
    if not a.size:
        return None
    return {
        "n": int(a.size),
        "p50_ms": round(float(np.percentile(a, 50)), 2),
        "p99_ms": round(float(np.percentile(a, 99)), 2),
        "max_ms": round(float(a.max()), 1),
    }


def context(status: Status | None) -> dict[str, Any]:
    """What a service's last heartbeat said that may explain its memory: ``python_blocks``
    (the interpreter's objects) and the :data:`OWN_COUNTERS` it has."""
    if status is None:
        return {}
    found: dict[str, Any] = {k: v for k, v in status.counters.items() if k in OWN_COUNTERS}
    for key in MEMORY_DETAIL:
        if key in status.detail:
            found[key] = status.detail[key]
    return found


def largest_step(series: list[tuple[float, int, dict[str, Any]]]) -> dict[str, Any]:
    """The largest rise of RSS between two consecutive samples, with the heartbeat context
    before and after it (did the Python objects or a queue's high-water mark rise with it?)."""
    k = max(range(1, len(series)), key=lambda i: series[i][1] - series[i - 1][1])
    (t0, r0, c0), (t1, r1, c1) = series[k - 1], series[k]
    return {
        "t_min": [round(t0 / 60, 2), round(t1 / 60, 2)],
        "rss_mb": round((r1 - r0) / 2**20, 1),
        "before": c0,
        "after": c1,
    }


def growth(series: list[tuple[float, int]]) -> dict[str, Any]:
    """RSS growth of one service: median of the last window over the median after warm-up."""
    t_end = series[-1][0]
    early = [r for t, r in series if WARMUP_MIN * 60 <= t < (WARMUP_MIN + WINDOW_MIN) * 60]
    late = [r for t, r in series if t >= t_end - WINDOW_MIN * 60]
    if not early or not late:
        return {"samples": len(series)}
    e, lt = float(np.median(early)), float(np.median(late))
    return {
        "rss_early_mb": round(e / 2**20, 1),
        "rss_late_mb": round(lt / 2**20, 1),
        "growth_percent": round(100.0 * (lt - e) / e, 2),
        "rss_max_mb": round(max(r for _, r in series) / 2**20, 1),
        "samples": len(series),
        # a ratchet (steps at load peaks, then flat) or a leak (a steady climb)?
        "rss_mb_per_5_minutes": per_5_minutes(series, scale=2**20),
    }


def per_5_minutes(series: list[tuple[float, int]], scale: float) -> list[float]:
    """Median of ``value / scale`` in each 5 minutes of ``(t_s, value)`` samples."""
    t_end = series[-1][0]
    return [
        round(float(np.median([v for t, v in series if m * 60 <= t < (m + 5) * 60])) / scale, 1)
        for m in range(0, int(t_end // 60) + 1, 5)
        if any(m * 60 <= t < (m + 5) * 60 for t, _ in series)
    ]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Soak of rotorstate up: memory, loss and latency.")
    parser.add_argument("--vehicles", type=int, default=8)
    parser.add_argument("--minutes", type=float, default=30.0)
    parser.add_argument("--sample-s", type=float, default=10.0, help="RSS sampling period [s]")
    parser.add_argument("--no-dashboard", action="store_true")
    args = parser.parse_args(argv)
    result: dict[str, Any] = {
        "machine": {
            **machine_info(zenoh=metadata.version("eclipse-zenoh")),
            "load_average_before": load_average(),
        },
        "vehicles": args.vehicles,
        "minutes": args.minutes,
    }
    endpoint = loopback_endpoint(free_tcp_port())
    with tempfile.TemporaryDirectory() as tmp, ProcessGroup(tmp) as group:
        up_args = ["up", "--vehicles", str(args.vehicles), "--record-dir", f"{tmp}/rec"]
        up_args += ["--log-dir", f"{tmp}/logs", "--listen", endpoint, "--port", str(free_tcp_port())]
        up_args += ["--viser-port", str(free_tcp_port())]
        if args.no_dashboard:
            up_args.append("--no-dashboard")
        up = group.spawn("up", up_args)
        if not wait_until(lambda: "rotorstate is up" in group.log("up") or up.poll() is not None, 300):
            raise SystemExit(group.log("up")[-3000:])
        if up.poll() is not None:
            raise SystemExit(group.log("up")[-3000:])
        rss: dict[str, list[tuple[float, int]]] = {"launcher": []}
        timeline: dict[str, list[tuple[float, int, dict[str, Any]]]] = {}
        loads: list[list[float]] = []
        in_process: dict[int, list[tuple[float, float]]] = {}
        with open_session(session_config("peer", connect=[endpoint]), handle_signals=False) as live:
            soak = Soak(live.session)
            end = soak.t0 + args.minutes * 60.0
            cpu0 = {}
            while time.monotonic() < end and up.poll() is None:
                t = time.monotonic() - soak.t0
                pids = {**soak.pids(), "launcher": up.pid}
                with soak.lock:
                    beats = dict(soak.status)
                for name, pid in pids.items():
                    cpu0.setdefault(name, (pid, cpu_seconds(pid), time.monotonic()))
                    value = rss_bytes(pid)
                    if value is not None:
                        rss.setdefault(name, []).append((t, value))
                        timeline.setdefault(name, []).append((t, value, context(beats.get(name))))
                loads.append(load_average())
                with soak.lock:
                    observer = soak.status.get("observer")
                if observer is not None and "latency_p99_us" in observer.detail:
                    detail = observer.detail
                    sample = (float(detail["latency_p50_us"]), float(detail["latency_p99_us"]))
                    in_process.setdefault(int(t // 60), []).append(sample)
                time.sleep(args.sample_s)
            time.sleep(2.0)
            unanswered = soak.unanswered()
            with soak.lock:
                status = dict(soak.status)
                by_minute = {m: percentiles(v) for m, v in sorted(soak.latency_ms.items())}
                every = np.concatenate([np.asarray(v) for v in soak.latency_ms.values()] or [np.zeros(0)])
                measured, answered, gaps = soak.measured, soak.answered, soak.gaps
                answered_first = soak.answered_first
            cores = {
                n: round((cpu_seconds(pid) - c) / (time.monotonic() - t), 3)
                for n, (pid, c, t) in cpu0.items()
                if rss_bytes(pid) is not None
            }
        up.send_signal(signal.SIGTERM)
        up.wait(timeout=120)
    counters = {name: s.counters for name, s in status.items()}
    own = {}
    for name, c in counters.items():
        for key in OWN_COUNTERS:
            if key in c:
                own[f"{name}.{key}"] = c[key]
    result["loss"] = {
        "measurements_received": measured,
        "measurement_seq_gaps": gaps,
        "answered": answered,
        "answer_received_before_its_measurement": answered_first,
        "unanswered": unanswered,
        "services": own,
    }
    result["latency"] = {"all": percentiles(every), "per_minute": by_minute}
    p99 = [v["p99_ms"] for v in by_minute.values() if v]
    result["latency"]["p99_per_minute_range_ms"] = [min(p99), max(p99)] if p99 else None
    medians = {m: np.median(np.array(v), axis=0) for m, v in sorted(in_process.items())}
    result["latency"]["observer_in_process_us_per_minute"] = {
        m: {"p50": round(float(p[0]), 1), "p99": round(float(p[1]), 1)} for m, p in medians.items()
    }
    result["memory"] = {name: growth(series) for name, series in rss.items() if series}
    for name, series in timeline.items():
        if len(series) > 1:
            result["memory"][name]["largest_step"] = largest_step(series)
        for key in MEMORY_DETAIL:
            values = [(t, c[key]) for t, _, c in series if key in c]
            if values:
                result["memory"][name][f"{key}_per_5_minutes"] = per_5_minutes(values, scale=1.0)
    result["cpu_cores"] = cores
    result["machine"]["load_average_after"] = load_average()
    result["machine"]["load_average_1min_range"] = [min(x[0] for x in loads), max(x[0] for x in loads)]
    json.dump(result, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
