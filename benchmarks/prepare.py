"""Cell-database build: text2pos against the paper's per-cell DBSCAN, on the same cells.

    python benchmarks/prepare.py [--city DIR] [--scene NAME] [--strides 10 3]
                                 [--reference-cells 300] [--out benchmarks/results/prepare.json]

For each stride, both methods fill the same candidate cells of one district (default: the
validation district of a ``full`` synthetic city, generated if ``--city`` is not given):

- ``ours``: the eps-graph of each stuff object once, then DBSCAN per cell on that graph
  (``text2pos.dataset.clustering``); a cell stores object references and uint8 cluster
  labels (``cells.npz``), points once per scene (``objects.npz``).
- ``reference``: as the paper did: per cell, per stuff object, crop the object's points to
  the cell and run scikit-learn DBSCAN (eps 0.75, min_samples 5), keep clusters of >= 250
  points; a cell stores its objects' points, pickled as KITTI360Pose ``Cell`` objects.

The reference runs on a seeded sample of ``--reference-cells`` candidate cells per stride
(all of them would take hours at 3 m); ours runs on all candidate cells and is also timed
on the same sample. Each method runs in a fresh process, so peak memory (max RSS) is its
own. The clusters of both are compared on the sampled cells and must be identical.
"""

from __future__ import annotations

import argparse
import json
import pickle
import resource
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np
from common import machine, write_results

from text2pos import config
from text2pos.config import PrepareConfig
from text2pos.dataset import prepare, schema
from text2pos.dataset.cells import (
    SceneIndex,
    build_cells,
    build_index,
    cell_boxes,
    grid_origin,
    in_box,
    instances_in_box,
)
from text2pos.dataset.clustering import dbscan_reference, keep_clusters
from text2pos.dataset.objects import extract_objects
from text2pos.interop import kitti360pose
from text2pos.kitti360.reader import read_drive
from text2pos.labels import CLASS_NAMES


def _load(city: str, scene: str, conf: PrepareConfig):
    drive = read_drive(Path(city), scene)
    objects = extract_objects(drive)
    objects.xyz = objects.xyz.astype(np.float32).astype(np.float64)
    trajectory = drive.trajectory[:, :2]
    origin = grid_origin(np.concatenate([objects.xyz[:, :2], trajectory]), conf)
    prepare.sort_stuff_by_tile(objects, conf.cell_stride_m, origin)
    return objects, trajectory, origin


def run_ours(city: str, scene: str, stride: float, sample: list[int], out: str) -> dict:
    conf = config.replace(PrepareConfig(), cell_stride_m=stride)
    objects, trajectory, origin = _load(city, scene, conf)
    boxes = cell_boxes(trajectory, origin, conf)
    start = time.perf_counter()
    index = build_index(objects, conf, origin)
    graph_s = time.perf_counter() - start
    cells = build_cells(index, boxes, conf)
    total_s = time.perf_counter() - start
    ids = [f"{prepare.scene_short(scene)}_{i:05d}" for i in range(len(cells))]
    folder = Path(out) / f"ours_{stride:g}"
    folder.mkdir(parents=True, exist_ok=True)
    schema.save_cells(folder, cells, ids, (0.0, 1.0))
    schema.save_objects(folder, objects, origin, stride)
    cell_bytes = (folder / "cells.npz").stat().st_size
    object_bytes = (folder / "objects.npz").stat().st_size
    # The same sampled cells alone, for the like-for-like time and the cluster comparison.
    start = time.perf_counter()
    sampled = {}
    for k in sample:
        for o, graph in index.graphs.items():
            idx, labels = graph.dbscan_in_box(boxes[k])
            if len(idx):
                sampled[(k, o)] = keep_clusters(labels, conf.cluster_min_points)
        instances_in_box(index, boxes[k], conf)
    sample_s = time.perf_counter() - start
    return {
        "candidate_cells": int(len(boxes)),
        "kept_cells": int(len(cells)),
        "seconds_total": total_s,
        "seconds_graphs": graph_s,
        "seconds_per_cell": total_s / len(boxes),
        "seconds_per_cell_on_sample": sample_s / max(len(sample), 1),
        "cells_npz_bytes": int(cell_bytes),
        "objects_npz_bytes": int(object_bytes),
        "bytes_per_cell": cell_bytes / max(len(cells), 1),
        "bytes_per_cell_with_objects": (cell_bytes + object_bytes) / max(len(cells), 1),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "labels": {f"{k}:{o}": v.tolist() for (k, o), v in sampled.items()},
    }


def run_reference(city: str, scene: str, stride: float, sample: list[int]) -> dict:
    conf = config.replace(PrepareConfig(), cell_stride_m=stride)
    objects, trajectory, origin = _load(city, scene, conf)
    boxes = cell_boxes(trajectory, origin, conf)
    stuff = [int(o) for o in np.flatnonzero(objects.is_stuff)]
    # Only the object bounds, for the instance criteria; no stuff graphs.
    bounds = np.array(
        [
            [*objects.points(o)[0][:, :2].min(0), *objects.points(o)[0][:, :2].max(0)]
            for o in range(len(objects))
        ]
    )
    index = SceneIndex(objects, {}, bounds)
    z0 = float(objects.xyz[:, 2].min())
    labels_out, kept_bytes, kept = {}, 0, 0
    start = time.perf_counter()
    for k in sample:
        box = boxes[k]
        cell_objects = []
        for o in instances_in_box(index, box, conf):
            xyz, rgb = objects.points(o)
            m = in_box(xyz, box)
            cell_objects.append((o, xyz[m], rgb[m]))
        for o in stuff:
            xyz, rgb = objects.points(o)
            m = np.flatnonzero(in_box(xyz, box))  # the paper crops the whole object per cell
            if len(m) == 0:
                continue
            labels = keep_clusters(
                dbscan_reference(xyz[m], conf.dbscan_eps_m, conf.dbscan_min_samples),
                conf.cluster_min_points,
            )
            labels_out[f"{k}:{o}"] = labels.tolist()
            for c in range(1, int(labels.max(initial=0)) + 1):
                cell_objects.append((o, xyz[m][labels == c], rgb[m][labels == c]))
        if len(cell_objects) < conf.cell_min_objects:
            continue
        # Stored as the paper stored it: a pickled Cell of Object3d with their points.
        size = conf.cell_size_m
        cell = kitti360pose.Cell(
            scene_name=scene,
            id=f"{k:010d}",
            cell_size=size,
            bbox_w=np.array([box[0], box[1], z0, box[2], box[3], z0 + size]),
            objects=[
                kitti360pose.Object3d(
                    id=j,
                    instance_id=int(objects.instance_id[o]),
                    xyz=(xyz - [box[0], box[1], z0]) / size,
                    rgb=rgb / 255.0,
                    label=CLASS_NAMES[objects.class_index[o]],
                )
                for j, (o, xyz, rgb) in enumerate(cell_objects)
            ],
        )
        with kitti360pose._pickle_module():
            kept_bytes += len(pickle.dumps(cell, protocol=4))
        kept += 1
    seconds = time.perf_counter() - start
    return {
        "sampled_cells": len(sample),
        "kept_sampled_cells": kept,
        "seconds_per_cell": seconds / max(len(sample), 1),
        "bytes_per_cell": kept_bytes / max(kept, 1),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "labels": labels_out,
    }


def _in_fresh_process(fn, *args):
    with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
        return pool.submit(fn, *args).result()


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--city", help="KITTI-360 layout (default: generate the full synthetic city)"
    )
    parser.add_argument("--scene", help="district (default: the first validation district)")
    parser.add_argument("--strides", type=float, nargs="+", default=[10.0, 3.0])
    parser.add_argument("--reference-cells", type=int, default=300)
    parser.add_argument("--out", default="benchmarks/results/prepare.json")
    args = parser.parse_args()
    out = Path(args.out)
    work = out.parent / "prepare_work"
    work.mkdir(parents=True, exist_ok=True)
    city = args.city
    if city is None:
        from text2pos.synth import generate

        city = str(generate.main(config.SYNTH_PRESETS["full"], work / "city_full"))
    scene = args.scene or json.loads((Path(city) / "splits.json").read_text())["val"][0]
    results = {
        "scene": scene,
        "city": city,
        **machine(),
        "strides": {},
    }
    rows = []
    for stride in args.strides:
        conf = config.replace(PrepareConfig(), cell_stride_m=stride)
        _, trajectory, origin = _load(city, scene, conf)
        n_boxes = len(cell_boxes(trajectory, origin, conf))
        rng = np.random.default_rng(0)
        sample = sorted(
            rng.choice(n_boxes, size=min(args.reference_cells, n_boxes), replace=False).tolist()
        )
        ours = _in_fresh_process(run_ours, city, scene, stride, sample, str(work))
        ref = _in_fresh_process(run_reference, city, scene, stride, sample)
        same = ours.pop("labels") == ref.pop("labels")
        entry = {
            "ours": ours,
            "reference": ref,
            "identical_clusters_on_sample": same,
            "speedup_per_cell": ref["seconds_per_cell"] / ours["seconds_per_cell"],
            "speedup_per_cell_on_sample": ref["seconds_per_cell"]
            / ours["seconds_per_cell_on_sample"],
            "bytes_ratio": ref["bytes_per_cell"] / ours["bytes_per_cell"],
            "bytes_ratio_with_objects": ref["bytes_per_cell"] / ours["bytes_per_cell_with_objects"],
        }
        results["strides"][f"{stride:g}"] = entry
        rows.append((stride, entry))
    print(f"cell database of {scene} ({city})")
    print(f"reference on {args.reference_cells} sampled cells per stride")
    header = [
        "stride",
        "cells kept/candidates",
        "s/cell ours",
        "s/cell ref",
        "speed-up",
        "B/cell ours (+objects)",
        "B/cell ref",
        "bytes ratio (+objects)",
        "peak MB ours/ref",
        "identical",
    ]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for stride, e in rows:
        o, r = e["ours"], e["reference"]
        cols = [
            f"{stride:g} m",
            f"{o['kept_cells']}/{o['candidate_cells']}",
            f"{o['seconds_per_cell'] * 1e3:.2f} ms",
            f"{r['seconds_per_cell'] * 1e3:.1f} ms",
            f"{e['speedup_per_cell']:.1f}x",
            f"{o['bytes_per_cell']:.0f} ({o['bytes_per_cell_with_objects']:.0f})",
            f"{r['bytes_per_cell']:.0f}",
            f"{e['bytes_ratio']:.0f}x ({e['bytes_ratio_with_objects']:.1f}x)",
            f"{o['peak_rss_mb']:.0f}/{r['peak_rss_mb']:.0f}",
            str(e["identical_clusters_on_sample"]),
        ]
        print("| " + " | ".join(cols) + " |")
    write_results(results, out)


if __name__ == "__main__":
    main()
