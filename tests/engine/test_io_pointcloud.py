"""Point cloud readers/writers: real files, round trips, the intensity rule, and garbage in."""

from __future__ import annotations

import io

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sane.errors import InputError
from sane.io import lzf
from sane.io.pointcloud import normalise_intensity, read_points, write_pcd, write_points


def _cloud(n=50, seed=0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pts = np.column_stack([rng.normal(0, 20, (n, 3)), rng.uniform(0, 1, n)])
    return pts.astype(np.float32)


# --- real data --------------------------------------------------------------------------------


def test_kitti_bin_real(kitti_object_dir):
    path = kitti_object_dir / "training" / "velodyne" / "000000.bin"
    pts = read_points(path)
    raw = np.fromfile(path, dtype=np.float32).reshape(-1, 4)
    assert pts.dtype == np.float32 and pts.shape == raw.shape
    np.testing.assert_array_equal(pts, raw)  # KITTI reflectance is already in [0, 1]
    assert 100_000 < len(pts) < 130_000


def test_nuscenes_pcd_bin_real(nuscenes_dir):
    path = next(nuscenes_dir.glob("*.pcd.bin"))
    pts = read_points(path)
    raw = np.fromfile(path, dtype=np.float32).reshape(-1, 5)
    assert pts.shape == (34688, 4)
    np.testing.assert_array_equal(pts[:, :3], raw[:, :3])
    np.testing.assert_allclose(pts[:, 3], raw[:, 3] / 255.0, rtol=1e-6)
    assert pts[:, 3].min() >= 0 and pts[:, 3].max() <= 1
    # the same bytes under a plain .bin name need columns=5 (the size alone cannot tell)
    np.testing.assert_array_equal(read_points(path, fmt=".bin", columns=5), pts)


def test_column_hint(tmp_path):
    np.zeros((3, 5), dtype=np.float32).tofile(tmp_path / "five.bin")
    with pytest.raises(InputError, match="columns=5") as err:
        read_points(tmp_path / "five.bin")
    assert "five.bin" in str(err.value)
    assert read_points(tmp_path / "five.bin", columns=5).shape == (3, 4)


# --- writers and round trips ------------------------------------------------------------------


@pytest.mark.parametrize("data", ["ascii", "binary", "binary_compressed"])
def test_pcd_round_trip(tmp_path, data):
    pts = _cloud(300)
    path = tmp_path / f"c_{data}.pcd"
    write_pcd(path, pts, data=data)
    back = read_points(path)
    np.testing.assert_array_equal(back, pts)
    assert f"DATA {data}".encode() in path.read_bytes()[:400]


@pytest.mark.parametrize("data", ["ascii", "binary", "binary_compressed"])
def test_pcd_round_trip_real_cloud(tmp_path, kitti_object_dir, data):
    pts = read_points(kitti_object_dir / "training" / "velodyne" / "000003.bin")[:20000]
    write_pcd(tmp_path / "c.pcd", pts, data=data)
    np.testing.assert_array_equal(read_points(tmp_path / "c.pcd"), pts)


@pytest.mark.parametrize("name", ["a.bin", "a.npy", "a.pcd", "a.pcd.bin"])
def test_write_points_round_trip(tmp_path, name):
    pts = _cloud(40)
    write_points(tmp_path / name, pts)
    back = read_points(tmp_path / name)
    np.testing.assert_allclose(back, pts, rtol=1e-6, atol=1e-7)


def test_write_points_three_columns_and_refusals(tmp_path):
    write_points(tmp_path / "a.bin", _cloud(5)[:, :3])
    assert np.all(read_points(tmp_path / "a.bin")[:, 3] == 0)
    with pytest.raises(InputError):
        write_points(tmp_path / "a.txt", _cloud(5))
    with pytest.raises(InputError):
        write_points(tmp_path / "b.bin", np.full((3, 4), np.nan))
    with pytest.raises(InputError):
        write_points(tmp_path / "b.bin", np.zeros((3, 2)))
    with pytest.raises(InputError):
        write_pcd(tmp_path / "b.pcd", _cloud(5), data="zip")
    assert not (tmp_path / "b.bin").exists()


def test_pcd_fields_mapping_and_types(tmp_path):
    """Extra fields, COUNT > 1, integer intensity and 'reflectance' spelled differently."""
    rec = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("_", "u1", (4,)),
                    ("reflectance", "u1"), ("ring", "<u2")])
    arr = np.zeros(3, dtype=rec)
    arr["x"], arr["y"], arr["z"] = [1, 2, 3], [4, 5, 6], [7, 8, 9]
    arr["reflectance"] = [0, 128, 255]
    header = ("VERSION .7\nFIELDS x y z _ reflectance ring\nSIZE 4 4 4 1 1 2\nTYPE F F F U U U\n"
              "COUNT 1 1 1 4 1 1\nWIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\n"
              "DATA binary\n")
    (tmp_path / "r.pcd").write_bytes(header.encode() + arr.tobytes())
    pts = read_points(tmp_path / "r.pcd")
    np.testing.assert_array_equal(pts[:, 0], [1, 2, 3])
    np.testing.assert_allclose(pts[:, 3], [0, 128 / 255, 1], rtol=1e-6)
    # no intensity field at all -> 0; a comment line and an ascii body
    text = ("# made by hand\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 1\n"
            "POINTS 2\nDATA ascii\n1 2 3\n4 5 6\n")
    (tmp_path / "n.pcd").write_text(text)
    np.testing.assert_array_equal(read_points(tmp_path / "n.pcd"),
                                  [[1, 2, 3, 0], [4, 5, 6, 0]])


def test_intensity_rule():
    np.testing.assert_allclose(normalise_intensity([0.0, 0.5, 1.0]), [0, 0.5, 1])
    np.testing.assert_allclose(normalise_intensity([0.0, 51.0, 255.0]), [0, 0.2, 1])
    np.testing.assert_allclose(normalise_intensity([0.0, 0.5], scale_255=True), [0, 0.5 / 255])
    np.testing.assert_allclose(normalise_intensity([0, 65535], dtype=np.uint16), [0, 1])
    np.testing.assert_allclose(normalise_intensity([-3.0, 300.0]), [0, 1])  # clipped


def test_npy_variants(tmp_path):
    pts = _cloud(10)
    np.save(tmp_path / "six.npy", np.column_stack([pts, np.ones((10, 2))]).astype(np.float64))
    np.testing.assert_allclose(read_points(tmp_path / "six.npy"), pts, rtol=1e-6)
    rec = np.zeros(4, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4"), ("intensity", "f4")])
    rec["x"] = [1, 2, 3, 4]
    np.save(tmp_path / "rec.npy", rec)
    assert read_points(tmp_path / "rec.npy")[:, 0].tolist() == [1, 2, 3, 4]


def test_drop_nonfinite(tmp_path):
    pts = _cloud(10)
    pts[3, 0] = np.nan
    pts.tofile(tmp_path / "nan.bin")
    with pytest.raises(InputError, match="NaN"):
        read_points(tmp_path / "nan.bin")
    assert read_points(tmp_path / "nan.bin", drop_nonfinite=True).shape == (9, 4)


# --- broken files -----------------------------------------------------------------------------

_PCD_HEAD = ("VERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
             "WIDTH {n}\nHEIGHT 1\nPOINTS {n}\nDATA {kind}\n")


def _npy_header(fields: dict) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, fields)
    return buf.getvalue()


def _broken_files(tmp_path):
    """(name, bytes) of files every reader must refuse with InputError."""
    good = _cloud(8)
    nan = good.copy()
    nan[2, 1] = np.nan
    inf = good.copy()
    inf[0, 3] = np.inf
    compressed = (tmp_path / "_ok.pcd")
    write_pcd(compressed, good, data="binary_compressed")
    cbytes = compressed.read_bytes()
    head_end = cbytes.index(b"DATA binary_compressed\n") + len(b"DATA binary_compressed\n")
    corrupt = bytearray(cbytes)
    corrupt[head_end + 8:] = b"\xff" * (len(corrupt) - head_end - 8)
    yield "truncated.bin", good.tobytes()[:-6]
    yield "nan.bin", nan.tobytes()
    yield "inf.bin", inf.tobytes()
    yield "empty.bin", b""
    yield "empty.pcd", b""
    yield "empty.npy", b""
    yield "five.pcd.bin", good.tobytes()[:-4]  # 31 floats: not a multiple of 5
    yield "garbage.pcd", bytes(range(256)) * 4
    tail = b"WIDTH 1\nPOINTS 1\nDATA ascii\n1 2 3\n"
    yield "bad_header.pcd", b"FIELDS x y z\nSIZE 4 4\nTYPE F F F\n" + tail
    yield "no_data_line.pcd", b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\n"
    yield "no_xyz.pcd", b"FIELDS a b c\nSIZE 4 4 4\nTYPE F F F\n" + tail
    yield "bad_type.pcd", b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F Q\n" + tail
    yield "bad_count.pcd", b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 0 1\n" + tail
    two_wide = tail.replace(b"1\nP", b"2\nP")
    yield "bad_points.pcd", b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n" + two_wide
    yield "bad_width.pcd", _PCD_HEAD.format(n="two", kind="ascii").encode() + b"1 2 3 4\n"
    yield "unknown_data.pcd", _PCD_HEAD.format(n=8, kind="zipped").encode() + good.tobytes()
    yield "truncated_binary.pcd", (_PCD_HEAD.format(n=8, kind="binary").encode()
                                   + good.tobytes()[:-1])
    yield "truncated_ascii.pcd", _PCD_HEAD.format(n=3, kind="ascii").encode() + b"1 2 3 4\n5 6 7\n"
    yield "text_ascii.pcd", _PCD_HEAD.format(n=1, kind="ascii").encode() + b"1 2 three 4\n"
    yield "nan_ascii.pcd", _PCD_HEAD.format(n=1, kind="ascii").encode() + b"1 nan 3 4\n"
    yield "garbage_ascii.pcd", _PCD_HEAD.format(n=1, kind="ascii").encode() + b"\xff\xfe\x00\x01"
    yield "truncated_compressed.pcd", cbytes[:-5]
    yield "corrupt_compressed.pcd", bytes(corrupt)
    yield "compressed_no_sizes.pcd", (_PCD_HEAD.format(n=8, kind="binary_compressed").encode()
                                      + b"\x01")
    yield "bomb_compressed.pcd", (_PCD_HEAD.format(n=10**8, kind="binary_compressed").encode()
                                  + np.array([4, 16 * 10**8], dtype="<u4").tobytes() + b"\x00abc")
    yield "bad_magic.npy", b"\x93NUMPX" + b"\x00" * 100
    yield "object.npy", (_npy_header({"descr": "|O", "fortran_order": False, "shape": (2,)})
                         + bytes(16))
    yield "huge_shape.npy", (_npy_header({"descr": "<f4", "fortran_order": False,
                                          "shape": (10**11, 4)}) + bytes(64))
    yield "fortran_short.npy", (_npy_header({"descr": "<f8", "fortran_order": True,
                                             "shape": (8, 4)}) + bytes(100))
    yield "unknown.xyz", good.tobytes()


def test_broken_corpus_raises_input_error(tmp_path):
    names = []
    for name, payload in _broken_files(tmp_path):
        path = tmp_path / name
        path.write_bytes(payload)
        with pytest.raises(InputError) as err:
            read_points(path)
        assert name in str(err.value), (name, str(err.value))
        names.append(name)
    assert len(names) > 20


def test_wrong_column_counts(tmp_path):
    np.save(tmp_path / "two.npy", np.zeros((5, 2), dtype=np.float32))
    np.save(tmp_path / "flat.npy", np.zeros(8, dtype=np.float32))
    np.save(tmp_path / "text.npy", np.array([["a", "b", "c", "d"]]))
    for name in ("two.npy", "flat.npy", "text.npy"):
        with pytest.raises(InputError, match=name):
            read_points(tmp_path / name)
    with pytest.raises(InputError):
        read_points(tmp_path / "missing.bin")
    with pytest.raises(InputError):
        read_points(tmp_path / "two.npy", columns=2)


def test_lzf_round_trip_and_corruption():
    rng = np.random.default_rng(1)
    noise = rng.integers(0, 4, 20000, dtype=np.uint8).tobytes()
    for data in (b"", b"x", b"ab" * 5000, bytes(5000), noise):
        assert lzf.decompress(lzf.compress(data), len(data)) == data
    packed = lzf.compress(b"hello hello hello hello")
    with pytest.raises(ValueError):
        lzf.decompress(packed, 5)
    with pytest.raises(ValueError):
        lzf.decompress(b"\xe0\xff\xff", 100)  # reference before the start


# --- fuzzing ----------------------------------------------------------------------------------


def _only_input_error_or_points(path):
    try:
        pts = read_points(path)
    except InputError:
        return
    assert pts.dtype == np.float32 and pts.ndim == 2 and pts.shape[1] == 4 and len(pts) > 0
    assert np.isfinite(pts).all() and pts[:, 3].min() >= 0 and pts[:, 3].max() <= 1


_FUZZ = settings(max_examples=150, deadline=None,
                 suppress_health_check=[HealthCheck.function_scoped_fixture])


@_FUZZ
@given(payload=st.binary(max_size=2048),
       suffix=st.sampled_from([".bin", ".pcd", ".npy", ".pcd.bin"]))
def test_fuzz_random_bytes(tmp_path, payload, suffix):
    path = tmp_path / f"fuzz{suffix}"
    path.write_bytes(payload)
    _only_input_error_or_points(path)


def _valid_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("seeds")
    pts = _cloud(6, seed=3)
    out = {}
    for kind in ("ascii", "binary", "binary_compressed"):
        write_pcd(folder / f"{kind}.pcd", pts, data=kind)
        out[kind] = (folder / f"{kind}.pcd").read_bytes()
    write_points(folder / "a.npy", pts)
    out["npy"] = (folder / "a.npy").read_bytes()
    return out


@pytest.fixture(scope="module")
def seeds(tmp_path_factory):
    return _valid_files(tmp_path_factory)


@_FUZZ
@given(kind=st.sampled_from(["ascii", "binary", "binary_compressed", "npy"]),
       cut=st.integers(min_value=0, max_value=4000),
       flips=st.lists(st.tuples(st.integers(0, 4000), st.integers(0, 255)), max_size=6))
def test_fuzz_mutated_valid_files(tmp_path, seeds, kind, cut, flips):
    data = bytearray(seeds[kind])
    for pos, value in flips:
        data[pos % len(data)] = value
    data = data[: max(0, len(data) - cut % (len(data) + 1))] if cut % 3 == 0 else data
    path = tmp_path / ("m.npy" if kind == "npy" else "m.pcd")
    path.write_bytes(bytes(data))
    _only_input_error_or_points(path)
