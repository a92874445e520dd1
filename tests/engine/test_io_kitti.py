"""KITTI calib / label / oxts readers and label writers, on the real samples and broken files."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sane.boxes import lidar_to_kitti_camera
from sane.errors import InputError
from sane.io.kitti import (
    read_kitti_calib,
    read_kitti_object_labels,
    read_kitti_tracking_labels,
    velo_from_imu,
    write_kitti_object_labels,
    write_kitti_tracking_labels,
)
from sane.io.oxts import (
    imu_to_lidar_poses,
    lat_to_scale,
    latlon_to_mercator,
    oxts_to_imu_poses,
    read_oxts,
)
from sane.scene import Labels


def _obj(kitti_object_dir):
    return kitti_object_dir / "training"


def _trk(kitti_tracking_dir):
    return kitti_tracking_dir / "training"


# --- calibration ------------------------------------------------------------------------------


def test_object_calib(kitti_object_dir):
    path = _obj(kitti_object_dir) / "calib" / "000000.txt"
    calib = read_kitti_calib(path)
    values = {ln.split(":")[0]: np.array(ln.split(":")[1].split(), float)
              for ln in path.read_text().splitlines() if ln.strip()}
    rect = np.eye(4)
    rect[:3, :3] = values["R0_rect"].reshape(3, 3)
    velo = np.eye(4)
    velo[:3, :] = values["Tr_velo_to_cam"].reshape(3, 4)
    np.testing.assert_allclose(calib.rect_from_velo, rect @ velo)
    np.testing.assert_allclose(calib.P2, values["P2"].reshape(3, 4))
    assert set(calib.extra) == {"P0", "P1", "P3", "Tr_imu_to_velo"}
    assert calib.extra["Tr_imu_to_velo"].shape == (4, 4)


def test_tracking_calib_no_colon(kitti_tracking_dir):
    calib = read_kitti_calib(_trk(kitti_tracking_dir) / "calib" / "0000.txt")
    assert calib.P2.shape == (3, 4) and calib.rect_from_velo.shape == (4, 4)
    assert "Tr_imu_velo" in calib.extra and "R_rect" not in calib.extra
    tr = velo_from_imu(calib)
    np.testing.assert_allclose(tr[:3, :3] @ tr[:3, :3].T, np.eye(3), atol=1e-5)
    # the LiDAR looks forward: its x axis maps to camera +z
    assert calib.rect_from_velo[2, 0] > 0.99


def test_calib_missing_key_and_bad_values(tmp_path, kitti_tracking_dir):
    text = (_trk(kitti_tracking_dir) / "calib" / "0000.txt").read_text().splitlines()
    for drop, needle in (("P2", "P2"), ("R_rect", "R0_rect / R_rect"),
                         ("Tr_velo_cam", "Tr_velo_to_cam / Tr_velo_cam")):
        path = tmp_path / f"no_{drop}.txt"
        kept = [ln for ln in text if ln.split()[0].rstrip(":") != drop]
        assert len(kept) == len(text) - 1
        path.write_text("\n".join(kept) + "\n")
        with pytest.raises(InputError, match=needle) as err:
            read_kitti_calib(path)
        assert path.name in str(err.value)
    short = tmp_path / "short.txt"
    short.write_text("P2: 1 2 3\nR0_rect: 1 0 0 0 1 0 0 0 1\nTr_velo_to_cam: " + "0 " * 12 + "\n")
    with pytest.raises(InputError, match="12 numbers"):
        read_kitti_calib(short)
    words = tmp_path / "words.txt"
    words.write_text("P2: a b c d e f g h i j k l\n")
    with pytest.raises(InputError, match="non-numeric"):
        read_kitti_calib(words)
    binary = tmp_path / "binary.txt"
    binary.write_bytes(b"\x00\xff\xfe" * 10)
    with pytest.raises(InputError, match="binary.txt"):
        read_kitti_calib(binary)
    no_imu = read_kitti_calib(_trk(kitti_tracking_dir) / "calib" / "0000.txt")
    no_imu.extra.clear()
    with pytest.raises(InputError, match="Tr_imu"):
        velo_from_imu(no_imu, "calib.txt")


# --- labels -----------------------------------------------------------------------------------


def test_object_labels_real(kitti_object_dir):
    root = _obj(kitti_object_dir)
    calib = read_kitti_calib(root / "calib" / "000000.txt")
    labels = read_kitti_object_labels(root / "label_2" / "000000.txt", calib)
    assert labels.classes == ["Pedestrian"] and labels.boxes.shape == (1, 7)
    assert labels.attrs["bbox2d"].shape == (1, 4) and labels.attrs["occluded"].dtype == np.int64
    # the label row: h w l = 1.89 0.48 1.20, bottom centre (1.84, 1.47, 8.41), ry 0.01
    np.testing.assert_allclose(labels.boxes[0, 3:6], [1.20, 0.48, 1.89])
    loc, hwl, ry = lidar_to_kitti_camera(labels.boxes, calib.rect_from_velo)
    np.testing.assert_allclose(loc[0], [1.84, 1.47, 8.41], atol=1e-9)
    assert abs(ry[0] - 0.01) < 1e-9
    assert labels.boxes[0, 0] > 8  # about 8 m ahead of the LiDAR
    # DontCare rows are image regions only
    many = read_kitti_object_labels(root / "label_2" / "000001.txt",
                                    read_kitti_calib(root / "calib" / "000001.txt"))
    assert "DontCare" not in many.classes and many.dontcare.shape[1] == 4


def test_object_labels_round_trip_real(tmp_path, kitti_object_dir):
    root = _obj(kitti_object_dir)
    for label in sorted((root / "label_2").glob("*.txt")):
        calib = read_kitti_calib(root / "calib" / label.name)
        labels = read_kitti_object_labels(label, calib)
        out = tmp_path / label.name
        write_kitti_object_labels(out, labels, calib)
        again = read_kitti_object_labels(out, calib)
        assert again.classes == labels.classes
        np.testing.assert_allclose(again.boxes, labels.boxes, atol=1e-6, rtol=0)
        np.testing.assert_allclose(again.dontcare, labels.dontcare, atol=1e-6)
        for key in ("truncated", "occluded", "alpha", "bbox2d"):
            np.testing.assert_allclose(again.attrs[key], labels.attrs[key], atol=1e-9)
        # the written file says the same numbers as the original
        orig = [list(map(float, ln.split()[1:])) for ln in label.read_text().splitlines()]
        back = [list(map(float, ln.split()[1:])) for ln in out.read_text().splitlines()]
        key = lambda r: tuple(np.round(r, 6))  # noqa: E731
        assert sorted(map(key, orig)) == sorted(map(key, back))


def test_tracking_labels_round_trip_real(tmp_path, kitti_tracking_dir):
    root = _trk(kitti_tracking_dir)
    for seq in ("0000", "0006"):
        calib = read_kitti_calib(root / "calib" / f"{seq}.txt")
        frames = read_kitti_tracking_labels(root / "label_02" / f"{seq}.txt", calib)
        out = tmp_path / f"{seq}.txt"
        write_kitti_tracking_labels(out, list(frames.items()), calib)
        again = read_kitti_tracking_labels(out, calib)
        assert again.keys() == frames.keys()
        for n, lab in frames.items():
            assert again[n].classes == lab.classes
            np.testing.assert_array_equal(again[n].track_ids, lab.track_ids)
            np.testing.assert_allclose(again[n].boxes, lab.boxes, atol=1e-6, rtol=0)
            np.testing.assert_allclose(again[n].dontcare, lab.dontcare, atol=1e-6)
        rows_in = (root / "label_02" / f"{seq}.txt").read_text().split("\n")
        assert len([r for r in rows_in if r.strip()]) == len(out.read_text().splitlines())


def test_tracking_labels_real_content(kitti_tracking_dir):
    root = _trk(kitti_tracking_dir)
    calib = read_kitti_calib(root / "calib" / "0000.txt")
    frames = read_kitti_tracking_labels(root / "label_02" / "0000.txt", calib)
    f0 = frames[0]
    assert f0.classes == ["Van", "Cyclist", "Pedestrian"]
    assert f0.track_ids.tolist() == [0, 1, 2] and len(f0.dontcare) == 2


def test_writer_without_attrs_and_with_score(tmp_path, kitti_object_dir):
    calib = read_kitti_calib(_obj(kitti_object_dir) / "calib" / "000002.txt")
    boxes = np.array([[10.0, 1.0, -0.8, 4.0, 1.7, 1.5, 0.3],
                      [20.0, -3.0, -0.9, 0.8, 0.6, 1.8, -2.0]])
    labels = Labels(boxes, ["Car", "Pedestrian"], np.array([-1, -1]),
                    {"score": np.array([0.9, 0.4])},
                    np.array([[1.0, 2.0, 30.0, 40.0]]))
    write_kitti_object_labels(tmp_path / "x.txt", labels, calib)
    rows = (tmp_path / "x.txt").read_text().splitlines()
    assert [len(r.split()) for r in rows] == [16, 16, 15]
    again = read_kitti_object_labels(tmp_path / "x.txt", calib)
    np.testing.assert_allclose(again.boxes, boxes, atol=1e-6)
    np.testing.assert_allclose(again.attrs["score"], [0.9, 0.4])
    bbox = again.attrs["bbox2d"]
    assert np.all(bbox[:, 2] > bbox[:, 0]) and np.all(bbox[:, 3] > bbox[:, 1])  # projected
    np.testing.assert_allclose(again.dontcare, [[1, 2, 30, 40]])


@pytest.mark.parametrize("text, needle", [
    ("Car 0 0 0 1 2 3 4 1.5 1.6 4 1 2 10\n", "line 1: expected 15 or 16"),
    ("Car 0 0 0 1 2 3 4 1.5 1.6 4 1 2 10 0.1 0.9 7\n", "expected 15 or 16"),
    ("Car 0 0 0 1 2 3 4 1.5 1.6 4 1 2 10 0.1\nCar 0 0 x 1 2 3 4 1.5 1.6 4 1 2 10 0.1\n", "line 2"),
    ("Car 0 0 0 1 2 3 4 1.5 nan 4 1 2 10 0.1\n", "NaN"),
    ("Car 0 0.5 0 1 2 3 4 1.5 1.6 4 1 2 10 0.1\n", "not an integer"),
    ("Car 0 0 0 1 2 3 4 -1 1.6 4 1 2 10 0.1\n", "positive"),
])
def test_broken_object_labels(tmp_path, kitti_object_dir, text, needle):
    calib = read_kitti_calib(_obj(kitti_object_dir) / "calib" / "000000.txt")
    path = tmp_path / "broken_label.txt"
    path.write_text(text)
    with pytest.raises(InputError, match=needle) as err:
        read_kitti_object_labels(path, calib)
    assert "broken_label.txt" in str(err.value)


@pytest.mark.parametrize("text, needle", [
    ("0 1 Car 0 0 0 1 2 3 4 1.5 1.6 4 1 2 10\n", "line 1: expected 17 or 18"),
    ("zero 1 Car 0 0 0 1 2 3 4 1.5 1.6 4 1 2 10 0.1\n", "line 1"),
    ("0 1 Car 0 0 0 1 2 3 4 1.5 1.6 4 1 2 10 0.1 0.2 0.3 0.4\n", "expected 17 or 18"),
    ("-2 1 Car 0 0 0 1 2 3 4 1.5 1.6 4 1 2 10 0.1\n", "frame must be"),
])
def test_broken_tracking_labels(tmp_path, kitti_tracking_dir, text, needle):
    calib = read_kitti_calib(_trk(kitti_tracking_dir) / "calib" / "0000.txt")
    path = tmp_path / "broken_track.txt"
    path.write_text(text)
    with pytest.raises(InputError, match=needle) as err:
        read_kitti_tracking_labels(path, calib)
    assert "broken_track.txt" in str(err.value)


def test_empty_label_file(tmp_path, kitti_object_dir):
    calib = read_kitti_calib(_obj(kitti_object_dir) / "calib" / "000000.txt")
    (tmp_path / "e.txt").write_text("\n")
    assert len(read_kitti_object_labels(tmp_path / "e.txt", calib)) == 0


# --- oxts -------------------------------------------------------------------------------------


def _devkit_pose(rows):
    """A literal transcription of the devkit's convertOxtsToPose.m, one frame at a time."""
    scale = np.cos(rows[0][0] * np.pi / 180.0)
    out, t0_inv = [], None
    for r in rows:
        er = 6378137.0
        tx = scale * r[1] * np.pi * er / 180.0
        ty = scale * er * np.log(np.tan((90.0 + r[0]) * np.pi / 360.0))
        rx, ry, rz = r[3], r[4], r[5]
        Rx = np.array([[1, 0, 0], [0, np.cos(rx), -np.sin(rx)], [0, np.sin(rx), np.cos(rx)]])
        Ry = np.array([[np.cos(ry), 0, np.sin(ry)], [0, 1, 0], [-np.sin(ry), 0, np.cos(ry)]])
        Rz = np.array([[np.cos(rz), -np.sin(rz), 0], [np.sin(rz), np.cos(rz), 0], [0, 0, 1]])
        T = np.eye(4)
        T[:3, :3] = Rz @ Ry @ Rx
        T[:3, 3] = [tx, ty, r[2]]
        if t0_inv is None:
            t0_inv = np.linalg.inv(T)
        out.append(t0_inv @ T)
    return np.array(out)


def test_oxts_poses_match_devkit(kitti_tracking_dir):
    root = _trk(kitti_tracking_dir)
    for seq in ("0000", "0006"):
        oxts = read_oxts(root / "oxts" / f"{seq}.txt")
        assert oxts.shape[1] == 30
        imu = oxts_to_imu_poses(oxts)
        np.testing.assert_allclose(imu, _devkit_pose(oxts[:12]).tolist() + imu[12:].tolist(),
                                   atol=1e-9)
        np.testing.assert_allclose(imu[0], np.eye(4), atol=1e-12)
        calib = read_kitti_calib(root / "calib" / f"{seq}.txt")
        lidar = imu_to_lidar_poses(imu, velo_from_imu(calib))
        # world = the first IMU pose: the first LiDAR pose is imu_from_velo (near identity)
        np.testing.assert_allclose(lidar[0], np.linalg.inv(velo_from_imu(calib)), atol=1e-12)
        assert np.linalg.norm(lidar[0][:3, 3]) < 1.5
        eye = np.tile(np.eye(3), (len(imu), 1, 1))
        R = imu[:, :3, :3]
        np.testing.assert_allclose(R @ np.transpose(R, (0, 2, 1)), eye, atol=1e-12)
        # the calib's Tr_imu_velo is printed with 7 digits: orthonormal to about 1e-8
        R = lidar[:, :3, :3]
        np.testing.assert_allclose(R @ np.transpose(R, (0, 2, 1)), eye, atol=1e-6)
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-6)
        steps = np.linalg.norm(np.diff(lidar[:, :3, 3], axis=0), axis=1)
        assert steps.max() < 3.0  # < 30 m/s at 10 Hz
        # where the car moves, it moves forward: +x of the previous LiDAR frame
        local = np.einsum("nji,nj->ni", lidar[:-1, :3, :3], np.diff(lidar[:, :3, 3], axis=0))
        moving = steps > 0.05
        assert np.all(local[moving, 0] > 0.9 * steps[moving])


def test_mercator_helpers():
    scale = lat_to_scale(49.0)
    mx, my = latlon_to_mercator(49.0, 8.4, scale)
    assert scale == pytest.approx(np.cos(np.radians(49.0)))
    assert mx == pytest.approx(scale * 8.4 * np.pi * 6378137.0 / 180.0)
    assert my > 0


@pytest.mark.parametrize("text, needle", [
    ("1 2 3\n", "line 1: expected 30 fields"),
    (" ".join(["1"] * 29 + ["x"]) + "\n", "line 1"),
    ("", "no records"),
    (" ".join(["95"] + ["0"] * 29) + "\n", "latitude"),
    (" ".join(["45", "1e308"] + ["0"] * 28) + "\n", "longitude"),
])
def test_broken_oxts(tmp_path, text, needle):
    path = tmp_path / "broken_oxts.txt"
    path.write_text(text)
    with pytest.raises(InputError, match=needle) as err:
        read_oxts(path)
    assert "broken_oxts.txt" in str(err.value)


# --- fuzzing the text readers -----------------------------------------------------------------

_TOKENS = st.sampled_from(["Car", "DontCare", "0", "1", "-1", "0.5", "-10", "1e308", "-1e308",
                           "nan", "inf", "x", "P2:", "R_rect", "Tr_velo_cam", "1.5", "3"])
_NUMBER = st.sampled_from(["0", "1", "-1", "2", "0.5", "-10", "1e308", "-1e308", "1e-320",
                           "3", "1.5"])
_ROW = st.one_of(
    st.tuples(st.just("Car"), st.lists(_NUMBER, min_size=14, max_size=15)),
    st.tuples(st.just("0 1 Car"), st.lists(_NUMBER, min_size=14, max_size=15)),
    st.tuples(st.sampled_from(["P2:", "R0_rect:", "Tr_velo_to_cam:"]),
              st.lists(_NUMBER, min_size=9, max_size=12)),
    st.tuples(st.just(""), st.lists(_NUMBER, min_size=30, max_size=30)),
).map(lambda t: " ".join([t[0]] + t[1]).strip())
_TEXT = st.one_of(
    st.lists(st.lists(_TOKENS, min_size=0, max_size=19).map(" ".join), max_size=4)
    .map("\n".join),
    st.lists(_ROW, min_size=1, max_size=3).map("\n".join),
    st.binary(max_size=300).map(lambda b: b.decode("latin-1")),
)


@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=_TEXT)
def test_fuzz_text_readers(tmp_path, kitti_object_dir, text):
    calib = read_kitti_calib(_obj(kitti_object_dir) / "calib" / "000000.txt")
    path = tmp_path / "fuzz.txt"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    for reader in (lambda p: read_kitti_object_labels(p, calib),
                   lambda p: read_kitti_tracking_labels(p, calib),
                   read_kitti_calib, lambda p: oxts_to_imu_poses(read_oxts(p))):
        try:
            out = reader(path)
        except InputError:
            continue
        for lab in (out.values() if isinstance(out, dict) else [out]):
            if isinstance(lab, Labels):
                assert np.isfinite(lab.boxes).all()
