#!/usr/bin/env python3
"""Projected speed-up of training across N processes (docs/distributed.md).

Reads the JSON of one run of bmpc_bench_training_step:

    build/release/benchmarks/bmpc_bench_training_step --benchmark_format=json \
        --benchmark_out=training_step.json
    python3 tools/mpi_projection.py training_step.json

and prints, per preset and thread count, the measured time T of one training step, the
bytes one update reduces (BM_update_traffic) and the projected speed-up in environment
steps per second of N ranks against one:

    S(N) = N T / (T + C(N)),   C(N) = k 2 (N - 1) a + 2 (N - 1) / N B(N) / bw

Assumptions, stated with the table: every rank as fast as this machine; the update's k
reductions are the rank-ordered sum of MpiCommunicator (an all-to-all and an all-gather,
each N - 1 messages per rank, each rank sending (N - 1) / N of the B(N) bytes);
no overlap of computing and communicating (there is none in the code); the network at
its line rate bw with a per-message latency a. B(N) grows with N by the running
scale's gathered batch values; it is fitted exactly from the rows at N = 2 and 64.
"""

import argparse
import json
import re
import sys

NETWORKS = [  # (name, bytes/s, per-message latency in s)
    ("10 Gbit/s Ethernet (TCP, 20 µs)", 10e9 / 8, 20e-6),
    ("100 Gbit/s InfiniBand (RDMA, 2 µs)", 100e9 / 8, 2e-6),
]
RANKS = [2, 4, 8, 16, 32, 64]
SECONDS = {"ns": 1e-9, "us": 1e-6, "ms": 1e-3, "s": 1.0}


def preset_name(template):
    m = re.search(r"Preset(\w+)<(\d+), (\d+)>", template)
    return f"{m.group(1).lower()} {m.group(2)}/{m.group(3)}" if m else template


def load(path):
    with open(path) as f:
        rows = json.load(f)["benchmarks"]
    steps, traffic = {}, {}
    for r in rows:
        name = r["name"]
        m = re.match(r"BM_training_step<\((.*)\)>/(\d+)/", name)
        if m:
            steps[(preset_name(m.group(1)), int(m.group(2)))] = r["real_time"] * SECONDS[r["time_unit"]]
        m = re.match(r"BM_update_traffic<\((.*)\)>/(\d+)/", name)
        if m:
            traffic.setdefault(preset_name(m.group(1)), {})[int(m.group(2))] = (r["MB/update"] * 1e6, r["reductions"])
    return steps, traffic


def bytes_at(points, n):
    (n0, (b0, _)), (n1, (b1, _)) = min(points.items()), max(points.items())
    return b0 + (b1 - b0) * (n - n0) / (n1 - n0)


def communication(reductions, points, n, bw, latency):
    """C(N): seconds of communication per update."""
    return reductions * 2 * (n - 1) * latency + 2 * (n - 1) / n * bytes_at(points, n) / bw


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("json", help="output of bmpc_bench_training_step --benchmark_format=json")
    args = parser.parse_args()
    steps, traffic = load(args.json)
    if not steps or not traffic:
        sys.exit("error: the file has no BM_training_step or no BM_update_traffic rows")

    print("| preset | MB per update, N = 2 | N = 64 | reductions | "
          + " | ".join(f"C(64), {name.split(' (')[0]}" for name, _, _ in NETWORKS) + " |")
    print("|---|---|---|---|" + "---|" * len(NETWORKS))
    for preset, points in traffic.items():
        k = next(iter(points.values()))[1]
        comm = [communication(k, points, 64, bw, latency) for _, bw, latency in NETWORKS]
        print(f"| {preset} | {bytes_at(points, 2) / 1e6:.3f} | {bytes_at(points, 64) / 1e6:.3f} | {int(k)} | "
              + " | ".join(f"{c * 1e3:.1f} ms" for c in comm) + " |")
    print()
    for network, bw, latency in NETWORKS:
        print(f"Speed-up of N ranks, {network}:\n")
        print("| preset | threads per rank | step T | " + " | ".join(f"N = {n}" for n in RANKS) + " |")
        print("|---|---|---|" + "---|" * len(RANKS))
        for (preset, threads), t in steps.items():
            if preset not in traffic:
                continue
            k = next(iter(traffic[preset].values()))[1]
            cells = []
            for n in RANKS:
                c = communication(k, traffic[preset], n, bw, latency)
                cells.append(f"{n * t / (t + c):.1f}")
            print(f"| {preset} | {threads} | {t * 1e3:.0f} ms | " + " | ".join(cells) + " |")
        print()


if __name__ == "__main__":
    main()
