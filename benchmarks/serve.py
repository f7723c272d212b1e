"""Load on the localization service over loopback.

    python benchmarks/serve.py --data DATA --coarse RUN/coarse.pt --fine RUN/fine.pt
        [--clients 1 8 32] [--requests 200] [--seconds 60] [--out benchmarks/results/serve.json]

Starts ``text2pos serve`` in a subprocess on a free port, waits for ``/health``, then for
each number of concurrent clients sends ``POST /localize`` (k=10, test descriptions) until
``--requests`` have been answered or ``--seconds`` have passed, and reports requests per
second and p50/p99 latency. Every answer must be a 200.
"""

from __future__ import annotations

import asyncio
import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import numpy as np
from common import machine, models_parser, percentiles, write_results


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def descriptions(data: Path, count: int) -> list[str]:
    scene = json.loads((data / "splits.json").read_text())["test"][0]
    with np.load(data / "scenes" / scene / "queries.npz", allow_pickle=False) as q:
        hints = q["hint_text"][:count]
    return [" ".join(str(h) for h in row) for row in hints]


async def load(url: str, texts: list[str], clients: int, requests: int, seconds: float) -> dict:
    latencies: list[float] = []
    failures = 0
    deadline = time.perf_counter() + seconds
    counter = iter(range(requests))

    async def client(http: httpx.AsyncClient) -> None:
        nonlocal failures
        for i in counter:
            if time.perf_counter() > deadline:
                return
            t = time.perf_counter()
            r = await http.post(url, json={"text": texts[i % len(texts)], "k": 10})
            latencies.append((time.perf_counter() - t) * 1000)
            failures += r.status_code != 200

    start = time.perf_counter()
    async with httpx.AsyncClient(timeout=120) as http:
        await asyncio.gather(*(client(http) for _ in range(clients)))
    wall = time.perf_counter() - start
    return {
        "clients": clients,
        "requests": len(latencies),
        "failures": failures,
        "requests_per_second": len(latencies) / wall,
        **percentiles(latencies),
    }


def main() -> None:
    parser = models_parser(__doc__)
    parser.add_argument("--clients", type=int, nargs="*", default=[1, 8, 32])
    parser.add_argument("--requests", type=int, default=200)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--out", default="benchmarks/results/serve.json")
    args = parser.parse_args()
    port = free_port()
    command = [sys.executable, "-m", "text2pos.cli", "serve", "--data", args.data]
    command += ["--coarse", args.coarse, "--fine", args.fine, "--port", str(port)]
    server = subprocess.Popen(command)
    base = f"http://127.0.0.1:{port}"
    try:
        for _ in range(600):
            try:
                if httpx.get(base + "/health", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                time.sleep(0.5)
        else:
            raise SystemExit("the server did not start")
        texts = descriptions(Path(args.data), 500)
        results = []
        print("| clients | requests | req/s | p50 ms | p99 ms | failures |")
        print("|---|---|---|---|---|---|")
        for clients in args.clients:
            r = asyncio.run(load(base + "/localize", texts, clients, args.requests, args.seconds))
            results.append(r)
            print(
                f"| {clients} | {r['requests']} | {r['requests_per_second']:.1f} "
                f"| {r['p50_ms']:.1f} | {r['p99_ms']:.1f} | {r['failures']} |"
            )
    finally:
        server.terminate()
        server.wait(30)
    write_results({**machine(), "runs": results}, Path(args.out))


if __name__ == "__main__":
    main()
