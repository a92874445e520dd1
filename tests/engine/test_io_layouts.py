"""Layout detection and loading on the real folders, and a KITTI raw drive built in tmp_path."""

from __future__ import annotations

import re
import shutil
from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sane.boxes import points_in_boxes
from sane.errors import InputError
from sane.io.kitti import read_key_values, read_kitti_calib, read_kitti_raw_calib, velo_from_imu
from sane.io.layouts import detect_layout, load_dataset
from sane.io.tracklets import read_tracklets


def _class_counts(scenes) -> Counter:
    return Counter(c for s in scenes for f in s.frames for c in f.labels.classes)


# --- real folders -----------------------------------------------------------------------------


def test_kitti_object_folder(kitti_object_dir):
    for path in (kitti_object_dir, kitti_object_dir / "training"):
        assert detect_layout(path) == ("kitti-object", kitti_object_dir / "training")
        scenes = load_dataset(path)
        assert len(scenes) == 1 and scenes[0].layout == "kitti-object"
        frames = scenes[0].frames
        assert [f.frame_id for f in frames] == [f"{k:06d}" for k in range(10)]
        assert [f.index for f in frames] == list(range(10))
        assert all(f.pose is None and f.calib is not None for f in frames)
    assert _class_counts(scenes) == Counter(Car=21, Pedestrian=2, Cyclist=2, Truck=1, Misc=1)
    assert sum(len(f.labels.dontcare) for f in frames) == 25


def test_points_load_lazily(kitti_object_dir):
    frame = load_dataset(kitti_object_dir)[0].frames[0]
    assert frame._points is None
    assert frame.points.shape[1] == 4 and frame._points is not None
    frame.drop_points()
    assert frame._points is None


def test_kitti_tracking_folder(kitti_tracking_dir):
    for path in (kitti_tracking_dir, kitti_tracking_dir / "training"):
        assert detect_layout(path)[0] == "kitti-tracking"
    scenes = load_dataset(kitti_tracking_dir)
    assert [s.scene_id for s in scenes] == ["0000", "0006"]
    assert [len(s.frames) for s in scenes] == [12, 5]
    for s in scenes:
        assert s.layout == "kitti-tracking" and s.has_poses
        assert [f.index for f in s.frames] == list(range(len(s.frames)))
        expected = [0.1 * k for k in range(len(s.frames))]
        assert [f.timestamp for f in s.frames] == pytest.approx(expected)
    assert _class_counts(scenes[:1]) == Counter(Van=19, Cyclist=12, Pedestrian=6)
    assert _class_counts(scenes[1:]) == Counter(Car=6)
    assert len({t for f in scenes[0].frames for t in f.labels.track_ids}) == 4
    assert len({t for f in scenes[1].frames for t in f.labels.track_ids}) == 2


def test_every_kitti_box_holds_points(kitti_object_dir, kitti_tracking_dir):
    checked = 0
    for scenes in (load_dataset(kitti_object_dir), load_dataset(kitti_tracking_dir)):
        for s in scenes:
            for f in s.frames:
                if len(f.labels):
                    counts = points_in_boxes(f.points[:, :3], f.labels.boxes).sum(axis=0)
                    assert counts.min() >= 1, (s.scene_id, f.frame_id, counts)
                    checked += len(counts)
                f.drop_points()
    assert checked == 27 + 43


def test_nuscenes_folder(nuscenes_dir):
    assert detect_layout(nuscenes_dir) == ("json", nuscenes_dir)
    scenes = load_dataset(nuscenes_dir)
    assert len(scenes) == 1 and len(scenes[0].frames) == 1
    frame = scenes[0].frames[0]
    lab = frame.labels
    assert len(lab) == 69 and scenes[0].layout == "json"
    assert _class_counts(scenes) == Counter(Pedestrian=30, Misc=26, Car=8, Truck=4, Cyclist=1)
    counts = points_in_boxes(frame.points[:, :3], lab.boxes).sum(axis=0)
    has = lab.attrs["num_lidar_pts"] > 0
    assert has.sum() == 66 and np.all(counts[has] > 0)
    assert frame.pose is not None and frame.pose.shape == (4, 4)


def test_training_child_and_file_paths(tmp_path, kitti_object_dir, nuscenes_dir):
    assert detect_layout(nuscenes_dir / "boxes.json") == ("json", nuscenes_dir / "boxes.json")
    assert len(load_dataset(nuscenes_dir / "boxes.json")[0].frames) == 1
    with pytest.raises(InputError, match="not a data folder"):
        detect_layout(kitti_object_dir / "training" / "velodyne" / "000000.bin")


def test_unrecognised_folder(tmp_path):
    (tmp_path / "velodyne").mkdir()
    (tmp_path / "notes.json").write_text('{"hello": 1}')
    with pytest.raises(InputError, match="velodyne_points/data") as err:
        load_dataset(tmp_path)
    assert str(tmp_path) in str(err.value)
    with pytest.raises(InputError, match="not found"):
        load_dataset(tmp_path / "nope")


def test_object_folder_missing_label_or_calib(tmp_path, kitti_object_dir):
    src = kitti_object_dir / "training"
    root = tmp_path / "obj"
    for sub in ("velodyne", "label_2", "calib"):
        (root / sub).mkdir(parents=True)
    for stem in ("000000", "000001"):
        shutil.copy(src / "velodyne" / f"{stem}.bin", root / "velodyne")
        shutil.copy(src / "calib" / f"{stem}.txt", root / "calib")
    shutil.copy(src / "label_2" / "000000.txt", root / "label_2")
    with pytest.raises(InputError, match="missing label file") as err:
        load_dataset(root)
    assert "000001.txt" in str(err.value)
    shutil.rmtree(root / "label_2")
    scenes = load_dataset(root)  # unlabelled frames are fine (e.g. KITTI testing/)
    assert len(scenes[0].frames) == 2 and all(len(f.labels) == 0 for f in scenes[0].frames)


def test_tracking_folder_missing_oxts_records(tmp_path, kitti_tracking_dir):
    src = kitti_tracking_dir / "training"
    root = tmp_path / "trk"
    (root / "velodyne" / "0006").mkdir(parents=True)
    for sub in ("calib", "oxts"):
        (root / sub).mkdir()
        shutil.copy(src / sub / "0006.txt", root / sub)
    shutil.copy(src / "velodyne" / "0006" / "000000.bin", root / "velodyne" / "0006" / "000400.bin")
    with pytest.raises(InputError, match="oxts has 270 records"):
        load_dataset(root)


# --- KITTI raw --------------------------------------------------------------------------------

def _fmt(a):
    return " ".join(f"{v:.12e}" for v in np.asarray(a).reshape(-1))


def write_raw_calib(folder, tracking_calib_path):
    """KITTI raw drive calib files (same keys and layout as the real ones) from a tracking calib."""
    values = read_key_values(tracking_calib_path)
    rect = values["R_rect"].reshape(3, 3)
    velo = values["Tr_velo_cam"].reshape(3, 4)
    imu = values["Tr_imu_velo"].reshape(3, 4)
    (folder / "calib_velo_to_cam.txt").write_text(
        "calib_time: 15-Mar-2012 11:37:16\n"
        f"R: {_fmt(velo[:, :3])}\nT: {_fmt(velo[:, 3])}\n"
        "delta_f: 0.000000e+00 0.000000e+00\ndelta_c: 0.000000e+00 0.000000e+00\n")
    (folder / "calib_imu_to_velo.txt").write_text(
        f"calib_time: 25-May-2012 16:47:16\nR: {_fmt(imu[:, :3])}\nT: {_fmt(imu[:, 3])}\n")
    (folder / "calib_cam_to_cam.txt").write_text(
        "calib_time: 09-Jan-2012 13:57:47\ncorner_dist: 9.950000e-02\n"
        "S_00: 1.392000e+03 5.120000e+02\n"
        f"R_rect_00: {_fmt(rect)}\nP_rect_00: {_fmt(values['P0'])}\n"
        "S_rect_02: 1.242000e+03 3.750000e+02\n"
        f"R_rect_02: {_fmt(np.eye(3))}\nP_rect_02: {_fmt(values['P2'])}\n")


def test_raw_calib(tmp_path, kitti_tracking_dir):
    path = kitti_tracking_dir / "training" / "calib" / "0006.txt"
    calib = read_kitti_calib(path)
    write_raw_calib(tmp_path, path)
    raw = read_kitti_raw_calib(tmp_path / "calib_velo_to_cam.txt",
                               tmp_path / "calib_cam_to_cam.txt",
                               tmp_path / "calib_imu_to_velo.txt")
    np.testing.assert_allclose(raw.rect_from_velo, calib.rect_from_velo, atol=1e-12)
    np.testing.assert_allclose(raw.P2, calib.P2)
    np.testing.assert_allclose(velo_from_imu(raw), velo_from_imu(calib))
    assert raw.image_size == (1242, 375)
    (tmp_path / "calib_cam_to_cam.txt").write_text("calib_time: 09-Jan-2012 13:57:47\n")
    with pytest.raises(InputError, match="R_rect_00"):
        read_kitti_raw_calib(tmp_path / "calib_velo_to_cam.txt", tmp_path / "calib_cam_to_cam.txt")


_XML_HEAD = """<?xml version="1.0" encoding="UTF-8" standalone="yes" ?>
<!DOCTYPE boost_serialization>
<boost_serialization signature="serialization::archive" version="9">
<tracklets class_id="0" tracking_level="0" version="0">
\t<count>{count}</count>
\t<item_version>1</item_version>
"""

_POSE = """\t\t\t<item{attrs}>
\t\t\t\t<tx>{tx!r}</tx>
\t\t\t\t<ty>{ty!r}</ty>
\t\t\t\t<tz>{tz!r}</tz>
\t\t\t\t<rx>0.0</rx>
\t\t\t\t<ry>0.0</ry>
\t\t\t\t<rz>{rz!r}</rz>
\t\t\t\t<state>1</state>
\t\t\t\t<occlusion>0</occlusion>
\t\t\t\t<occlusion_kf>1</occlusion_kf>
\t\t\t\t<truncation>0</truncation>
\t\t\t\t<amt_occlusion>0.0</amt_occlusion>
\t\t\t\t<amt_occlusion_kf>-1</amt_occlusion_kf>
\t\t\t\t<amt_border_l>0.0</amt_border_l>
\t\t\t\t<amt_border_r>0.0</amt_border_r>
\t\t\t\t<amt_border_kf>-1</amt_border_kf>
\t\t\t</item>
"""


def tracklet_xml(tracks) -> str:
    """KITTI raw tracklet_labels.xml text for {track: (class, [(frame, box (7,))])}."""
    out = [_XML_HEAD.format(count=len(tracks))]
    for k, (cls, items) in enumerate(tracks.values()):
        h, w, l = (float(items[0][1][k]) for k in (5, 4, 3))
        attrs = ' class_id="1" tracking_level="0" version="1"' if k == 0 else ""
        out.append(f"\t<item{attrs}>\n\t\t<objectType>{cls}</objectType>\n"
                   f"\t\t<h>{h!r}</h>\n\t\t<w>{w!r}</w>\n\t\t<l>{l!r}</l>\n"
                   f"\t\t<first_frame>{items[0][0]}</first_frame>\n"
                   '\t\t<poses class_id="2" tracking_level="0" version="0">\n'
                   f"\t\t\t<count>{len(items)}</count>\n\t\t\t<item_version>2</item_version>\n")
        for j, (_, b) in enumerate(items):
            pattrs = ' class_id="3" tracking_level="0" version="2"' if k == 0 and j == 0 else ""
            out.append(_POSE.format(attrs=pattrs, tx=float(b[0]), ty=float(b[1]),
                                    tz=float(b[2] - b[5] / 2.0), rz=float(b[6])))
        out.append("\t\t</poses>\n\t\t<finished>1</finished>\n\t</item>\n")
    out.append("</tracklets>\n</boost_serialization>\n")
    return "".join(out)


@pytest.fixture()
def raw_drive(tmp_path, kitti_tracking_dir):
    """Tracking sequence 0000 (raw drive 2011_09_26_drive_0005) frames 0-2 as a raw drive."""
    trk = load_dataset(kitti_tracking_dir)[0]
    src = kitti_tracking_dir / "training"
    date = tmp_path / "2011_09_26"
    drive = date / "2011_09_26_drive_0005_sync"
    (drive / "velodyne_points" / "data").mkdir(parents=True)
    (drive / "oxts" / "data").mkdir(parents=True)
    write_raw_calib(date, src / "calib" / "0000.txt")
    oxts = (src / "oxts" / "0000.txt").read_text().splitlines()
    tracks = {}
    stamps = []
    for f in trk.frames[:3]:
        name = f"{f.index:010d}"
        shutil.copy(f.source, drive / "velodyne_points" / "data" / f"{name}.bin")
        (drive / "oxts" / "data" / f"{name}.txt").write_text(oxts[f.index] + "\n")
        stamps.append(f"2011-09-26 13:02:25.{64389445 + 103_000_000 * f.index:09d}")
        for cls, tid, box in zip(f.labels.classes, f.labels.track_ids, f.labels.boxes):
            tracks.setdefault(int(tid), (cls, []))[1].append((f.index, box))
    (drive / "velodyne_points" / "timestamps.txt").write_text("\n".join(stamps) + "\n")
    (drive / "tracklet_labels.xml").write_text(tracklet_xml(tracks))
    return date, drive, trk


def test_kitti_raw_drive(raw_drive):
    date, drive, trk = raw_drive
    for path in (drive, date):  # a drive folder, or the date folder holding drives
        assert detect_layout(path)[0] == "kitti-raw"
        scenes = load_dataset(path)
        assert [s.scene_id for s in scenes] == ["2011_09_26_drive_0005_sync"]
    scene = scenes[0]
    assert scene.layout == "kitti-raw" and len(scene.frames) == 3 and scene.has_poses
    for raw, ref in zip(scene.frames, trk.frames[:3]):
        assert raw.index == ref.index and raw.frame_id == f"{ref.index:010d}"
        np.testing.assert_array_equal(raw.points, ref.points)
        assert raw.labels.classes == ref.labels.classes
        np.testing.assert_array_equal(raw.labels.track_ids, np.arange(len(ref.labels)))
        np.testing.assert_allclose(raw.labels.boxes, ref.labels.boxes, atol=1e-9)
        np.testing.assert_allclose(raw.pose, ref.pose, atol=1e-9)
        np.testing.assert_allclose(raw.calib.rect_from_velo, ref.calib.rect_from_velo, atol=1e-9)
        counts = points_in_boxes(raw.points[:, :3], raw.labels.boxes).sum(axis=0)
        assert counts.min() >= 1
    assert [f.timestamp for f in scene.frames] == pytest.approx([0.0, 0.103, 0.206])


def test_tracklet_centre_is_bottom_plus_half_height(tmp_path):
    box = np.array([5.0, 1.0, -0.5, 4.0, 1.8, 1.6, 0.25])
    (tmp_path / "t.xml").write_text(tracklet_xml({0: ("Car", [(7, box)]),
                                                  1: ("Person (sitting)", [(7, box), (8, box)])}))
    labels = read_tracklets(tmp_path / "t.xml")
    assert sorted(labels) == [7, 8]
    np.testing.assert_allclose(labels[7].boxes[0], box)  # written tz = z - h/2, read z = tz + h/2
    assert labels[7].classes == ["Car", "Person_sitting"] and labels[8].track_ids.tolist() == [1]


@pytest.mark.parametrize("mutate, needle", [
    (lambda t: t[: len(t) // 2], "malformed"),
    (lambda t: t.replace("<h>", "<h>tall").replace("</h>", "</h>", 1), "not a number"),
    (lambda t: t.replace("<objectType>Car</objectType>", ""), "objectType"),
    (lambda t: t.replace("<tracklets", "<trackletz").replace("</tracklets>", "</trackletz>"),
     "no <tracklets>"),
    (lambda t: t.replace("<tx>", "<tx>nan").replace("</tx>", "</tx>"), "tx"),
    (lambda t: t.replace("<first_frame>7", "<first_frame>7.5"), "first_frame"),
    (lambda t: "\x00\xff garbage", "malformed"),
])
def test_broken_tracklets(tmp_path, mutate, needle):
    box = np.array([5.0, 1.0, -0.5, 4.0, 1.8, 1.6, 0.25])
    text = mutate(tracklet_xml({0: ("Car", [(7, box)])}))
    path = tmp_path / "tracklet_labels.xml"
    path.write_text(text)
    with pytest.raises(InputError, match=needle) as err:
        read_tracklets(path)
    assert "tracklet_labels.xml" in str(err.value)


def test_raw_drive_oxts_without_imu_calib(raw_drive):
    date, drive, _ = raw_drive
    (date / "calib_imu_to_velo.txt").unlink()
    with pytest.raises(InputError, match="calib_imu_to_velo"):
        load_dataset(drive)


_XML_BITS = st.sampled_from(["1e308", "-1e308", "nan", "", "x", "-1", "0", "<", "&amp;", "&bad;",
                             "]]>", "99999999999999999999", "2.5"])


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzz_tracklets(tmp_path, data):
    """Replace text nodes / cut pieces of a valid tracklet file: InputError or sane labels."""
    box = np.array([5.0, 1.0, -0.5, 4.0, 1.8, 1.6, 0.25])
    text = tracklet_xml({0: ("Car", [(7, box), (8, box)]), 1: ("Van", [(3, box)])})
    for _ in range(data.draw(st.integers(1, 3))):
        if data.draw(st.booleans()):
            starts = [m.end() for m in re.finditer(r">(?=[-0-9])", text)]
            j = data.draw(st.sampled_from(starts))
            text = text[:j] + data.draw(_XML_BITS) + text[text.index("<", j):]
        else:
            j = data.draw(st.integers(0, len(text) - 1))
            text = text[:j] + text[j + data.draw(st.integers(1, 40)):]
    path = tmp_path / "tracklet_labels.xml"
    path.write_text(text)
    try:
        out = read_tracklets(path)
    except InputError:
        return
    for lab in out.values():
        assert np.isfinite(lab.boxes).all() and (lab.boxes[:, 3:6] > 0).all()
