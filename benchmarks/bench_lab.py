"""Load benchmark of the web lab: N concurrent websocket sessions against a real server.

Starts ``cartseesaw lab`` on 127.0.0.1, then in one run measures a single session and N
concurrent ones (no browser: plain websocket clients that also move the set point every 2 s,
so the live step metrics are scored too). Per phase it reports telemetry messages per second
per session (the target is 50), the real-time factor (simulated seconds per wall second; the
clients' view and the server's own meter, which lights the panel's lamp below 0.95), and the
server's CPU use from /proc/<pid>/stat, as a share of one core. The last line compares the N
sessions with issue #13's target: 50 updates/s and a real-time factor >= 0.99.

    PYTHONPATH=src python3 benchmarks/bench_lab.py --sessions 30 --duration 30
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.labtools import lab_server  # noqa: E402


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


WARMUP = 2.0
"""Seconds of each phase not measured (connection set-up, first ticks)."""


RIG = "ideal"
TARGET_RATE = 49.5
"""Telemetry messages per second per session that count as 50/s (one message of slack)."""
TARGET_RTF = 0.99
"""Issue #13's real-time factor target."""


async def client(url: str, index: int, window: dict) -> dict:
    """One session: counts telemetry between ``window['start']`` and ``window['stop']``."""
    import websockets

    async with websockets.connect(url, max_size=2**22) as ws:
        cfg = json.loads(await ws.recv())
        assert cfg["type"] == "config", cfg
        if RIG != cfg["rig"]:
            await ws.send(json.dumps({"type": "rig", "name": RIG}))
        n_msgs = n_samples = 0
        t_first = t_last = None
        sim_first = sim_last = 0.0
        next_cmd = time.monotonic() + 2.0
        sign = 1
        while not window["stop"].is_set():
            msg = json.loads(await ws.recv())
            if msg["type"] != "telemetry":
                continue
            now = time.monotonic()
            if now >= next_cmd:
                sign = -sign
                await ws.send(json.dumps({"type": "setpoint", "r_mm": sign * (20 + index)}))
                next_cmd += 2.0
            if not window["start"].is_set():
                continue
            if t_first is None:
                t_first, sim_first = now, msg["state"]["t"]
            t_last, sim_last = now, msg["state"]["t"]
            n_msgs += 1
            n_samples += len(msg["t"])
        wall = t_last - t_first
        return {
            "rate": (n_msgs - 1) / wall,
            "samples_per_s": n_samples / wall,
            "realtime": (sim_last - sim_first) / wall,
        }


def server_stats(http_url: str) -> list[dict]:
    import urllib.request

    with urllib.request.urlopen(http_url + "api/stats", timeout=5) as resp:
        return json.load(resp)["sessions"]


async def phase_with_stats(url: str, http_url: str, sessions: int, duration: float):
    window = {"start": asyncio.Event(), "stop": asyncio.Event()}
    tasks = [asyncio.create_task(client(url, i, window)) for i in range(sessions)]
    await asyncio.sleep(WARMUP)
    first = await asyncio.to_thread(server_stats, http_url)
    deadline = time.monotonic() + 60.0
    while len(first) < sessions and time.monotonic() < deadline:  # a loaded machine connects slowly
        await asyncio.sleep(0.5)
        first = await asyncio.to_thread(server_stats, http_url)
    window["start"].set()
    c0, w0, p0 = cpu_seconds(PID), time.monotonic(), time.process_time()
    await asyncio.sleep(duration)
    last = await asyncio.to_thread(server_stats, http_url)
    wall = time.monotonic() - w0
    window["stop"].set()
    cpu = (cpu_seconds(PID) - c0) / wall
    client_cpu = (time.process_time() - p0) / wall
    results = await asyncio.gather(*tasks)
    before = {s["label"]: s["messages_sent"] for s in first}
    # sessions present at both snapshots (a session of the previous phase may still be closing)
    sent_rates = [
        (s["messages_sent"] - before[s["label"]]) / wall for s in last if s["label"] in before
    ]
    server_rtf = [s["rtf"] for s in last if s.get("rtf") is not None and s["label"] in before]
    return results, cpu, client_cpu, sent_rates, server_rtf


PID = 0


def run_phase(url: str, pid: int, sessions: int, duration: float) -> dict:
    global PID
    PID = pid
    load0 = os.getloadavg()[0]
    http_url = url.replace("ws://", "http://")[: -len("ws")]
    results, cpu, client_cpu, sent_rates, server_rtf = asyncio.run(
        phase_with_stats(url, http_url, sessions, duration)
    )
    rates = [r["rate"] for r in results]
    return {
        "sessions": sessions,
        "sent_min": min(sent_rates),
        "min_rate": min(rates),
        "mean_rate": statistics.mean(rates),
        "min_realtime": min(r["realtime"] for r in results),
        "server_rtf": min(server_rtf) if server_rtf else float("nan"),
        "samples_per_s": statistics.mean(r["samples_per_s"] for r in results),
        "cpu": cpu,
        "client_cpu": client_cpu,
        "load": max(load0, os.getloadavg()[0]),
    }


def controller_switch_ms(repeats: int = 10) -> tuple[float, float]:
    """Time [ms] of one controller change (an LQR design, in the event loop), with OpenBLAS's
    default threads and then with one thread (what ``cartseesaw lab`` sets, app/blas.py)."""
    from cartseesaw.app.blas import limit_blas_threads
    from cartseesaw.controllers.registry import make_controller
    from cartseesaw.params import preset

    rig = preset("paper")
    make_controller("lqr", rig, {})

    def timed() -> float:
        t0 = time.perf_counter()
        for _ in range(repeats):
            make_controller("lqr", rig, {})
        return (time.perf_counter() - t0) / repeats * 1e3

    default = timed()
    limit_blas_threads(1)
    return default, timed()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, default=10)
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument("--rig", choices=["ideal", "pneumatic"], default="ideal")
    args = parser.parse_args()
    global RIG
    RIG = args.rig
    import subprocess

    with lab_server("--max-sessions", str(args.sessions + 2)) as url:
        pid = int(
            subprocess.run(
                ["pgrep", "-n", "-f", f"cartseesaw lab --port {url.rsplit(':', 1)[1][:-1]}"],
                capture_output=True,
                text=True,
                check=True,
            ).stdout.split()[0]
        )
        ws_url = url.replace("http://", "ws://") + "ws"
        time.sleep(1.0)
        rows = [
            run_phase(ws_url, pid, 1, min(10.0, args.duration)),
            run_phase(ws_url, pid, args.sessions, args.duration),
        ]
    base = rows[0]["cpu"]
    print(
        f"machine: {os.cpu_count()} cores; {args.duration:g} s with {args.sessions} sessions "
        f"on the {args.rig} rig"
    )
    print(
        "| sessions | sent by server, msg/s per session (min) "
        "| received, msg/s per session (min / mean) | real-time factor (min: clients / server) "
        "| samples/s streamed per session | server CPU (one core = 100 %) | CPU vs 1 session "
        "| client CPU | load average |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['sessions']} | {r['sent_min']:.1f} | {r['min_rate']:.1f} / {r['mean_rate']:.1f} "
            f"| {r['min_realtime']:.3f} / {r['server_rtf']:.3f} | {r['samples_per_s']:.0f} "
            f"| {100 * r['cpu']:.1f} % "
            f"| {r['cpu'] / base:.1f}x | {100 * r['client_cpu']:.0f} % | {r['load']:.1f} |"
        )
    default_ms, single_ms = controller_switch_ms()
    print(
        f"controller change (LQR design, in the event loop): {default_ms:.1f} ms with OpenBLAS's "
        f"default threads, {single_ms:.1f} ms with one thread "
        f"({os.environ.get('OPENBLAS_NUM_THREADS', 'unset')} in the environment)"
    )
    last = rows[-1]
    ok = last["min_rate"] >= TARGET_RATE and last["min_realtime"] >= TARGET_RTF
    print(
        f"target ({args.sessions} sessions, >= {TARGET_RATE:g} msg/s and real-time factor >= "
        f"{TARGET_RTF:g} for every session): {'met' if ok else 'NOT met'}; load average "
        f"{last['load']:.1f} on {os.cpu_count()} cores"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
