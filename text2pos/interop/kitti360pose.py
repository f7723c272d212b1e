"""Interop with the preprocessed KITTI360Pose files that Text2Pos, Text2Loc and others read.

Those are ``cells/<scene>.pkl`` (a list of ``Cell``) and ``poses/<scene>.pkl`` (a list of
``Pose``, one per description), pickles of classes of the module
``datapreparation.kitti360pose.imports``. ``export`` writes such files from a text2pos dataset;
``import_`` reads them with an unpickler that admits exactly those classes and numpy
arrays: plain ``pickle.load`` would run whatever code a file asks for.
"""

from __future__ import annotations

import contextlib
import io
import json
import pickle
import sys
import types
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from tqdm import tqdm

from text2pos.dataset import schema
from text2pos.dataset.cells import Cells
from text2pos.dataset.descriptions import DIRECTIONS, STRATEGIES, Queries
from text2pos.dataset.objects import Objects
from text2pos.dataset.stats import scene_stats, summarize
from text2pos.errors import InputError
from text2pos.io import write_bytes, write_json
from text2pos.kitti360.splits import KITTI360POSE_SPLITS
from text2pos.labels import (
    CLASS_INDEX,
    CLASS_NAMES,
    COLOR_NAMES,
    KITTI360POSE_COLOR_NAMES,
    color_name,
)

PICKLE_MODULE = "datapreparation.kitti360pose.imports"


class _Record:
    """A plain attribute bag; pickled as the KITTI360Pose class of the same name."""

    def __init__(self, **fields) -> None:
        self.__dict__.update(fields)


class Object3d(_Record):
    """``id`` (unique in its cell), ``instance_id``, ``xyz`` (N, 3) in the cell's [0, 1]
    frame, ``rgb`` (N, 3) in [0, 1], ``label`` (class name)."""


class Cell(_Record):
    """``scene_name``, ``id``, ``objects`` (list of Object3d), ``cell_size``, ``bbox_w``."""


class Pose(_Record):
    """``pose`` (xyz in the best cell's frame), ``pose_w`` (world), ``cell_id``,
    ``scene_name``, ``descriptions`` (list of DescriptionBestCell), ``described_by``."""


class DescriptionBestCell(_Record):
    """One hint and its ground truth in the best cell (``is_matched``, offsets)."""


CLASSES = {cls.__name__: cls for cls in (Object3d, Cell, Pose, DescriptionBestCell)}
for _cls in CLASSES.values():
    _cls.__module__ = PICKLE_MODULE

# What a KITTI360Pose pickle may reference besides the classes above: numpy's array,
# dtype and scalar reconstruction, the generic object reconstructor, and ``_codecs.encode``,
# through which pickle protocol 2 (Python 2's) carries bytes (PyTorch's ``weights_only``
# loader allows it for the same reason; it turns text into bytes and runs nothing).
ALLOWED_GLOBALS = {(PICKLE_MODULE, name) for name in CLASSES} | {
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "scalar"),
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
    ("copyreg", "_reconstructor"),
    ("builtins", "object"),
    ("_codecs", "encode"),
}


class RestrictedUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str):
        if (module, name) not in ALLOWED_GLOBALS:
            raise pickle.UnpicklingError(
                f"refusing to load {module}.{name}: a KITTI360Pose pickle holds only "
                f"{', '.join(sorted(CLASSES))} and numpy arrays"
            )
        if module == PICKLE_MODULE:
            return CLASSES[name]
        return super().find_class(module, name)


def restricted_load(path: Path):
    """Unpickle a KITTI360Pose file, refusing anything but its classes and numpy arrays."""
    try:
        with open(path, "rb") as f:
            return RestrictedUnpickler(f).load()
    except pickle.UnpicklingError as error:
        raise InputError(f"{path}: {error}") from None
    except (EOFError, ValueError, TypeError, AttributeError, IndexError) as error:
        raise InputError(f"{path}: not a valid KITTI360Pose pickle ({error})") from None


@contextlib.contextmanager
def _pickle_module() -> Iterator[None]:
    """Make ``datapreparation.kitti360pose.imports`` importable while pickling."""
    names = ["datapreparation", "datapreparation.kitti360pose", PICKLE_MODULE]
    saved = {n: sys.modules.get(n) for n in names}
    for n in names:
        sys.modules[n] = types.ModuleType(n)
    for cls_name, cls in CLASSES.items():
        setattr(sys.modules[PICKLE_MODULE], cls_name, cls)
    try:
        yield
    finally:
        for n, module in saved.items():
            if module is None:
                sys.modules.pop(n, None)
            else:
                sys.modules[n] = module


def _dump(value, path: Path) -> None:
    buffer = io.BytesIO()
    with _pickle_module():
        pickle.dump(value, buffer, protocol=4)
    write_bytes(path, buffer.getvalue())


def export(data: Path, out: Path) -> Path:
    """Write ``out/cells/<scene>.pkl`` and ``out/poses/<scene>.pkl`` for every scene."""
    data, out = Path(data), Path(out)
    splits = schema.read_splits(data)
    (out / "cells").mkdir(parents=True, exist_ok=True)
    (out / "poses").mkdir(parents=True, exist_ok=True)
    for scene_name in tqdm([s for v in splits.values() for s in v], desc="export", unit="scene"):
        scene = schema.Scene(data, scene_name)
        cells = []
        for c in range(scene.num_cells):
            cell = scene.cell(c)
            objects = [
                Object3d(
                    id=j,
                    instance_id=obj["instance_id"],
                    xyz=obj["xyz"],
                    rgb=obj["rgb"].astype(np.float64) / 255.0,
                    label=obj["class_name"],
                )
                for j, obj in enumerate(cell["objects"])
            ]
            size = float(cell["box"][2] - cell["box"][0])
            cells.append(
                Cell(
                    scene_name=scene_name,
                    id=cell["cell_id"],
                    objects=objects,
                    cell_size=size,
                    bbox_w=cell["bbox_w"],
                )
            )
        poses = []
        q = scene.queries
        for d in range(scene.num_descriptions):
            p = int(q["desc_pose"][d])
            c = int(q["pose_cell"][p])
            bbox = cells[c].bbox_w
            size = cells[c].cell_size
            pose_w = np.array([*q["pose_xy"][p], bbox[2]])
            hints = []
            for h in range(q["hint_class"].shape[1]):
                j = int(q["hint_cell_object"][d, h])
                closest = q["hint_closest"][d, h].astype(np.float64)
                hints.append(
                    DescriptionBestCell(
                        object_id=j,
                        object_instance_id=_instance_id(scene, q["hint_source"][d, h]),
                        object_label=_class_name(q["hint_class"][d, h]),
                        object_color_rgb=q["hint_rgb"][d, h].astype(np.float64) / 255.0,
                        object_color_text=KITTI360POSE_COLOR_NAMES[q["hint_color"][d, h]],
                        direction=DIRECTIONS[q["hint_direction"][d, h]],
                        offset_center=q["hint_offset_center"][d, h].astype(np.float64),
                        offset_closest=q["hint_offset_closest"][d, h].astype(np.float64),
                        closest_point=(closest - bbox[:3]) / size,
                        best_offset_center=q["hint_best_offset_center"][d, h].astype(np.float64),
                        best_offset_closest=q["hint_best_offset_closest"][d, h].astype(np.float64),
                        is_matched=j >= 0,
                    )
                )
            poses.append(
                Pose(
                    pose=(pose_w - bbox[:3]) / size,
                    pose_w=pose_w,
                    cell_id=cells[c].id,
                    scene_name=scene_name,
                    descriptions=hints,
                    described_by=STRATEGIES[q["desc_strategy"][d]],
                )
            )
        _dump(cells, out / "cells" / f"{scene_name}.pkl")
        _dump(poses, out / "poses" / f"{scene_name}.pkl")
    # Not part of the published format, but lets an import restore the split.
    write_json(out / "splits.json", splits)
    return out


def _instance_id(scene, source) -> int:
    return int(scene.objects["instance_id"][source]) if source >= 0 else -1


def _class_name(index) -> str:
    return CLASS_NAMES[int(index)]


def _scene_from_pickles(cells_in: list, poses_in: list, path: Path):
    """Convert unpickled KITTI360Pose cells and poses into the arrays of text2pos' dataset."""
    xyz, rgb, counts, classes, instances = [], [], [], [], []
    boxes, cell_ids, sources = [], [], []
    object_of: dict[tuple[str, int], int] = {}
    for cell in cells_in:
        if not isinstance(cell, Cell):
            raise InputError(f"{path}: expected a list of Cell, found {type(cell).__name__}")
        bbox = np.asarray(cell.bbox_w, dtype=np.float64)
        size = float(cell.cell_size)
        box = np.array([bbox[0], bbox[1], bbox[0] + size, bbox[1] + size])
        for obj in cell.objects:
            if obj.label not in CLASS_INDEX or obj.label == "pad":
                raise InputError(f"{path}: cell {cell.id}: unknown class {obj.label!r}")
            world = np.asarray(obj.xyz, np.float64) * size + bbox[:3]
            # Stay inside the half-open cell square despite rounding.
            world[:, 0] = np.minimum(world[:, 0], np.nextafter(np.float32(box[2]), -np.inf))
            world[:, 1] = np.minimum(world[:, 1], np.nextafter(np.float32(box[3]), -np.inf))
            object_of[(cell.id, int(obj.id))] = len(counts)
            xyz.append(world)
            colour = np.asarray(obj.rgb, np.float64)
            if colour.shape != world.shape or not np.isfinite(colour).all():
                raise InputError(f"{path}: cell {cell.id}: object colours do not fit its points")
            rgb.append(np.rint(colour.clip(0, 1) * 255).astype(np.uint8))
            counts.append(len(world))
            classes.append(CLASS_INDEX[obj.label])
            instances.append(int(obj.instance_id))
            sources.append(len(counts) - 1)
        boxes.append(box)
        cell_ids.append(str(cell.id))
    per_cell = [len(cell.objects) for cell in cells_in]
    objects = Objects(
        xyz=np.concatenate(xyz).astype(np.float32).astype(np.float64) if xyz else np.zeros((0, 3)),
        rgb=np.concatenate(rgb) if rgb else np.zeros((0, 3), np.uint8),
        offsets=np.concatenate([[0], np.cumsum(counts, dtype=np.int64)]),
        class_index=np.array(classes, np.int16),
        instance_id=np.array(instances, np.int32),
        is_stuff=np.zeros(len(counts), bool),
    )
    cells = Cells(
        boxes=np.array(boxes, np.float64).reshape(-1, 4),
        object_offsets=np.concatenate([[0], np.cumsum(per_cell, dtype=np.int64)]),
        object_source=np.array(sources, np.int32),
        object_cluster=np.zeros(len(sources), np.int16),
        block_cell=np.zeros(0, np.int32),
        block_object=np.zeros(0, np.int32),
        block_offsets=np.zeros(1, np.int64),
        labels=np.zeros(0, np.uint8),
    )
    cell_index = {cid: i for i, cid in enumerate(cell_ids)}
    rows: dict[str, list] = {name: [] for name in Queries.__dataclass_fields__}
    position_of: dict[tuple, int] = {}
    for pose in poses_in:
        if not isinstance(pose, Pose):
            raise InputError(f"{path}: expected a list of Pose, found {type(pose).__name__}")
        if pose.cell_id not in cell_index:
            raise InputError(f"{path}: pose refers to unknown cell {pose.cell_id!r}")
        c = cell_index[pose.cell_id]
        cell = cells_in[c]
        bbox = np.asarray(cell.bbox_w, np.float64)
        size = float(cell.cell_size)
        pose_w = np.asarray(pose.pose_w, np.float64)
        key = (pose.cell_id, *np.round(pose_w[:2], 6))
        if key not in position_of:
            position_of[key] = len(rows["pose_xy"])
            rows["pose_xy"].append(pose_w[:2])
            rows["pose_location"].append(len(rows["pose_location"]))
            rows["pose_cell"].append(c)
        rows["desc_pose"].append(position_of[key])
        described = str(pose.described_by)
        strategy = next((i for i, s in enumerate(STRATEGIES) if described.startswith(s[:5])), 0)
        rows["desc_strategy"].append(strategy)
        hint = {name: [] for name in rows if name.startswith("hint_")}
        for h in pose.descriptions:
            j = int(h.object_id) if h.is_matched else -1
            src = object_of.get((pose.cell_id, j), -1) if j >= 0 else -1
            rgb255 = np.asarray(h.object_color_rgb, np.float64) * 255
            offset_center = np.asarray(h.offset_center, np.float64)[:2]
            hint["hint_source"].append(src)
            hint["hint_cluster"].append(0)
            hint["hint_class"].append(CLASS_INDEX[h.object_label])
            hint["hint_color"].append(COLOR_NAMES.index(str(color_name(rgb255))))
            hint["hint_direction"].append(DIRECTIONS.index(h.direction))
            hint["hint_rgb"].append(rgb255)
            center = np.array([*(pose_w[:2] - offset_center * size), bbox[2]])
            hint["hint_center"].append(center)
            hint["hint_closest"].append(np.asarray(h.closest_point, np.float64) * size + bbox[:3])
            hint["hint_cell_object"].append(j)
            hint["hint_offset_center"].append(offset_center)
            hint["hint_offset_closest"].append(np.asarray(h.offset_closest, np.float64)[:2])
            hint["hint_best_offset_center"].append(np.asarray(h.best_offset_center, np.float64)[:2])
            hint["hint_best_offset_closest"].append(
                np.asarray(h.best_offset_closest, np.float64)[:2]
            )
        for name, values in hint.items():
            rows[name].append(values)
    num_hints = len(rows["hint_class"][0]) if rows["hint_class"] else 0
    return objects, cells, cell_ids, Queries.from_rows(rows, num_hints)


def import_(src: Path, data: Path) -> Path:
    """Read ``src/cells/*.pkl`` and ``src/poses/*.pkl`` into a dataset at ``data``.

    Scenes go to the split of ``src/splits.json`` (written by ``export``) if there is one,
    else to the split KITTI360Pose gives them, else to ``test``.
    """
    src, data = Path(src), Path(data)
    cell_files = sorted((src / "cells").glob("*.pkl"))
    if not cell_files:
        raise InputError(f"{src}: no cells/<scene>.pkl files")
    per_scene, splits = {}, {"train": [], "val": [], "test": []}
    known = KITTI360POSE_SPLITS
    if (src / "splits.json").is_file():
        known = json.loads((src / "splits.json").read_text())
    for cell_file in tqdm(cell_files, desc="import", unit="scene"):
        scene_name = cell_file.stem
        pose_file = src / "poses" / cell_file.name
        if not pose_file.is_file():
            raise InputError(f"{pose_file}: scene {scene_name} has cells but no poses")
        cells_in, poses_in = restricted_load(cell_file), restricted_load(pose_file)
        if not isinstance(cells_in, list) or not isinstance(poses_in, list):
            raise InputError(f"{cell_file}: expected lists of Cell and Pose")
        try:
            objects, cells, cell_ids, queries = _scene_from_pickles(cells_in, poses_in, cell_file)
            z_range = np.array([[c.bbox_w[2], c.bbox_w[5]] for c in cells_in], np.float64)
            arrays = [objects.xyz, objects.rgb, cells.boxes, z_range, queries.pose_xy]
        except (AttributeError, TypeError, ValueError, KeyError, IndexError) as error:
            reason = str(error).splitlines()[0] if str(error) else type(error).__name__
            raise InputError(f"{cell_file}: not a KITTI360Pose scene ({reason})") from None
        if not all(np.isfinite(np.asarray(a, np.float64)).all() for a in arrays):
            raise InputError(f"{cell_file}: non-finite coordinates or colours")
        z_range = z_range.reshape(-1, 2)
        schema.save_scene(
            data, scene_name, objects, np.zeros(2), 0.0, cells, cell_ids, z_range, queries
        )
        stats = scene_stats(objects, cells, queries, objects.xyz[:, :2], None)
        write_json(schema.scene_dir(data, scene_name) / "scene.json", stats)
        per_scene[scene_name] = stats
        split = next((k for k, v in known.items() if scene_name in v), "test")
        splits[split].append(scene_name)
    write_json(data / "splits.json", splits)
    write_json(
        data / "config.json",
        {
            "schema_version": schema.SCHEMA_VERSION,
            "source": str(src.resolve()),
            "imported": "kitti360pose",
        },
    )
    write_json(data / "stats.json", summarize(per_scene, splits))
    return data
