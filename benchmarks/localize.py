"""Localization latency and throughput on a large cell database.

    python benchmarks/localize.py --data DATA --coarse RUN/coarse.pt --fine RUN/fine.pt
        [--pointnet PN.pt] [--min-cells 17000] [--queries 300] [--batch 256]
        [--out benchmarks/results/localize.json]

The database is every cell of DATA (all splits). When it holds fewer than ``--min-cells``
cells (KITTI360Pose has about 17 000), the faiss index is grown with the embeddings of the
same cells mirrored (distinct embeddings of plausible cells); a hit on a mirrored copy is
refined in its original cell, so the fine stage costs the same. A dataset prepared at a
small stride (e.g. ``benchmarks/ablations.py``'s 3 m test scenes, 43 262 cells) needs no
mirroring. Queries are the
test descriptions, as text: the template, and the same descriptions rewritten in a
person's words by the held-out phrasing generator. Measured, after 10 warm-up queries:
- single queries: p50/p99 milliseconds of ``localize(text, k=10)`` (reading, text
  encoding, faiss search, fine model in the top-10 cells) for template and free-text
  queries, and of coarse retrieval alone;
- batches: queries per second of retrieval alone and of retrieval + fine on the top-10.

``--cells N [N ...]`` measures the coarse search alone at N cells instead: the real cells'
embeddings replicated with small noise (and renormalized) up to N, searched with the test
descriptions' embeddings by the exact index and the approximate one
(``localize.cell_search_index``, IVF, for each ``--nprobe``): build seconds, index bytes,
single-query p50/p99 of the search, and the share of queries whose approximate top-10 is
the exact top-10.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import torch
from common import machine, models_parser, percentiles, write_results

from text2pos.inputs.database import cell_batch, to_device
from text2pos.language.phrasing import held_out
from text2pos.language.reader import read_description
from text2pos.localize import Localizer, cell_search_index
from text2pos.training.augment import Augmentation, flip_centers


def grow_index(localizer: Localizer, min_cells: int) -> int:
    """Add mirrored copies of the cells until the index holds ``min_cells``; returns its size."""
    db, real = localizer.database, localizer.num_cells
    with torch.no_grad():
        for flip in ("x", "y", "xy"):
            if localizer.index.ntotal >= min_cells:
                break
            rows = []
            for i in range(0, real, 256):
                cells = np.arange(i, min(i + 256, real))
                mirror = Augmentation(
                    flip_x=np.full(len(cells), "x" in flip),
                    flip_y=np.full(len(cells), "y" in flip),
                    rotation=np.zeros(len(cells), np.int64),
                    hint_order=np.zeros((len(cells), 0), np.int64),
                )
                batch = flip_centers(cell_batch(db, cells), mirror)
                rows.append(localizer.coarse.encode_cells(to_device(batch, localizer.device)))
            localizer.add_index_rows(torch.cat(rows).cpu().numpy(), np.arange(real))
    return int(localizer.index.ntotal)


def scale(localizer: Localizer, sizes: list[int], nprobes: list[int], texts: list[str]) -> dict:
    """The coarse search at each size: exact against IVF with each nprobe (module docstring);
    ``coarse``: p50/p99 of a whole single coarse query (reading, text encoder, search) with
    the index of the default settings (``cell_search_index``)."""
    import faiss

    queries = localizer.embed_descriptions([read_description(t).canonical() for t in texts])
    rng = np.random.default_rng(0)
    real = localizer.cell_embeddings.astype(np.float32)
    out = {}
    for n in sizes:
        cells = real[rng.integers(0, len(real), n)]
        cells = cells + 0.01 * rng.standard_normal(cells.shape, dtype=np.float32)
        cells /= np.linalg.norm(cells, axis=1, keepdims=True)
        row = {}
        for name, above in (("exact", n), ("ivf", 0)):
            t = time.perf_counter()
            index = cell_search_index(cells, approximate_above=above)
            build = time.perf_counter() - t
            size = int(faiss.serialize_index(index).nbytes)
            settings = [None] if name == "exact" else nprobes
            for nprobe in settings:
                if nprobe is not None:
                    index.nprobe = nprobe
                times, tops = [], []
                for q in queries:
                    t = time.perf_counter()
                    _, top = index.search(q[None], 10)
                    times.append((time.perf_counter() - t) * 1000)
                    tops.append(set(top[0].tolist()))
                key = name if nprobe is None else f"ivf_nprobe_{nprobe}"
                row[key] = {
                    "build_seconds": build,
                    "index_bytes": size,
                    **percentiles(times[10:]),
                    "tops": tops,
                }
        index = cell_search_index(cells)
        times = []
        for text in texts:
            t = time.perf_counter()
            index.search(localizer.embed_descriptions([read_description(text).canonical()]), 10)
            times.append((time.perf_counter() - t) * 1000)
        row["coarse"] = {"index": type(index).__name__, **percentiles(times[10:])}
        print(f"whole coarse query, {row['coarse']['index']}: p50 {row['coarse']['p50_ms']:.2f} ms")
        exact = row["exact"].pop("tops")
        for key, value in row.items():
            if key.startswith("ivf"):
                value["top10_agreement"] = float(
                    np.mean([a == b for a, b in zip(exact, value.pop("tops"))])
                )
        out[str(n)] = row
        print(f"| {n} cells | build s | index MB | p50 ms | p99 ms | top-10 agreement |")
        print("|---|---|---|---|---|---|")
        for key, v in row.items():
            if key == "coarse":
                continue
            agreement = f"{v['top10_agreement']:.3f}" if "top10_agreement" in v else ""
            print(
                f"| {key} | {v['build_seconds']:.1f} | {v['index_bytes'] / 2**20:.0f} | "
                f"{v['p50_ms']:.2f} | {v['p99_ms']:.2f} | {agreement} |"
            )
    return out


def main() -> None:
    parser = models_parser(__doc__)
    parser.add_argument("--pointnet", help="PointNet++ checkpoint (default: the coarse run's)")
    parser.add_argument("--min-cells", type=int, default=17000)
    parser.add_argument("--queries", type=int, default=300)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--cells", type=int, nargs="+", help="measure the coarse search at N cells")
    parser.add_argument("--nprobe", type=int, nargs="+", default=[32, 64, 128, 256])
    parser.add_argument("--out", default="benchmarks/results/localize.json")
    args = parser.parse_args()

    start = time.perf_counter()
    localizer = Localizer.load(
        args.data, args.coarse, args.fine, device=args.device, pointnet=args.pointnet
    )
    load_s = time.perf_counter() - start
    db = localizer.database
    test = np.flatnonzero(
        np.isin(
            db.cell_scene[db.desc_cell],
            [
                db.scenes.index(s)
                for s in json.loads((Path(args.data) / "splits.json").read_text())["test"]
            ],
        )
    )
    rng = np.random.default_rng(0)
    chosen = rng.choice(test, min(args.queries + 10, len(test)), replace=False)
    texts = [" ".join(str(h) for h in db.desc_hints[d]) for d in chosen]
    if args.cells:
        results = {
            **machine(args.device),
            "scale": scale(localizer, args.cells, args.nprobe, texts),
        }
        write_results(results, Path(args.out))
        return
    cells = grow_index(localizer, args.min_cells)
    free_texts = []
    for text in texts:
        hints = [(h.class_name, h.color, h.relation) for h in read_description(text).hints]
        free_texts.append(held_out(hints, rng).text)

    single_full, single_free, single_coarse = [], [], []
    for i, (text, free_text) in enumerate(zip(texts, free_texts)):
        t = time.perf_counter()
        localizer.localize(text, k=10)
        full = (time.perf_counter() - t) * 1000
        t = time.perf_counter()
        localizer.localize(free_text, k=10)
        free = (time.perf_counter() - t) * 1000
        t = time.perf_counter()
        localizer.retrieve([read_description(text).canonical()], 10)
        coarse = (time.perf_counter() - t) * 1000
        if i >= 10:
            single_full.append(full)
            single_free.append(free)
            single_coarse.append(coarse)

    hints = [read_description(t).canonical() for t in texts[: args.batch]]
    t = time.perf_counter()
    top, _ = localizer.retrieve(hints, 10)
    coarse_qps = len(hints) / (time.perf_counter() - t)
    t = time.perf_counter()
    top, scores = localizer.retrieve(hints, 10)
    localizer.ranked(top, scores, *localizer.refine_with_features(hints, top, scores))
    full_qps = len(hints) / (time.perf_counter() - t)

    results = {
        **machine(args.device),
        "index_cells": cells,
        "real_cells": localizer.num_cells,
        "load_seconds": load_s,
        "queries": len(single_full),
        "single_coarse_fine": percentiles(single_full),
        "single_coarse_fine_free_text": percentiles(single_free),
        "single_coarse": percentiles(single_coarse),
        "batch": args.batch,
        "batch_coarse_qps": coarse_qps,
        "batch_coarse_fine_qps": full_qps,
    }
    print(f"index: {cells} cells ({localizer.num_cells} real), load {load_s:.1f} s")
    print("| stage | single p50 ms | single p99 ms | batch queries/s |")
    print("|---|---|---|---|")
    for name, single, qps in (
        ("coarse", results["single_coarse"], coarse_qps),
        ("coarse + fine (top-10)", results["single_coarse_fine"], full_qps),
        ("coarse + fine, free-text queries", results["single_coarse_fine_free_text"], None),
    ):
        rate = f"{qps:.0f}" if qps else ""
        print(f"| {name} | {single['p50_ms']:.1f} | {single['p99_ms']:.1f} | {rate} |")
    write_results(results, Path(args.out))


if __name__ == "__main__":
    main()
