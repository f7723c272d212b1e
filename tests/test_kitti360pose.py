import os
import pickle

import numpy as np
import pytest

from text2pos.dataset import schema
from text2pos.errors import InputError
from text2pos.interop import kitti360pose


@pytest.fixture(scope="module")
def exported(tiny_data, tmp_path_factory):
    return kitti360pose.export(tiny_data, tmp_path_factory.mktemp("k360pose"))


def test_export_has_the_published_fields(exported, tiny_data):
    scene_name = schema.read_splits(tiny_data)["val"][0]
    cells = kitti360pose.restricted_load(exported / "cells" / f"{scene_name}.pkl")
    poses = kitti360pose.restricted_load(exported / "poses" / f"{scene_name}.pkl")
    cell = cells[0]
    assert set(vars(cell)) == {"scene_name", "id", "objects", "cell_size", "bbox_w"}
    assert len(cell.id) == 10 and cell.cell_size == 30.0 and len(cell.bbox_w) == 6
    obj = cell.objects[0]
    assert set(vars(obj)) == {"id", "instance_id", "xyz", "rgb", "label"}
    assert obj.xyz.shape[1] == 3 and 0 <= obj.rgb.min() and obj.rgb.max() <= 1
    pose = poses[0]
    assert set(vars(pose)) == {
        "pose",
        "pose_w",
        "cell_id",
        "scene_name",
        "descriptions",
        "described_by",
    }
    hint = pose.descriptions[0]
    assert set(vars(hint)) == {
        "object_id",
        "object_instance_id",
        "object_label",
        "object_color_rgb",
        "object_color_text",
        "direction",
        "offset_center",
        "offset_closest",
        "closest_point",
        "best_offset_center",
        "best_offset_closest",
        "is_matched",
    }
    # the pickle names the classes of the published code
    raw = (exported / "cells" / f"{scene_name}.pkl").read_bytes()
    assert b"datapreparation.kitti360pose.imports" in raw


def test_roundtrip(exported, tiny_data, tmp_path):
    back = kitti360pose.import_(exported, tmp_path / "imported")
    assert schema.read_splits(back) == schema.read_splits(tiny_data)
    for scenes in schema.read_splits(tiny_data).values():
        for scene_name in scenes:
            a, b = schema.Scene(tiny_data, scene_name), schema.Scene(back, scene_name)
            assert a.num_cells == b.num_cells and a.num_descriptions == b.num_descriptions
            for c in range(0, a.num_cells, 11):
                ca, cb = a.cell(c), b.cell(c)
                assert ca["cell_id"] == cb["cell_id"]
                assert len(ca["objects"]) == len(cb["objects"])
                for oa, ob in zip(ca["objects"], cb["objects"]):
                    assert oa["class_name"] == ob["class_name"]
                    assert oa["instance_id"] == ob["instance_id"]
                    np.testing.assert_allclose(oa["xyz"], ob["xyz"], atol=1e-4)
                    np.testing.assert_array_equal(oa["rgb"], ob["rgb"])
            qa, qb = a.queries, b.queries
            for key in (
                "hint_text",
                "hint_class",
                "hint_color",
                "hint_direction",
                "hint_cell_object",
                "desc_strategy",
            ):
                np.testing.assert_array_equal(qa[key], qb[key], err_msg=key)
            for key in (
                "hint_offset_center",
                "hint_offset_closest",
                "hint_best_offset_center",
                "hint_closest",
            ):
                np.testing.assert_allclose(qa[key], qb[key], atol=1e-3, err_msg=key)
            np.testing.assert_allclose(
                qa["pose_xy"][qa["desc_pose"]], qb["pose_xy"][qb["desc_pose"]], atol=1e-6
            )


def test_protocol_2_pickles_import(exported, tiny_data, tmp_path):
    """Pickles written with protocol 2 (bytes through ``_codecs.encode``) import the same."""
    import shutil

    old = tmp_path / "protocol2"
    shutil.copytree(exported, old)
    for path in sorted(old.glob("*/*.pkl")):
        value = kitti360pose.restricted_load(path)
        with kitti360pose._pickle_module():
            data = pickle.dumps(value, protocol=2)
        assert b"_codecs" in data  # numpy's array bytes travel as encoded text
        path.write_bytes(data)
    a = kitti360pose.import_(exported, tmp_path / "from4")
    b = kitti360pose.import_(old, tmp_path / "from2")
    for scene_name in sum(schema.read_splits(a).values(), []):
        for name in ("objects.npz", "cells.npz", "queries.npz"):
            fa = np.load(schema.scene_dir(a, scene_name) / name)
            fb = np.load(schema.scene_dir(b, scene_name) / name)
            for key in fa.files:
                np.testing.assert_array_equal(fa[key], fb[key], err_msg=f"{name}: {key}")


class Evil:
    def __reduce__(self):
        return (os.system, ("echo pwned > /tmp/text2pos_pwned",))


def test_restricted_unpickler_refuses_code(tmp_path):
    path = tmp_path / "cells.pkl"
    path.write_bytes(pickle.dumps([Evil()]))
    with pytest.raises(InputError, match=r"refusing to load (posix|os)\.system"):
        kitti360pose.restricted_load(path)
    assert not os.path.exists("/tmp/text2pos_pwned")


def test_restricted_unpickler_refuses_code_in_protocol_2(tmp_path):
    path = tmp_path / "cells.pkl"
    path.write_bytes(pickle.dumps([Evil(), b"bytes"], protocol=2))
    with pytest.raises(InputError, match=r"refusing to load (posix|os)\.system"):
        kitti360pose.restricted_load(path)
    assert not os.path.exists("/tmp/text2pos_pwned")


def test_restricted_unpickler_refuses_other_classes(tmp_path):
    path = tmp_path / "cells.pkl"
    path.write_bytes(pickle.dumps({"a": np.float64}))  # a numpy type that is not an array
    with pytest.raises(InputError, match="refusing"):
        kitti360pose.restricted_load(path)


def test_not_a_pickle(tmp_path):
    path = tmp_path / "cells.pkl"
    path.write_bytes(b"")
    with pytest.raises(InputError, match="not a valid KITTI360Pose pickle"):
        kitti360pose.restricted_load(path)


def test_import_needs_cells(tmp_path):
    with pytest.raises(InputError, match="no cells"):
        kitti360pose.import_(tmp_path, tmp_path / "out")
