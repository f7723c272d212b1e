"""The on-disk dataset format (schema version 1): plain ``.npz`` and JSON.

```
DATA/config.json                 {"schema_version", "prepare": PrepareConfig, "source", ...}
DATA/splits.json                 {"train": [scene, ...], "val": [...], "test": [...]}
DATA/stats.json                  dataset statistics (see stats.py)
DATA/scenes/<scene>/objects.npz  the scene's objects, points stored once
DATA/scenes/<scene>/cells.npz    the cell database: objects by reference, stuff clusters as labels
DATA/scenes/<scene>/queries.npz  positions, descriptions, hints and their ground truth
DATA/scenes/<scene>/scene.json   per-scene statistics; written last, marks the scene done
```
All arrays load with ``np.load(path, allow_pickle=False)``; world coordinates in metres.

objects.npz: ``xyz`` (P, 3) float32, ``rgb`` (P, 3) uint8, ``offsets`` (O+1,) int64 (object o
owns points ``offsets[o]:offsets[o+1]``; a stuff object's points are sorted by tile),
``class_index`` (O,) int16 into ``labels.CLASS_NAMES``, ``instance_id`` (O,) int32,
``is_stuff`` (O,) bool, ``origin`` (2,) and ``tile_m`` (the tile grid of the stuff order).

cells.npz: ``cell_id`` (C,) str, ``box`` (C, 4) float64 ``x0, y0, x1, y1`` (a point is inside
when ``x0 <= x < x1`` and ``y0 <= y < y1``), ``z_range`` (C, 2) each cell's height range,
``object_offsets`` (C+1,): cell c holds ``object_source[a:b]`` (object indices) with
``object_cluster[a:b]`` (0: an instance, cropped to the cell; k: stuff cluster k). Stuff
clusters are uint8 ``labels`` over the object's points inside the cell, in stored order:
block k (cell ``block_cell[k]``, object ``block_object[k]``) is
``labels[block_offsets[k]:block_offsets[k+1]]``.

queries.npz: the fields of ``descriptions.Queries`` plus ``hint_text`` (D, H) str.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from text2pos import io
from text2pos.dataset.cells import Cells, in_box
from text2pos.dataset.clustering import points_in_box, tile_keys
from text2pos.dataset.descriptions import Queries
from text2pos.dataset.objects import Objects
from text2pos.errors import InputError
from text2pos.labels import CLASS_NAMES

SCHEMA_VERSION = 1


def scene_dir(data: Path, scene: str) -> Path:
    return Path(data) / "scenes" / scene


def save_npz(path: Path, **arrays: np.ndarray) -> None:
    """Write a dataset npz (compressed, stamped with the schema version) atomically."""
    io.save_npz(path, schema_version=np.int32(SCHEMA_VERSION), **arrays)


def load_npz(path: Path) -> dict[str, np.ndarray]:
    if not Path(path).is_file():
        raise InputError(f"{path}: missing dataset file")
    with np.load(path, allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files}
    version = int(arrays.pop("schema_version", -1))
    if version != SCHEMA_VERSION:
        raise InputError(f"{path}: dataset schema version {version}, expected {SCHEMA_VERSION}")
    return arrays


def save_objects(folder: Path, objects: Objects, origin, tile_m: float) -> None:
    save_npz(
        folder / "objects.npz",
        xyz=objects.xyz.astype(np.float32),
        rgb=objects.rgb,
        offsets=objects.offsets,
        class_index=objects.class_index,
        instance_id=objects.instance_id,
        is_stuff=objects.is_stuff,
        origin=np.asarray(origin, np.float64),
        tile_m=np.float64(tile_m),
    )


def save_cells(folder: Path, cells: Cells, cell_ids, z_range) -> None:
    """``z_range``: (2,) for all cells or (C, 2) per cell."""
    save_npz(
        folder / "cells.npz",
        cell_id=np.asarray(cell_ids, dtype=str).reshape(-1),
        box=cells.boxes,
        z_range=np.broadcast_to(np.asarray(z_range, np.float64), (len(cells), 2)).copy(),
        object_offsets=cells.object_offsets,
        object_source=cells.object_source,
        object_cluster=cells.object_cluster,
        block_cell=cells.block_cell,
        block_object=cells.block_object,
        block_offsets=cells.block_offsets,
        labels=cells.labels,
    )


def save_queries(folder: Path, queries: Queries) -> None:
    texts = np.asarray(queries.texts(), dtype=str).reshape(len(queries.desc_pose), -1)
    save_npz(folder / "queries.npz", hint_text=texts, **vars(queries))


def save_scene(
    data: Path,
    scene: str,
    objects: Objects,
    origin,
    tile_m: float,
    cells: Cells,
    cell_ids,
    z_range,
    queries: Queries,
) -> None:
    folder = scene_dir(data, scene)
    folder.mkdir(parents=True, exist_ok=True)
    save_objects(folder, objects, origin, tile_m)
    save_cells(folder, cells, cell_ids, z_range)
    save_queries(folder, queries)


class Scene:
    """One prepared scene, loaded for reading cells and queries.

    >>> scene = Scene(DATA, "synth_drive_0001_sync")
    >>> cell = scene.cell(0)      # dict: cell_id, box, objects (list of dicts)
    >>> query = scene.query(0)    # dict: pose_xy, cell, hints (list of str), ...
    """

    def __init__(self, data: Path, scene: str) -> None:
        d = scene_dir(data, scene)
        if not (d / "scene.json").is_file():
            raise InputError(f"{d}: scene {scene} is not prepared (no scene.json)")
        self.name = scene
        self.objects = load_npz(d / "objects.npz")
        self.cells = load_npz(d / "cells.npz")
        self.queries = load_npz(d / "queries.npz")
        self._keys: dict[int, np.ndarray] = {}
        self._cells = Cells(
            boxes=self.cells["box"],
            **{k: self.cells[k] for k in Cells.__dataclass_fields__ if k != "boxes"},
        )

    @property
    def num_cells(self) -> int:
        return len(self.cells["cell_id"])

    @property
    def num_descriptions(self) -> int:
        return len(self.queries["desc_pose"])

    def _object_points(self, o: int) -> tuple[np.ndarray, np.ndarray]:
        a, b = self.objects["offsets"][o], self.objects["offsets"][o + 1]
        return self.objects["xyz"][a:b], self.objects["rgb"][a:b]

    def _in_box(self, o: int, box: np.ndarray) -> np.ndarray:
        """Indices (increasing) of object o's points inside ``box``.

        A stuff object's points are sorted by tile, so only the tiles under the box are read.
        """
        xyz, _ = self._object_points(o)
        tile_m = float(self.objects["tile_m"])
        if not self.objects["is_stuff"][o] or tile_m <= 0:
            return np.flatnonzero(in_box(xyz.astype(np.float64), box))
        if o not in self._keys:
            self._keys[o] = tile_keys(xyz.astype(np.float64), tile_m, self.objects["origin"])
        return points_in_box(xyz, self._keys[o], tile_m, self.objects["origin"], box)

    def cell_object_points(self, c: int, j: int) -> np.ndarray:
        """Indices (increasing), into its source object's points, of cell c's j-th object."""
        return self._cells.object_points(c, j, self._in_box)

    def cell(self, c: int) -> dict[str, Any]:
        """Cell c with its objects' points normalised to the cell (xy in [0, 1)).

        Returns ``cell_id``, ``box`` (4,), ``bbox_w`` (6,) and ``objects``: a list of dicts
        with ``source`` (object index), ``cluster``, ``class_name``, ``instance_id``,
        ``xyz`` (N, 3) normalised, ``rgb`` (N, 3) uint8.
        """
        cells = self.cells
        box = cells["box"][c]
        size = box[2] - box[0]
        z0, z1 = cells["z_range"][c]
        a, b = cells["object_offsets"][c], cells["object_offsets"][c + 1]
        objects = []
        for j, (o, k) in enumerate(zip(cells["object_source"][a:b], cells["object_cluster"][a:b])):
            xyz, rgb = self._object_points(int(o))
            mask = self.cell_object_points(c, j)
            pts = (xyz[mask].astype(np.float64) - [box[0], box[1], z0]) / size
            objects.append(
                {
                    "source": int(o),
                    "cluster": int(k),
                    "class_name": CLASS_NAMES[self.objects["class_index"][o]],
                    "instance_id": int(self.objects["instance_id"][o]),
                    "xyz": pts,
                    "rgb": rgb[mask],
                }
            )
        bbox_w = np.array([box[0], box[1], z0, box[2], box[3], z1])
        return {
            "cell_id": str(cells["cell_id"][c]),
            "box": box,
            "bbox_w": bbox_w,
            "objects": objects,
        }

    def query(self, d: int) -> dict[str, Any]:
        """Description d: its position, ground-truth cell and hints with their ground truth."""
        q = self.queries
        p = int(q["desc_pose"][d])
        out = {"pose_xy": q["pose_xy"][p], "cell": int(q["pose_cell"][p]), "pose_index": p}
        out["hints"] = [str(t) for t in q["hint_text"][d]]
        for name in q:
            if name.startswith("hint_") and name != "hint_text":
                out[name] = q[name][d]
        return out


def read_splits(data: Path) -> dict[str, list[str]]:
    path = Path(data) / "splits.json"
    if not path.is_file():
        raise InputError(f"{data}: not a prepared dataset (no splits.json)")
    return json.loads(path.read_text())
