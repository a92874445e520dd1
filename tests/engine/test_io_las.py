"""LAS / LAZ point files: round trips, scaled coordinates, the intensity rule, limits read from the
header before the points, every defect an InputError naming the file (fuzzed), and LAZ frames in a
sane-scene JSON and in a folder of point files."""

from __future__ import annotations

import json
import struct

import laspy
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sane.errors import InputError
from sane.io import las
from sane.io.layouts import detect_layout, load_dataset
from sane.io.limits import ReadLimits
from sane.io.pointcloud import SUFFIXES, read_points, write_points


def _cloud(n=500, seed=0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    xyz = rng.uniform([-80, -80, -3], [80, 80, 4], (n, 3))
    return np.column_stack([xyz, rng.uniform(0, 1, n)]).astype(np.float32)


def _laspy_file(path, xyz, intensity, version="1.2", point_format=0, scales=(0.01,) * 3,
                offsets=(0.0,) * 3) -> None:
    """A LAS/LAZ file written by laspy itself, as another tool would (compressed by its suffix)."""
    header = laspy.LasHeader(point_format=point_format, version=version)
    header.scales, header.offsets = np.array(scales, float), np.array(offsets, float)
    data = laspy.LasData(header)
    data.x, data.y, data.z = np.asarray(xyz, float).T
    data.intensity = np.asarray(intensity, np.uint16)
    data.write(str(path))


def _patch(raw: bytes, offset: int, fmt: str, value) -> bytes:
    out = bytearray(raw)
    struct.pack_into(fmt, out, offset, value)
    return bytes(out)


# --- round trips and what is read -----------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".las", ".laz"])
def test_round_trip_within_the_las_scale(tmp_path, suffix):
    pts = _cloud()
    path = tmp_path / f"frame{suffix}"
    write_points(path, pts)
    back = read_points(path)
    assert back.dtype == np.float32 and back.shape == pts.shape
    # 1 mm integer steps: half a step, plus float32 rounding at 80 m
    np.testing.assert_allclose(back[:, :3], pts[:, :3], rtol=0, atol=las.WRITE_SCALE / 2 + 1e-5)
    np.testing.assert_allclose(back[:, 3], pts[:, 3], rtol=0, atol=0.5 / 255 + 1e-6)
    header = laspy.open(str(path)).header
    assert header.are_points_compressed == (suffix == ".laz") and str(header.version) == "1.2"
    assert np.allclose(header.scales, las.WRITE_SCALE)
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]  # atomic: no temporary left


def test_suffixes_are_listed_and_either_reads_either_kind(tmp_path):
    assert ".las" in SUFFIXES and ".laz" in SUFFIXES
    pts = _cloud(50)
    write_points(tmp_path / "a.laz", pts)
    (tmp_path / "b.las").write_bytes((tmp_path / "a.laz").read_bytes())  # LAZ bytes, .las name
    (tmp_path / "c.data").write_bytes((tmp_path / "a.laz").read_bytes())
    np.testing.assert_array_equal(read_points(tmp_path / "b.las"), read_points(tmp_path / "a.laz"))
    np.testing.assert_array_equal(read_points(tmp_path / "c.data", fmt=".las"),
                                  read_points(tmp_path / "a.laz"))


@pytest.mark.parametrize("version, point_format, suffix",
                         [("1.2", 1, ".las"), ("1.3", 3, ".laz"), ("1.4", 6, ".laz"), ("1.4", 7, ".las")])
def test_scale_and_offset_are_honoured(tmp_path, version, point_format, suffix):
    ints = np.array([[0, 0, 0], [12345, -6789, 250], [-100000, 99999, -1]])
    scales, offsets = (0.01, 0.005, 0.002), (1000.0, -500.0, 20.0)
    path = tmp_path / f"scaled{suffix}"
    _laspy_file(path, ints * scales + np.array(offsets), [10, 20, 30], version, point_format,
                scales, offsets)
    pts = read_points(path)
    np.testing.assert_allclose(pts[:, :3], (ints * scales + np.array(offsets)).astype(np.float32),
                               rtol=1e-7)


@pytest.mark.parametrize("raw, scale", [
    ([0, 100, 254], 255.0),     # the aiMotive sample: 8-bit values in the 16-bit field
    ([0, 7, 255], 255.0),       # the boundary: 255 is still 8-bit
    ([0, 7, 256], 65535.0),     # one above: the LAS spec's 16-bit range
    ([0, 30000, 65535], 65535.0),
    ([0, 0, 0], 255.0),
])
def test_intensity_rule(tmp_path, raw, scale):
    path = tmp_path / "i.laz"
    _laspy_file(path, np.arange(9.0).reshape(3, 3), raw)
    np.testing.assert_allclose(read_points(path)[:, 3], np.array(raw) / scale, rtol=1e-6)


def test_scanner_style_file_reads_like_its_bin(tmp_path):
    """A frame as a sensor tool writes it (LAS 1.4, format 6, 1 cm steps, 8-bit intensity, LAZ)."""
    pts = _cloud(2000, seed=4)
    rounded = np.round(pts[:, :3].astype(np.float64), 2)
    _laspy_file(tmp_path / "rev.laz", rounded, np.round(pts[:, 3] * 254), "1.4", 6)
    back = read_points(tmp_path / "rev.laz")
    np.testing.assert_allclose(back[:, :3], rounded.astype(np.float32), atol=1e-5)
    np.testing.assert_allclose(back[:, 3], np.round(pts[:, 3] * 254) / 255, atol=1e-6)


# --- limits, before the points are read -------------------------------------------------------


def _forbid_point_reads(monkeypatch):
    def fail(self, n):
        raise AssertionError("the points were read before the limits were checked")
    monkeypatch.setattr(laspy.LasReader, "read_points", fail)


@pytest.fixture
def points_never_read(monkeypatch):
    _forbid_point_reads(monkeypatch)


@pytest.mark.parametrize("suffix", [".las", ".laz"])
def test_point_limit_from_the_header(tmp_path, suffix, monkeypatch):
    path = tmp_path / f"a{suffix}"
    write_points(path, _cloud(100))
    assert read_points(path, limits=ReadLimits(max_points=100)).shape == (100, 4)
    _forbid_point_reads(monkeypatch)
    with pytest.raises(InputError, match="has 100 points, more than the limit of 99 ") as err:
        read_points(path, limits=ReadLimits(max_points=99))
    assert path.name in str(err.value)
    size = path.stat().st_size
    with pytest.raises(InputError, match=f"point file has {size:,} bytes, more than the limit"):
        read_points(path, limits=ReadLimits(max_file_bytes=size - 1))
    if suffix == ".laz":  # 100 points of 20 bytes once decompressed: what the limit holds too
        with pytest.raises(InputError, match="LAZ point data .uncompressed. has 2,000 bytes"):
            read_points(path, limits=ReadLimits(max_file_bytes=1999))
        assert size < 1999


@pytest.mark.parametrize("version, count_at, fmt", [("1.2", 107, "<I"), ("1.4", 247, "<Q")])
def test_huge_announced_count_is_refused_from_the_header(tmp_path, version, count_at, fmt,
                                                         points_never_read):
    _laspy_file(tmp_path / "a.las", np.zeros((3, 3)), [1, 2, 3], version, 6 if version == "1.4" else 0)
    raw = _patch((tmp_path / "a.las").read_bytes(), count_at, fmt, 3_000_000)
    (tmp_path / "huge.las").write_bytes(raw)  # a few hundred bytes that claim 3 million points
    with pytest.raises(InputError, match="has 3,000,000 points, more than the limit of 2,000,000"):
        read_points(tmp_path / "huge.las")


# --- bad files ------------------------------------------------------------------------------------


def _valid(tmp_path, suffix=".las") -> bytes:
    write_points(tmp_path / f"valid{suffix}", _cloud(300))
    return (tmp_path / f"valid{suffix}").read_bytes()


_DEFECTS = {
    "not LAS": (lambda r, z: b"ply\nformat ascii 1.0\n" + r[20:], "no LASF signature"),
    "empty": (lambda r, z: b"", "point file is empty"),
    "header cut": (lambda r, z: r[:100], "LAS header truncated"),
    "points cut": (lambda r, z: r[: len(r) - 700], "LAS data truncated"),
    "laz cut": (lambda r, z: z[: len(z) * 2 // 3], "LAZ chunk table offset|truncated"),
    "laz body corrupt": (lambda r, z: z[:400] + bytes(len(z) - 400), "corrupt"),
    "version 1.9": (lambda r, z: _patch(r, 25, "B", 9), r"unsupported LAS version 1\.9"),
    "version 2.2": (lambda r, z: _patch(r, 24, "B", 2), r"unsupported LAS version 2\.2"),
    "header size": (lambda r, z: _patch(r, 94, "<H", 50), "header sizes are inconsistent"),
    "point offset": (lambda r, z: _patch(r, 96, "<I", 10**9), "header sizes are inconsistent"),
    "VLR count": (lambda r, z: _patch(r, 100, "<I", 10**9), "VLRs, more than fit"),
    "point size": (lambda r, z: _patch(r, 105, "<H", 7), "not a readable LAS/LAZ file"),
    "point format": (lambda r, z: _patch(r, 104, "B", 99), "not a readable LAS/LAZ file"),
    "no points": (lambda r, z: _patch(r, 107, "<I", 0), "holds no points"),
    "NaN scale": (lambda r, z: _patch(r, 131, "<d", float("nan")), "scale .* must be finite"),
    "inf offset": (lambda r, z: _patch(r, 163, "<d", float("inf")), "must be finite"),
    "zero scale": (lambda r, z: _patch(r, 147, "<d", 0.0), "scales non-zero"),
    "beyond float32": (lambda r, z: _patch(r, 131, "<d", 1e36), "beyond float32"),
}


@pytest.mark.parametrize("defect", list(_DEFECTS))
def test_each_defect_is_an_input_error_naming_the_file(tmp_path, defect):
    make, needle = _DEFECTS[defect]
    path = tmp_path / "bad.las"
    path.write_bytes(make(_valid(tmp_path), _valid(tmp_path, ".laz")))
    with pytest.raises(InputError, match=needle) as err:
        read_points(path)
    assert err.value.path == str(path)


def test_laz_without_its_backend(tmp_path, monkeypatch):
    write_points(tmp_path / "a.laz", _cloud(20))
    write_points(tmp_path / "a.las", _cloud(20))
    monkeypatch.setattr(las, "laz_backends", lambda: ())
    with pytest.raises(InputError, match=r"no LAZ backend is installed: pip install 'laspy\[lazrs\]'"):
        read_points(tmp_path / "a.laz")
    assert read_points(tmp_path / "a.las").shape == (20, 4)  # plain LAS needs no backend
    with pytest.raises(InputError, match="cannot write LAZ"):
        write_points(tmp_path / "b.laz", _cloud(20))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.las", "a.laz"]


def test_writing_refuses_what_las_cannot_hold(tmp_path):
    far = _cloud(10)
    far[0, 0] = 5e6  # 5,000 km from the rest: more than int32 steps of 1 mm
    with pytest.raises(InputError, match="points span more than LAS can hold"):
        write_points(tmp_path / "far.las", far)
    with pytest.raises(InputError, match="NaN"):
        write_points(tmp_path / "nan.laz", np.full((3, 4), np.nan))
    assert list(tmp_path.iterdir()) == []


# --- fuzzing: cut or flipped bytes give an InputError or a valid array, nothing else --------------


@pytest.fixture(scope="module")
def seeds(tmp_path_factory):
    folder = tmp_path_factory.mktemp("las-seeds")
    out = {}
    for suffix in (".las", ".laz"):
        write_points(folder / f"a{suffix}", _cloud(200, seed=7))
        out[f"1.2{suffix}"] = (folder / f"a{suffix}").read_bytes()
        _laspy_file(folder / f"b{suffix}", _cloud(200, seed=8)[:, :3], np.arange(200), "1.4", 6)
        out[f"1.4{suffix}"] = (folder / f"b{suffix}").read_bytes()
    return out


def _input_error_or_points(path):
    try:
        pts = read_points(path)
    except InputError as exc:
        assert exc.path == str(path)
        return
    assert pts.dtype == np.float32 and pts.ndim == 2 and pts.shape[1] == 4 and len(pts) > 0
    assert np.isfinite(pts).all() and pts[:, 3].min() >= 0 and pts[:, 3].max() <= 1


_FUZZ = settings(max_examples=400, deadline=None,
                 suppress_health_check=[HealthCheck.function_scoped_fixture])


@_FUZZ
@given(kind=st.sampled_from(["1.2.las", "1.2.laz", "1.4.las", "1.4.laz"]),
       cut=st.integers(min_value=0, max_value=1 << 16),
       where=st.sampled_from(["anywhere", "header", "end", "points start"]),
       flips=st.lists(st.tuples(st.integers(0, 1 << 16), st.integers(0, 255)), max_size=6))
def test_fuzz_cut_and_flipped_files(tmp_path, seeds, kind, cut, where, flips):
    data = bytearray(seeds[kind])
    start = int.from_bytes(data[96:100], "little")
    for pos, value in flips:  # aimed where a wrong value makes a reader allocate or loop
        span = {"anywhere": (0, len(data)), "header": (0, start), "end": (len(data) - 64, 64),
                "points start": (start, 16)}[where]
        data[span[0] + pos % span[1]] = value
    if cut % 3 == 0:
        data = data[: len(data) - cut % (len(data) + 1)]
    path = tmp_path / f"m{kind[-4:]}"
    path.write_bytes(bytes(data))
    _input_error_or_points(path)


@_FUZZ
@given(payload=st.binary(max_size=1024), prefix=st.booleans())
def test_fuzz_random_bytes(tmp_path, payload, prefix):
    path = tmp_path / "r.laz"
    path.write_bytes((b"LASF" if prefix else b"") + payload)
    _input_error_or_points(path)


# --- LAZ frames in a sane-scene JSON and in a folder of point files -----------------------------


def laz_scene(folder, n_frames=3) -> list[np.ndarray]:
    """A sane-scene JSON in ``folder`` whose frames are .laz files (one box each); the points."""
    (folder / "points").mkdir(parents=True)
    frames, clouds = [], []
    for k in range(n_frames):
        pts = _cloud(400, seed=10 + k)
        write_points(folder / "points" / f"{k:06d}.laz", pts)
        clouds.append(pts)
        frames.append({"frame_id": f"{k:06d}", "points": f"points/{k:06d}.laz",
                       "boxes": [{"box": [10.0 + k, 2.0, -0.8, 4.2, 1.8, 1.5, 0.1], "class": "Car",
                                  "track_id": 7}]})
    doc = {"format": "sane-scene", "version": 1, "scene_id": "laz_drive", "frames": frames}
    (folder / "scene.json").write_text(json.dumps(doc))
    return clouds


def test_sane_scene_with_laz_frames(tmp_path):
    clouds = laz_scene(tmp_path / "drive")
    (scene,) = load_dataset(tmp_path / "drive", limits=ReadLimits(json_inside_folder=True))
    assert scene.layout == "json" and [f.frame_id for f in scene.frames] == ["000000", "000001", "000002"]
    for frame, pts in zip(scene.frames, clouds):
        np.testing.assert_allclose(frame.points, pts, atol=0.5 / 255 + 1e-5)
        assert frame.labels.classes == ["Car"] and frame.labels.track_ids.tolist() == [7]
    doc = json.loads((tmp_path / "drive" / "scene.json").read_text())
    doc["frames"][0]["points_format"] = ".laz"  # named explicitly: the same
    (tmp_path / "drive" / "scene.json").write_text(json.dumps(doc))
    np.testing.assert_array_equal(load_dataset(tmp_path / "drive")[0].frames[0].points,
                                  scene.frames[0].points)


def test_sane_scene_with_a_broken_laz_frame_names_it(tmp_path):
    laz_scene(tmp_path / "drive")
    bad = tmp_path / "drive" / "points" / "000001.laz"
    bad.write_bytes(bad.read_bytes()[:500])
    (scene,) = load_dataset(tmp_path / "drive")
    with pytest.raises(InputError) as err:
        scene.frames[1].load_points()
    assert err.value.path == str(bad)


def test_folder_of_point_files_is_one_scene(tmp_path):
    folder = tmp_path / "revolutions"
    folder.mkdir()
    clouds = {name: _cloud(100, seed=k) for k, name in enumerate(["r2.laz", "r0.las", "r1.pcd"])}
    for name, pts in clouds.items():
        write_points(folder / name, pts)
    (folder / "notes.txt").write_text("not a frame")
    assert detect_layout(folder) == ("points", folder)
    (scene,) = load_dataset(folder)
    assert scene.layout == "points" and scene.scene_id == "revolutions" and not scene.has_poses
    assert [f.frame_id for f in scene.frames] == ["r0", "r1", "r2"]
    assert [f.index for f in scene.frames] == [0, 1, 2] and all(len(f.labels) == 0 for f in scene.frames)
    np.testing.assert_allclose(scene.frames[2].points, clouds["r2.laz"], atol=0.5 / 255 + 1e-5)
    write_points(folder / "r0.laz", clouds["r0.las"])
    with pytest.raises(InputError, match="two point files for frame 'r0'"):
        load_dataset(folder)
    with pytest.raises(InputError, match="not a data folder"):
        detect_layout(folder / "r2.laz")  # one file alone is no scene
