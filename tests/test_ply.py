import numpy as np
import pytest

from tests.conftest import vertices
from text2pos.errors import InputError
from text2pos.kitti360.ply import read_ply, write_ply


def test_roundtrip_is_exact(tmp_path):
    rng = np.random.default_rng(0)
    v = vertices(rng.normal(size=(100, 3)) * 100, 11, 11001, rng.integers(0, 255, (100, 3)))
    write_ply(tmp_path / "a.ply", v)
    back = read_ply(tmp_path / "a.ply")
    assert back.dtype.names == v.dtype.names
    assert back.tobytes() == v.tobytes()


def test_not_a_ply(tmp_path):
    (tmp_path / "a.ply").write_text("hello world")
    with pytest.raises(InputError, match="not a PLY"):
        read_ply(tmp_path / "a.ply")


def test_truncated(tmp_path):
    write_ply(tmp_path / "a.ply", vertices(np.zeros((50, 3)), 7, 7000))
    data = (tmp_path / "a.ply").read_bytes()
    (tmp_path / "a.ply").write_bytes(data[:-10])
    with pytest.raises(InputError, match="truncated"):
        read_ply(tmp_path / "a.ply")


def test_header_without_end(tmp_path):
    (tmp_path / "a.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 3\n")
    with pytest.raises(InputError, match="end_header"):
        read_ply(tmp_path / "a.ply")


def test_missing_property(tmp_path):
    v = vertices(np.zeros((5, 3)), 7, 7000)
    names = [n for n in v.dtype.names if n != "instance"]
    write_ply(tmp_path / "a.ply", v[names].copy())
    with pytest.raises(InputError, match="instance"):
        read_ply(tmp_path / "a.ply")


def test_ascii_is_refused(tmp_path):
    (tmp_path / "a.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1.0\n"
    )
    with pytest.raises(InputError, match="ascii"):
        read_ply(tmp_path / "a.ply")


def test_nan_coordinates(tmp_path):
    xyz = np.zeros((5, 3))
    xyz[2, 1] = np.nan
    write_ply(tmp_path / "a.ply", vertices(xyz, 7, 7000))
    with pytest.raises(InputError, match="non-finite y"):
        read_ply(tmp_path / "a.ply")


def test_big_endian_is_read(tmp_path):
    v = vertices(np.arange(12).reshape(4, 3), 8, 8000)
    header = (
        "ply\nformat binary_big_endian 1.0\nelement vertex 4\n"
        + "".join(
            f"property {t} {n}\n"
            for n, t in [
                ("x", "float"),
                ("y", "float"),
                ("z", "float"),
                ("red", "uchar"),
                ("green", "uchar"),
                ("blue", "uchar"),
                ("semantic", "int"),
                ("instance", "int"),
                ("visible", "uchar"),
                ("confidence", "float"),
            ]
        )
        + "end_header\n"
    )
    big = v.astype(v.dtype.newbyteorder(">"))
    (tmp_path / "a.ply").write_bytes(header.encode() + big.tobytes())
    back = read_ply(tmp_path / "a.ply")
    np.testing.assert_array_equal(back["x"], v["x"])
    np.testing.assert_array_equal(back["semantic"], v["semantic"])


def _resave(v: np.ndarray, names: list[str], extra: dict | None = None) -> np.ndarray:
    """``v`` as another tool writes it: properties in the order ``names``, plus ``extra``
    columns (name -> numpy dtype), e.g. normals."""
    extra = extra or {}
    dtype = [(n, v.dtype[n]) for n in names] + [(n, t) for n, t in extra.items()]
    out = np.zeros(len(v), dtype)
    for n in names:
        out[n] = v[n]
    for n in extra:
        out[n] = np.arange(len(v))
    return out


def test_properties_are_read_by_name(tmp_path):
    rng = np.random.default_rng(1)
    v = vertices(rng.normal(size=(30, 3)), 11, 11003, rng.integers(0, 255, (30, 3)))
    shuffled = ["instance", "blue", "z", "semantic", "x", "red", "confidence", "y", "green"]
    resaved = _resave(v, shuffled, {"nx": "<f4", "scalar_label": "<f8"})
    write_ply(tmp_path / "a.ply", resaved)
    back = read_ply(tmp_path / "a.ply")
    assert back.dtype == v.dtype  # the KITTI-360 layout, whatever the file's
    for name in shuffled:
        np.testing.assert_array_equal(back[name], v[name])
    assert (back["visible"] == 1).all()  # absent in the file: the default


def test_wrong_property_type(tmp_path):
    v = vertices(np.zeros((4, 3)), 7, 7000)
    bad = np.zeros(4, [(n, "<f4" if n == "red" else v.dtype[n]) for n in v.dtype.names])
    write_ply(tmp_path / "a.ply", bad)
    with pytest.raises(InputError, match="a.ply: PLY property red is float, expected uchar"):
        read_ply(tmp_path / "a.ply")


def test_windows_with_different_property_orders_merge(tmp_path):
    from tests.conftest import write_drive
    from text2pos.kitti360.reader import read_drive

    rng = np.random.default_rng(2)
    a = vertices(rng.uniform(0, 5, (40, 3)), 11, 11001)
    b = vertices(rng.uniform(5, 10, (40, 3)), 21, 21000)
    names = list(a.dtype.names)
    overlap = a[:10]
    resaved = _resave(np.concatenate([overlap, b]), names[::-1], {"intensity": "<f4"})
    write_drive(tmp_path, "d", [a, resaved])
    drive = read_drive(tmp_path, "d")
    assert len(drive.xyz) == 80  # the 10 points both windows hold are merged
    expect = np.concatenate([a, b])
    np.testing.assert_array_equal(drive.semantic, expect["semantic"])
    np.testing.assert_allclose(drive.xyz[:, 0], expect["x"])
