"""How much of the wire ArmLink uses, against the real simulated arm paced at a real baud rate.

    .venv/bin/python benchmarks/link_benchmark.py [--seconds S] [--json]

For 9600 and 115200 baud it starts ``armsim --baud N`` (both directions paced at N/10 bytes/s, like an 8N1
wire) and measures:

- burst: SET_TARGETS frames written back to back (the setpoint slot is refilled the moment it empties), acked
  frames per second and the fraction of the host-to-board wire capacity used (goal: >= 90%);
- round trip: one frame at a time, ACK round-trip p50/p95 (what the link panel shows on a quiet link);
- at 115200, a 50 Hz setpoint stream for a few seconds: every setpoint must leave at once (no coalescing,
  no backlog of unacknowledged frames);
- at 115200, ``stop()`` at random moments of a streamed motion: how soon the stop frame is written, and how
  long the call holds the event loop.

Not a test: it prints figures (and ratios to the goals) for docs/link.md; run it on a quiet machine.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import random
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from benchmarks.stats import percentile  # noqa: E402
from console.link import protocol  # noqa: E402
from console.link.serial_link import ArmLink, LinkState  # noqa: E402
from console.link.virtual import start_sim  # noqa: E402

FRAME_BYTES = protocol.frame_size(protocol.SetTargets((1500,) * 6, 0))


async def connect(url: str, baud: int, **options) -> tuple[ArmLink, asyncio.Task]:
    link = ArmLink(url, baud, **options)
    task = asyncio.create_task(link.run())
    await link.wait_state(LinkState.UP, timeout=5)
    link.send_targets([1500] * 6, 0)
    await link.wait_idle()
    return link, task


def pulses(i: int) -> list[int]:
    return [1000 + (i * 7 + ch * 50) % 1000 for ch in range(6)]


async def burst(link: ArmLink, seconds: float) -> dict:
    """Keep the wire full of setpoints for ``seconds``; frames/s and the share of the wire used."""
    link.heartbeats_paused = True  # only setpoints on the wire: they feed the watchdog themselves
    stats = link.stats
    acks0, retries0, timeouts0 = stats.acks, stats.retries, stats.timeouts
    t0 = time.monotonic()
    i = 0
    while time.monotonic() - t0 < seconds:
        if not link.pending:
            i += 1
            link.send_targets(pulses(i), 0)
        await asyncio.sleep(0)
    elapsed = time.monotonic() - t0
    acked = stats.acks - acks0
    await link.wait_idle(timeout=5)
    link.heartbeats_paused = False
    capacity = link.baud / 10 * elapsed
    return {
        "frames_per_s": acked / elapsed,
        "max_frames_per_s": link.baud / 10 / FRAME_BYTES,
        "wire_used": acked * FRAME_BYTES / capacity,  # frames that made it, not bytes still queued
        "retries": stats.retries - retries0,
        "timeouts": stats.timeouts - timeouts0,
    }


async def round_trips(link: ArmLink, count: int) -> dict:
    """One setpoint at a time: the ACK round trip of a quiet link."""
    samples: list[float] = []
    for i in range(count):
        t = time.monotonic()
        link.send_targets(pulses(i), 0)
        await link.wait_idle()
        samples.append((time.monotonic() - t) * 1000)
        await asyncio.sleep(0.005)
    link_rtts = list(link.stats.rtt_samples)[-count:]
    return {
        "rtt_p50_ms": percentile(samples, 0.5),
        "rtt_p95_ms": percentile(samples, 0.95),
        "link_rtt_p50_ms": percentile(link_rtts, 0.5),
        "link_rtt_p95_ms": percentile(link_rtts, 0.95),
        "wire_ms": (FRAME_BYTES + protocol.OVERHEAD) * 10 / link.baud * 1000,
    }


async def stream(link: ArmLink, hz: float, seconds: float) -> dict:
    """Setpoints on a fixed 50 Hz schedule: does every one leave at once, with no frames piling up?"""
    period = 1 / hz
    stats = link.stats
    coalesced0, acks0 = stats.coalesced, stats.acks
    lateness: list[float] = []
    backlog = 0
    n = int(seconds * hz)
    start = time.monotonic() + period
    for i in range(n):
        due = start + i * period
        await asyncio.sleep(max(0.0, due - time.monotonic()))
        lateness.append((time.monotonic() - due) * 1000)
        backlog = max(backlog, link.in_flight + (1 if link.pending else 0))
        link.send_targets(pulses(i), 20)
    await link.wait_idle(timeout=5)
    latencies = list(link.setpoint_latency_ms)[-n:]
    return {
        "setpoints": n,
        "acked": stats.acks - acks0,
        "coalesced": stats.coalesced - coalesced0,
        "max_backlog_frames": backlog,
        "send_latency_p50_ms": percentile(latencies, 0.5),
        "send_latency_max_ms": max(latencies) if latencies else float("nan"),
        "timer_lateness_p95_ms": percentile(lateness, 0.95),
    }


async def stops_mid_stream(link: ArmLink, count: int) -> dict:
    """``stop()`` at a random moment of a streamed motion, ``count`` times: how long until the stop frame is
    written (a frame waiting in the frame writer for its deadline is dropped, not waited for) and how long
    the call itself holds the event loop."""
    from console.link.streamer import PlannedSetpoints

    ramp = np.array([[1500 + i] * 6 for i in range(1, 61)])
    to_wire: list[float] = []
    in_call: list[float] = []
    dropped0 = link.frame_writer.dropped if link.frame_writer is not None else 0
    for _ in range(count):
        handle = link.stream(PlannedSetpoints.from_pulses(ramp, 0.02, 40), 0.02)
        await asyncio.sleep(0.1 + random.random() * 0.2)
        asked = time.monotonic()
        link.stop()
        in_call.append((time.monotonic() - asked) * 1000)
        while link.stats.stop_written_at is None or link.stats.stop_written_at < asked:
            await asyncio.sleep(0.0005)
        to_wire.append((link.stats.stop_written_at - asked) * 1000)
        await handle.wait()
        await link.wait_idle()
    writer = link.frame_writer
    return {
        "stops": count,
        "to_wire_p50_ms": percentile(to_wire, 0.5), "to_wire_max_ms": max(to_wire),
        "in_call_p50_ms": percentile(in_call, 0.5), "in_call_max_ms": max(in_call),
        "dropped_in_writer": (writer.dropped - dropped0) if writer is not None else None,
    }


async def run(seconds: float) -> dict:
    results: dict = {}
    for baud in (9600, 115200):
        sim = start_sim(baud=baud)
        try:
            link, task = await connect(sim.path, baud)
            try:
                results[baud] = {
                    "burst": await burst(link, seconds if baud > 9600 else max(seconds, 5.0)),
                    "round_trip": await round_trips(link, 100 if baud > 9600 else 30),
                }
                if baud == 115200:
                    results[baud]["stream_50hz"] = await stream(link, 50, max(seconds, 5.0))
                    results[baud]["stop_mid_stream"] = await stops_mid_stream(link, 30)
                results[baud]["stats"] = link.stats.to_dict()
            finally:
                await link.close()
                await task
        finally:
            sim.stop()
    return results


def report(results: dict) -> None:
    print(f"ArmLink against armsim (SET_TARGETS frame {FRAME_BYTES} bytes, ACK {protocol.OVERHEAD} bytes)")
    for baud, r in results.items():
        b, rt = r["burst"], r["round_trip"]
        print(f"\n{baud} baud")
        print(
            f"  burst      {b['frames_per_s']:7.1f} frames/s of {b['max_frames_per_s']:.1f} possible;"
            f" wire used {b['wire_used'] * 100:5.1f}% (goal >= 90%: ratio {b['wire_used'] / 0.9:.2f});"
            f" retries {b['retries']}, timeouts {b['timeouts']}"
        )
        print(
            f"  round trip p50 {rt['rtt_p50_ms']:.2f} ms, p95 {rt['rtt_p95_ms']:.2f} ms"
            f" (link's own ACK RTT p50 {rt['link_rtt_p50_ms']:.2f} / p95 {rt['link_rtt_p95_ms']:.2f} ms;"
            f" bytes on the wire alone {rt['wire_ms']:.2f} ms)"
        )
        if "stream_50hz" in r:
            s = r["stream_50hz"]
            print(
                f"  50 Hz stream {s['setpoints']} setpoints, {s['acked']} acked, {s['coalesced']} coalesced,"
                f" max backlog {s['max_backlog_frames']} frame(s), send latency p50"
                f" {s['send_latency_p50_ms']:.2f} ms / max {s['send_latency_max_ms']:.2f} ms"
                f" (timer lateness p95 {s['timer_lateness_p95_ms']:.2f} ms)"
            )
        if "stop_mid_stream" in r:
            s = r["stop_mid_stream"]
            print(
                f"  stop mid-stream ({s['stops']} stops): stop() -> stop frame written p50 {s['to_wire_p50_ms']:.2f} ms,"
                f" max {s['to_wire_max_ms']:.2f} ms; stop() itself holds the loop p50 {s['in_call_p50_ms']:.2f} ms,"
                f" max {s['in_call_max_ms']:.2f} ms; frames dropped in the writer {s['dropped_in_writer']}"
            )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="length of each burst (9600: at least 5)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()
    results = asyncio.run(run(args.seconds))
    if args.json:
        print(json.dumps({str(k): {kk: vv for kk, vv in v.items() if kk != "stats"} for k, v in results.items()}))
    else:
        report(results)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
