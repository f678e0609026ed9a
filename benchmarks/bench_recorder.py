"""Recorder speed: the MCAP writer in process, and ``rotorstate recorder`` end to end on loopback
against a bare Zenoh subscriber.

Run: ``.venv/bin/python benchmarks/bench_recorder.py [--n 200000] [--kinds measurements truth]
[--memory-only]`` (prints one JSON object; the figures are recorded in docs/benchmarks.md,
"Recorder" and "Soak").

Payloads are pre-encoded Measurement (about 300 B) and Truth (about 1.2 kB) JSON texts in the
canonical wire form, values with 10 significant digits (what a live stream looks like: every message
different, so zstd sees realistic data), spread over 10 vehicles.

1. **Writer in process**: :class:`~services.recorder.writer.RecordingWriter` writes
   ``--writer-n`` samples into a temporary directory (zstd chunks, default chunking and fsync),
   including finishing the file; messages/s and payload MB/s, and the cost of the channel
   classification alone per message.
2. **End to end**: this process (the publisher) opens a Zenoh peer listening on a free loopback
   port and publishes ``--n`` messages as fast as it can (congestion control BLOCK) to a target
   process connected to it, after 1000 warm-up messages. Targets, in turn and in the same run:

   * ``bare``: a minimal Python subscriber whose callback only counts and notes the receive
     time (this script with ``--serve-count``), the baseline;
   * ``recorder``: ``rotorstate recorder`` into a temporary directory.

   Receive throughput = messages received / (last receive - first receive), receive times
   taken in the target (for the recorder: the MCAP ``log_time`` of the messages, read back
   from the file). The recorder's callback only queues, so it can receive faster than it
   writes; its sustained figure is the **write rate**: the burst's messages in the chunks
   already handed to the OS when the last full chunk was written / (that time - first
   receive), chunk write times from polling the file size every 2 ms (see :func:`read_back`).
   The file is read back after SIGTERM and every (topic, seq) sent is looked for: ``lost``
   and ``duplicates`` count the differences. ``written_by_s``: first receive to the first
   Status heartbeat reporting every message written (heartbeats come once a second, so up to
   1 s late); ``backlog_max_seen`` the largest queue the heartbeats showed; ``cpu_s`` the
   target's user + system CPU time from the burst's start to the end of the wait.
3. **Summary memory** (first, and alone with ``--memory-only``): what the writer holds until a
   file is finished, one file against 10-minute files (:func:`bench_index_memory`).

The publisher and the target share the machine: on 2 cores the publisher takes about one.
The machine's load average is recorded: other work on the machine shows up in these numbers.
"""

from __future__ import annotations

import argparse
import bisect
import contextlib
import json
import re
import subprocess
import sys
import tempfile
import threading
import time
import tracemalloc
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import zenoh
from common import cpu_seconds, load_average, machine_info
from mcap.reader import SeekingReader

from services.contract.messages import (
    TRUTH_CONTROL_FIELDS,
    TRUTH_STATE_FIELDS,
    Measurement,
    Status,
    Truth,
    TruthControls,
    TruthState,
)
from services.recorder.channels import classify
from services.recorder.writer import RecordingWriter
from services.transport import keys
from services.transport.config import free_tcp_port, loopback_endpoint, session_config
from services.transport.process import cli_command, stop_process, wait_until
from services.transport.publish import encode, json_publisher, wait_for_subscribers
from services.transport.session import open_session

VEHICLES = 10
WARMUP = 1000
COUNT_KEY = "benchmark/recorder/count"
"""Where the bare subscriber reports its count (outside ``rotorstate/``)."""
STALL_S = 15.0
"""The burst is given up when nothing more arrives for this long [s]."""
DISTINCT = 4000
"""Distinct payload values per kind; sequence numbers make every message unique anyway."""
_SEQ_RE = re.compile(rb'"seq":(\d+)')


# --------------------------------------------------------------------------
# Payloads


def _g(x: float) -> float:
    """``x`` to 10 significant digits (a live stream's values, not all 17 digits of a double)."""
    return float(f"{float(x):.10g}")


def _measurement(vehicle: str, seq: int, r: np.ndarray) -> bytes:
    return encode(
        Measurement(
            vehicle=vehicle,
            seq=seq,
            t_s=_g(0.02 * seq),
            a0_rad=_g(0.06 * r[0]),
            a1s_rad=_g(0.01 * r[1]),
            b1s_rad=_g(-0.002 * r[2]),
            rho_kg_m3=_g(1.225 * r[3]),
            weight_n=_g(88964.0 * r[4]),
            theta_tr_rad=_g(0.12 * r[5]),
            airspeed_m_s=_g(30.0 * r[6]),
            altitude_m=_g(150.0 * r[7]),
            oat_k=_g(288.15 * r[8]),
        )
    )


def _truth(vehicle: str, seq: int, r: np.ndarray) -> bytes:
    state = {name: _g(float(r[11 + i]) - 1.0) for i, name in enumerate(TRUTH_STATE_FIELDS)}
    controls = {name: _g(0.1 * float(r[50 + i])) for i, name in enumerate(TRUTH_CONTROL_FIELDS)}
    return encode(
        Truth(
            vehicle=vehicle,
            seq=seq,
            t_s=_g(0.02 * seq),
            alpha_tpp_rad=_g(-0.05 * r[0]),
            c_t=_g(0.0065 * r[1]),
            beta_rad=_g(0.01 * (r[2] - 1.0)),
            alpha_fus_rad=_g(-0.03 * r[3]),
            mu=_g(0.15 * r[4]),
            gamma_rad=_g(-0.1 * r[5]),
            airspeed_m_s=_g(30.0 * r[6]),
            thrust_n=_g(90000.0 * r[7]),
            main_rotor_power_w=_g(1.0e6 * r[8]),
            tail_rotor_thrust_n=_g(4000.0 * r[9]),
            load_factor=_g(float(r[10])),
            state=TruthState(**state),
            controls=TruthControls(**controls),
            segment="descent",
        )
    )


def payloads(kind: str, n: int, seq0: int = 0, prefix: str = "b") -> list[tuple[str, bytes]]:
    """``n`` samples ``(key, payload)`` of ``kind`` (``measurements`` or ``truth``) over the vehicles.

    Message ``i`` goes to vehicle ``i % VEHICLES`` with ``seq = seq0 + i // VEHICLES``. Payload
    values repeat every :data:`DISTINCT` messages (building 200,000 pydantic models would take
    longer than recording them), with the right vehicle and seq spliced in.
    """
    rng = np.random.default_rng(4)
    make = _measurement if kind == "measurements" else _truth
    templates = [make("VEHICLE", 0, rng.uniform(0.5, 1.5, 60)) for _ in range(min(n, DISTINCT))]
    out = []
    for i in range(n):
        vehicle = f"{prefix}{i % VEHICLES}"
        template = templates[i % len(templates)]
        seq = seq0 + i // VEHICLES
        head = f'"vehicle":"{vehicle}","seq":{seq},"t_s":{0.02 * seq!r},'.encode()
        data = template.replace(b'"vehicle":"VEHICLE","seq":0,"t_s":0.0,', head)
        out.append((f"rotorstate/{vehicle}/{kind}", data))
    return out


# --------------------------------------------------------------------------
# 1. The writer in process


def bench_writer(kind: str, n: int) -> dict[str, Any]:
    """Write ``n`` samples of ``kind`` with a RecordingWriter; classification cost alone."""
    samples = payloads(kind, n)
    payload_bytes = sum(len(p) for _, p in samples)
    with tempfile.TemporaryDirectory() as directory:
        writer = RecordingWriter(directory)
        writer.open()
        t0 = time.perf_counter()
        log_time = time.time_ns()
        write = writer.write
        for i, (key, data) in enumerate(samples):
            write(key, data, "application/json", log_time + i * 1000)
        writer.close()
        elapsed = time.perf_counter() - t0
        file_bytes = sum(p.stat().st_size for p in writer.files)
    t0 = time.perf_counter()
    for key, data in samples:
        classify(key, data, "application/json")
    classify_s = time.perf_counter() - t0
    return {
        "messages": n,
        "payload_bytes_mean": round(payload_bytes / n),
        "msgs_per_s": round(n / elapsed),
        "payload_mb_per_s": round(payload_bytes / elapsed / 1e6, 1),
        "us_per_msg": round(elapsed / n * 1e6, 2),
        "classify_us_per_msg": round(classify_s / n * 1e6, 2),
        "compression_ratio": round(payload_bytes / file_bytes, 2),
    }


# --------------------------------------------------------------------------
# The bare subscriber (child process)


def serve_count(endpoint: str, key: str) -> None:
    """Count the samples on ``key`` and report them on COUNT_KEY 5 times a second.

    The report is ``{count, first_ns, last_ns}``: samples so far (warm-up included), receive
    time [ns, Unix] of the first sample of a burst vehicle (not ``w*``) and of the last sample.
    """
    with open_session(session_config("peer", connect=[endpoint])) as live:
        state = {"count": 0, "first_ns": 0, "last_ns": 0}

        def on_sample(sample: zenoh.Sample) -> None:
            now = time.time_ns()
            if not state["first_ns"] and not str(sample.key_expr).startswith("rotorstate/w"):
                state["first_ns"] = now
            state["count"] += 1
            state["last_ns"] = now

        publisher = json_publisher(live.session, COUNT_KEY)
        subscriber = live.session.declare_subscriber(key, on_sample)
        try:
            while not live.shutdown.wait(0.2):
                publisher.put(json.dumps(state).encode())
        finally:
            subscriber.undeclare()
            publisher.put(json.dumps(state).encode())
            publisher.undeclare()


# --------------------------------------------------------------------------
# 2. End to end


class SizeWatcher:
    """Notes ``(time_ns, size)`` [ns Unix, B] each time the recording file grows (polled every 2 ms).

    A full chunk reaches the OS in one write, so the growth times are the times chunks were
    written: with the chunk index of the finished file they give the recorder's write rate.
    """

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self.growth: list[tuple[int, int]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        path: Path | None = None
        size = -1
        while not self._stop.wait(0.002):
            if path is None:
                path = next(iter(sorted(self.directory.glob("*.mcap"))), None)
                continue
            try:
                now = path.stat().st_size
            except OSError:
                continue
            if now != size:
                size = now
                self.growth.append((time.time_ns(), now))

    def __enter__(self) -> SizeWatcher:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


class Driver:
    """The publisher: declares a publisher per vehicle and watches the targets' reports."""

    def __init__(self, session: zenoh.Session) -> None:
        self.session = session
        self.counts: list[dict[str, int]] = []
        self.statuses: list[Status] = []
        session.declare_subscriber(COUNT_KEY, lambda s: self.counts.append(json.loads(s.payload.to_bytes())))
        session.declare_subscriber(keys.status("benchrec"), self._on_status)
        self.publishers: dict[str, zenoh.Publisher] = {}

    def _on_status(self, sample: zenoh.Sample) -> None:
        with contextlib.suppress(ValueError):
            self.statuses.append(Status.model_validate_json(sample.payload.to_bytes()))

    def publisher(self, key: str) -> zenoh.Publisher:
        if key not in self.publishers:
            self.publishers[key] = json_publisher(self.session, key)
        return self.publishers[key]

    def burst(self, samples: list[tuple[str, bytes]]) -> dict[str, Any]:
        """Publish every sample as fast as possible; return the send rate."""
        puts = [(self.publisher(key).put, data) for key, data in samples]
        start = time.perf_counter()
        for put, data in puts:
            put(data)
        return {"sent": len(samples), "send_msgs_per_s": round(len(samples) / (time.perf_counter() - start))}

    def wait_progress(self, done: Any, progress: Any) -> bool:
        """Wait until ``done()``; give up when ``progress()`` stops changing for STALL_S."""
        last, since = progress(), time.monotonic()
        while not done():
            time.sleep(0.02)
            now = progress()
            if now != last:
                last, since = now, time.monotonic()
            elif time.monotonic() - since > STALL_S:
                return False
        return True


def _start(command: list[str], log: Any) -> subprocess.Popen[bytes]:
    return subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)


def _check_exit(process: subprocess.Popen[bytes], log: Any) -> None:
    if process.returncode != 0:
        log.seek(0)
        raise SystemExit(f"target exited with {process.returncode}: {log.read()[-2000:]!r}")


def _warm_up(driver: Driver, kind: str, wait: Any) -> None:
    """WARMUP messages on vehicles ``w0..w9``: publishers matched, routes and buffers in place."""
    samples = payloads(kind, WARMUP, prefix="w")
    pubs = [driver.publisher(key) for key, _ in samples[:VEHICLES]]
    if not wait_for_subscribers(pubs, 60.0, require_all=True):
        raise SystemExit("the target did not subscribe")
    driver.burst(samples)
    wait()


def run_bare(driver: Driver, endpoint: str, kind: str, n: int) -> dict[str, Any]:
    """The bare counting subscriber against a burst of ``n`` samples of ``kind``."""
    key = f"rotorstate/*/{kind}"
    command = [sys.executable, str(Path(__file__).resolve()), "--serve-count", endpoint, key]
    samples = payloads(kind, n)
    with tempfile.TemporaryFile() as log:
        process = _start(command, log)
        try:
            driver.counts.clear()

            def count() -> int:
                return driver.counts[-1]["count"] if driver.counts else 0

            _warm_up(driver, kind, lambda: wait_until(lambda: count() >= WARMUP, 30.0))
            cpu0 = cpu_seconds(process.pid)
            out = driver.burst(samples)
            complete = driver.wait_progress(lambda: count() >= WARMUP + n, count)
            out["cpu_s"] = round(cpu_seconds(process.pid) - cpu0, 2)
        finally:
            stop_process(process)
        _check_exit(process, log)
    final = driver.counts[-1] if driver.counts else {"count": 0, "first_ns": 0, "last_ns": 0}
    received = final["count"] - WARMUP
    span = (final["last_ns"] - final["first_ns"]) / 1e9
    out.update(received=received, lost=n - received, complete=complete, receive_span_s=round(span, 3))
    out["msgs_per_s"] = round(received / span) if span > 0 else None
    return out


def run_recorder(driver: Driver, endpoint: str, kind: str, n: int) -> dict[str, Any]:
    """``rotorstate recorder`` against a burst of ``n`` samples of ``kind``; read the file back."""
    samples = payloads(kind, n)
    with tempfile.TemporaryDirectory() as directory, tempfile.TemporaryFile() as log:
        command = cli_command(
            [
                "--log-level",
                "WARNING",
                "recorder",
                "--dir",
                directory,
                "--key",
                f"rotorstate/*/{kind}",
                "--name",
                "benchrec",
                "--connect",
                endpoint,
            ]
        )
        process = _start(command, log)
        try:
            driver.statuses.clear()

            def written() -> int:
                return driver.statuses[-1].counters.get("written", 0) if driver.statuses else 0

            if not wait_until(lambda: bool(driver.statuses) and driver.statuses[-1].state == "running", 60):
                raise SystemExit("the recorder did not report running")
            _warm_up(driver, kind, lambda: wait_until(lambda: written() >= WARMUP, 30.0))
            cpu0 = cpu_seconds(process.pid)
            with SizeWatcher(Path(directory)) as watcher:
                out = driver.burst(samples)
                complete = driver.wait_progress(lambda: written() >= WARMUP + n, written)
            out["cpu_s"] = round(cpu_seconds(process.pid) - cpu0, 2)
            status = driver.statuses[-1]
            written_at_s = status.t_s
            backlog_max = max(int(s.detail.get("backlog", 0)) for s in driver.statuses)
        finally:
            stop_process(process)
        _check_exit(process, log)
        out.update(read_back(Path(directory), samples, watcher.growth))
    out["complete"] = complete
    out["counters"] = {k: v for k, v in status.counters.items() if v}
    out["backlog_max_seen"] = backlog_max
    first_log_ns = out.pop("first_log_ns")
    if first_log_ns:
        out["written_by_s"] = round(written_at_s - first_log_ns / 1e9, 2)
    return out


def read_back(
    directory: Path, samples: list[tuple[str, bytes]], growth: list[tuple[int, int]]
) -> dict[str, Any]:
    """Count the burst's messages in the recording; receive span and write rate.

    The receive span comes from the messages' log times. The write rate: the last chunk before
    the final one (that one is closed by the 1 s chunk timer or at shutdown) holds the burst's
    messages up to its ``message_end_time``; it reached the OS when the file first grew past
    its end (``growth``). Write rate = those messages / (that time - first receive).
    """
    expected = {(key, int(_SEQ_RE.search(data).group(1))) for key, data in samples}  # type: ignore[union-attr]
    found: set[tuple[str, int]] = set()
    duplicates = 0
    log_times = []
    files = sorted(directory.glob("*.mcap"))
    for path in files:
        with open(path, "rb") as stream:
            for _, channel, message in SeekingReader(stream).iter_messages():
                match = _SEQ_RE.search(message.data)
                item = (channel.topic, int(match.group(1)) if match else -1)
                if item not in expected:
                    continue  # warm-up
                if item in found:
                    duplicates += 1
                found.add(item)
                log_times.append(message.log_time)
    first, last = (min(log_times), max(log_times)) if log_times else (0, 0)
    span = (last - first) / 1e9
    write = _write_rate(files, sorted(log_times), growth)
    return {
        **write,
        "recorded": len(found),
        "lost": len(expected - found),
        "duplicates": duplicates,
        "files": len(files),
        "file_mb": round(sum(p.stat().st_size for p in files) / 1e6, 1),
        "first_log_ns": first,
        "receive_span_s": round(span, 3),
        "msgs_per_s": round(len(found) / span) if span > 0 else None,
    }


def _write_rate(files: list[Path], log_times: list[int], growth: list[tuple[int, int]]) -> dict[str, Any]:
    """Messages written by the last full chunk and the rate (see :func:`read_back`)."""
    if len(files) != 1 or not log_times:
        return {"write_msgs_per_s": None}
    with open(files[0], "rb") as stream:
        summary = SeekingReader(stream).get_summary()
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset) if summary else []
    for chunk in reversed(chunks[:-1]):
        end = chunk.chunk_start_offset + chunk.chunk_length
        at = next((t for t, size in growth if size >= end), None)
        if at is not None:
            done = bisect.bisect_right(log_times, chunk.message_end_time)
            seconds = (at - log_times[0]) / 1e9
            return {
                "write_msgs_per_s": round(done / seconds) if seconds > 0 else None,
                "write_rate_over_msgs": done,
                "chunks": len(chunks),
            }
    return {"write_msgs_per_s": None, "chunks": len(chunks)}


def bench_index_memory(seconds: int, file_s: float | None, vehicles: int = 8) -> dict[str, Any]:
    """Memory the writer holds for a file's summary: ``seconds`` of one chunk a second with every
    channel of ``vehicles`` vehicles (6 topics each, one message per channel and chunk; a fake
    clock), traced by ``tracemalloc`` from the end of the second minute, with files of
    ``file_s`` seconds (None: one file). The MCAP writer keeps each chunk's index (its
    message-index offset per channel) until the file is finished."""
    topics = ("measurements", "estimates", "truth", "noise", "status", "errors")
    keys = [f"rotorstate/sim{v}/{topic}" for v in range(1, vehicles + 1) for topic in topics]
    payload = b'{"x": 1.0}' * 80
    now = [0.0]
    with tempfile.TemporaryDirectory() as tmp:
        writer = RecordingWriter(tmp, clock=lambda: now[0], max_seconds=file_s, fsync_s=None)
        tracemalloc.start()
        try:
            base = 0
            for second in range(seconds):
                for key in keys:
                    writer.write(key, payload, "application/json", int(now[0] * 1e9))
                now[0] += 1.0
                writer.tick()
                if second == 119:
                    base = tracemalloc.get_traced_memory()[0]
            grown = tracemalloc.get_traced_memory()[0] - base
        finally:
            tracemalloc.stop()
            writer.close()
        files = len(writer.files)
    return {
        "seconds": seconds,
        "file_s": file_s,
        "files": files,
        "channels": len(keys),
        "traced_growth_mb": round(grown / 1e6, 2),
        "per_chunk_kb": round(grown / (seconds - 120) / 1e3, 2),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Recorder throughput: writer in process and end to end.")
    parser.add_argument("--n", type=int, default=200_000, help="messages of each end-to-end burst")
    parser.add_argument("--writer-n", type=int, default=200_000, help="messages of each in-process run")
    parser.add_argument(
        "--kinds", nargs="+", default=["measurements", "truth"], choices=["measurements", "truth"]
    )
    parser.add_argument("--memory-s", type=int, default=1800, help="seconds of the summary-memory run")
    parser.add_argument("--memory-only", action="store_true", help="only the summary-memory run")
    parser.add_argument("--serve-count", nargs=2, metavar=("ENDPOINT", "KEY"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.memory_s <= 120:
        parser.error("--memory-s must be > 120 (the first two minutes are the baseline)")
    if args.serve_count:
        serve_count(*args.serve_count)
        return
    result: dict[str, Any] = {
        "machine": {
            **machine_info(zenoh=metadata.version("eclipse-zenoh"), mcap=metadata.version("mcap")),
            "load_average_before": load_average(),
        },
        "summary_memory": {
            "one_file": bench_index_memory(args.memory_s, None),
            "files_of_600_s": bench_index_memory(args.memory_s, 600.0),
        },
    }
    if args.memory_only:
        print(json.dumps(result, indent=1))
        return
    result |= {
        "n": args.n,
        "writer_n": args.writer_n,
        "writer": {kind: bench_writer(kind, args.writer_n) for kind in args.kinds},
    }
    endpoint = loopback_endpoint(free_tcp_port())
    with open_session(session_config("peer", listen=[endpoint]), handle_signals=False) as live:
        driver = Driver(live.session)
        for kind in args.kinds:
            bare = run_bare(driver, endpoint, kind, args.n)
            recorder = run_recorder(driver, endpoint, kind, args.n)
            result[f"end_to_end_{kind}"] = {"bare": bare, "recorder": recorder}
    result["machine"]["load_average_after"] = load_average()
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
