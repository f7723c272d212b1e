import numpy as np
import pytest

from tests.conftest import vertices, write_drive
from text2pos.errors import InputError
from text2pos.kitti360.reader import list_drives, merge_windows, read_drive, read_poses

DRIVE = "2013_05_28_drive_0010_sync"


def test_windows_merge_by_instance_without_duplicates(tmp_path):
    # A building spans both windows; its points in the overlap are in both files.
    a = np.column_stack([np.arange(0, 10.0), np.zeros(10), np.zeros(10)])
    b = np.column_stack([np.arange(6, 16.0), np.zeros(10), np.zeros(10)])
    road = vertices([[0, 5, 0], [1, 5, 0]], 7, 7000)
    w1 = np.concatenate([vertices(a, 11, 11001), road])
    w2 = np.concatenate([vertices(b, 11, 11001), road])
    write_drive(tmp_path, DRIVE, [w1, w2])
    drive = read_drive(tmp_path, DRIVE)
    building = drive.instance == 11001
    assert building.sum() == 16  # 10 + 10 - 4 shared
    np.testing.assert_array_equal(np.sort(drive.xyz[building, 0]), np.arange(16.0))
    assert (drive.semantic == 7).sum() == 2


def test_merge_keeps_distinct_points_at_same_place():
    # Same xyz, different instance: two objects touching, both points stay.
    w = np.concatenate([vertices([[1, 2, 3]], 11, 11001), vertices([[1, 2, 3]], 11, 11002)])
    merged = merge_windows([w, w])
    assert len(merged) == 2
    assert sorted(merged["instance"]) == [11001, 11002]


def test_labels_outside_kitti360pose_are_dropped(tmp_path):
    w = np.concatenate([vertices([[0, 0, 0]], 26, 26001), vertices([[1, 0, 0]], 17, 17001)])
    write_drive(tmp_path, DRIVE, [w])
    drive = read_drive(tmp_path, DRIVE)
    assert drive.semantic.tolist() == [17]


def test_poses(tmp_path):
    write_drive(tmp_path, DRIVE, [vertices([[0, 0, 0]], 7, 7000)], num_frames=5)
    frames, poses = read_poses(tmp_path / "data_poses" / DRIVE / "poses.txt")
    assert frames.tolist() == [0, 1, 2, 3, 4]
    assert poses.shape == (5, 3, 4)
    np.testing.assert_allclose(poses[:, 0, 3], np.arange(5))


def test_poses_wrong_column_count(tmp_path):
    path = tmp_path / "poses.txt"
    path.write_text("0 1 0 0 0 0 1 0 0 0 0 1 0\n1 1 0 0 0 0 1 0 0 0 0 1\n")
    with pytest.raises(InputError, match=r"poses.txt:2: expected 13 columns"):
        read_poses(path)


def test_poses_not_numeric(tmp_path):
    path = tmp_path / "poses.txt"
    path.write_text("0 1 0 0 0 0 1 0 0 0 0 1 abc\n")
    with pytest.raises(InputError, match="non-numeric"):
        read_poses(path)


def test_missing_root(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        list_drives(tmp_path / "nowhere")


def test_missing_semantics_folder(tmp_path):
    (tmp_path / "data_poses").mkdir()
    with pytest.raises(InputError, match="data_3d_semantics"):
        list_drives(tmp_path)


def test_drive_without_poses(tmp_path):
    write_drive(tmp_path, DRIVE, [vertices([[0, 0, 0]], 7, 7000)])
    (tmp_path / "data_poses" / DRIVE / "poses.txt").unlink()
    with pytest.raises(InputError, match="has no poses"):
        read_drive(tmp_path, DRIVE)


def test_drive_without_windows(tmp_path):
    write_drive(tmp_path, DRIVE, [])
    with pytest.raises(InputError, match="no .ply windows"):
        read_drive(tmp_path, DRIVE)


def test_bad_window_names_the_file(tmp_path):
    write_drive(tmp_path, DRIVE, [vertices([[0, 0, 0]], 7, 7000)])
    bad = tmp_path / "data_3d_semantics" / "train" / DRIVE / "static" / "0000000100_0000000200.ply"
    bad.write_bytes(b"\x00\x01garbage")
    with pytest.raises(InputError, match="0000000100_0000000200.ply: not a PLY"):
        read_drive(tmp_path, DRIVE)
