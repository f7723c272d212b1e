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

# The fields of each scene file: numpy kinds and shape (None: any length).
_FLOAT, _INT, _STR = "f", "iu", "U"
_FIELDS: dict[str, dict[str, tuple[str, tuple[int | None, ...]]]] = {
    "objects.npz": {
        "xyz": (_FLOAT, (None, 3)),
        "rgb": ("u", (None, 3)),
        "offsets": (_INT, (None,)),
        "class_index": (_INT, (None,)),
        "instance_id": (_INT, (None,)),
        "is_stuff": ("b", (None,)),
        "origin": (_FLOAT, (2,)),
        "tile_m": (_FLOAT, ()),
    },
    "cells.npz": {
        "cell_id": (_STR, (None,)),
        "box": (_FLOAT, (None, 4)),
        "z_range": (_FLOAT, (None, 2)),
        "object_offsets": (_INT, (None,)),
        "object_source": (_INT, (None,)),
        "object_cluster": (_INT, (None,)),
        "block_cell": (_INT, (None,)),
        "block_object": (_INT, (None,)),
        "block_offsets": (_INT, (None,)),
        "labels": ("u", (None,)),
    },
    "queries.npz": {
        "pose_xy": (_FLOAT, (None, 2)),
        "pose_location": (_INT, (None,)),
        "pose_cell": (_INT, (None,)),
        "desc_pose": (_INT, (None,)),
        "desc_strategy": (_INT, (None,)),
        "hint_text": (_STR, (None, None)),
        **{
            f"hint_{name}": (_INT, (None, None))
            for name in ("source", "cluster", "class", "color", "direction", "cell_object")
        },
        **{f"hint_{name}": (_FLOAT, (None, None, 3)) for name in ("rgb", "center", "closest")},
        **{
            f"hint_{name}": (_FLOAT, (None, None, 2))
            for name in (
                "offset_center",
                "offset_closest",
                "best_offset_center",
                "best_offset_closest",
            )
        },
    },
}


def scene_dir(data: Path, scene: str) -> Path:
    return Path(data) / "scenes" / scene


def save_npz(path: Path, **arrays: np.ndarray) -> None:
    """Write a dataset npz (compressed, stamped with the schema version) atomically."""
    io.save_npz(path, schema_version=np.int32(SCHEMA_VERSION), **arrays)


def load_npz(path: Path) -> dict[str, np.ndarray]:
    """The arrays of a dataset npz; an unreadable file, another schema version or (for the
    scene files) a missing field or one of the wrong type or shape is an ``InputError``."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: missing dataset file")
    try:
        with np.load(path, allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
    except Exception as error:  # zip, zlib and numpy raise many types for a damaged file
        raise InputError(f"{path}: not a readable npz file ({type(error).__name__})") from None
    version = arrays.pop("schema_version", None)
    if version is None or version.shape != () or int(version) != SCHEMA_VERSION:
        raise InputError(f"{path}: dataset schema version {version}, expected {SCHEMA_VERSION}")
    for key, (kinds, shape) in _FIELDS.get(path.name, {}).items():
        value = arrays.get(key)
        if value is None:
            raise InputError(f"{path}: lacks the field {key}")
        if (
            value.dtype.kind not in kinds
            or value.ndim != len(shape)
            or any(want is not None and have != want for have, want in zip(value.shape, shape))
        ):
            expected = "(" + ", ".join("N" if n is None else str(n) for n in shape) + ")"
            raise InputError(
                f"{path}: field {key} is {value.dtype} {value.shape}, expected kind "
                f"{kinds!r} of shape {expected}"
            )
    return arrays


def _check_offsets(path: Path, name: str, offsets: np.ndarray, total: int) -> None:
    if len(offsets) == 0 or offsets[0] != 0 or offsets[-1] != total or np.any(np.diff(offsets) < 0):
        raise InputError(f"{path}: {name} are not offsets into {total} rows")


def _check_index(path: Path, name: str, index: np.ndarray, size: int, low: int = 0) -> None:
    if len(index) and (index.min() < low or index.max() >= size):
        raise InputError(f"{path}: {name} refers outside 0..{size - 1}")


def _check_scene(d: Path, objects: dict, cells: dict, queries: dict) -> None:
    """What ties a scene's files together, so that a damaged scene fails here, not later."""
    num_objects = len(objects["offsets"]) - 1
    _check_offsets(d / "objects.npz", "offsets", objects["offsets"], len(objects["xyz"]))
    for key in ("class_index", "instance_id", "is_stuff"):
        if len(objects[key]) != num_objects:
            raise InputError(f"{d / 'objects.npz'}: {key} has not one entry per object")
    _check_index(d / "objects.npz", "class_index", objects["class_index"], len(CLASS_NAMES), 1)
    if not np.isfinite(objects["xyz"]).all() or not np.isfinite(cells["box"]).all():
        raise InputError(f"{d}: non-finite coordinates")
    num_cells = len(cells["cell_id"])
    offsets = cells["object_offsets"]
    _check_offsets(d / "cells.npz", "object_offsets", offsets, len(cells["object_source"]))
    if len(cells["box"]) != num_cells or len(cells["z_range"]) != num_cells:
        raise InputError(f"{d / 'cells.npz'}: box and z_range need one row per cell")
    if len(offsets) != num_cells + 1 or len(cells["object_cluster"]) != offsets[-1]:
        raise InputError(f"{d / 'cells.npz'}: object_offsets do not fit the cells")
    _check_index(d / "cells.npz", "object_source", cells["object_source"], num_objects)
    _check_offsets(d / "cells.npz", "block_offsets", cells["block_offsets"], len(cells["labels"]))
    if (
        not len(cells["block_cell"])
        == len(cells["block_object"])
        == len(cells["block_offsets"]) - 1
    ):
        raise InputError(f"{d / 'cells.npz'}: block_cell, block_object and block_offsets differ")
    _check_index(d / "cells.npz", "block_cell", cells["block_cell"], num_cells)
    _check_index(d / "cells.npz", "block_object", cells["block_object"], num_objects)
    q = queries
    num_poses, num_desc = len(q["pose_xy"]), len(q["desc_pose"])
    if not np.isfinite(q["pose_xy"]).all():
        raise InputError(f"{d / 'queries.npz'}: non-finite positions")
    for key, value in q.items():
        expected = num_poses if key.startswith("pose_") else num_desc
        if len(value) != expected or (
            key.startswith("hint_") and value.shape[1:2] != q["hint_text"].shape[1:2]
        ):
            raise InputError(f"{d / 'queries.npz'}: {key} does not fit the descriptions")
    _check_index(d / "queries.npz", "desc_pose", q["desc_pose"], num_poses)
    _check_index(d / "queries.npz", "pose_cell", q["pose_cell"], num_cells)
    if num_desc:
        cell = q["pose_cell"][q["desc_pose"]]
        count = (offsets[cell + 1] - offsets[cell])[:, None]
        if np.any(q["hint_cell_object"] >= count) or np.any(q["hint_cell_object"] < -1):
            raise InputError(f"{d / 'queries.npz'}: hint_cell_object refers outside its cell")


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
    texts = np.asarray(queries.texts(), dtype=str).reshape(queries.hint_class.shape)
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
        _check_scene(d, self.objects, self.cells, self.queries)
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
