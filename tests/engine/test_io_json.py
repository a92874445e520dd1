"""The sane-scene JSON format (write -> read) and the nuScenes boxes.json reader."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sane.errors import InputError
from sane.io.json_scene import nuscenes_class, read_json, read_json_scene, write_json_scene
from sane.io.layouts import detect_layout, load_dataset
from sane.io.pointcloud import write_points
from sane.scene import Frame, Labels, Scene


def _scene(tmp_path) -> Scene:
    rng = np.random.default_rng(0)
    frames = []
    for k in range(2):
        pts = np.column_stack([rng.normal(0, 10, (100, 3)), rng.uniform(0, 1, 100)])
        pts = pts.astype(np.float32)
        boxes = np.array([[5.0 + k, 1.0, -0.8, 4.0, 1.8, 1.5, 0.2],
                          [12.0, -4.0, -0.9, 0.7, 0.6, 1.7, -3.0]])
        labels = Labels(boxes, ["Car", "Pedestrian"], np.array([3, 7]),
                        {"alpha": np.array([0.1, np.nan]), "occluded": np.array([0, 2])},
                        np.array([[1.0, 2.0, 3.0, 4.0]]))
        pose = np.eye(4)
        pose[0, 3] = 0.3 * k
        frames.append(Frame("drive", k, f"{k:06d}", lambda p=pts: p, labels=labels, pose=pose,
                            timestamp=0.1 * k))
    return Scene("drive", "synthetic", frames)


def test_json_scene_round_trip(tmp_path):
    scene = _scene(tmp_path)
    path = tmp_path / "out" / "scene.json"
    path.parent.mkdir()
    write_json_scene(path, scene, points_dir=tmp_path / "out" / "points")
    doc = json.loads(path.read_text())
    assert doc["format"] == "sane-scene" and doc["version"] == 1
    assert doc["frames"][0]["points"] == "points/000000.bin"
    assert detect_layout(path.parent) == ("json", path.parent)
    for back in (read_json(path), load_dataset(path.parent)[0], load_dataset(path)[0]):
        assert back.layout == "json" and back.scene_id == "drive" and len(back.frames) == 2
        for a, b in zip(scene.frames, back.frames):
            np.testing.assert_array_equal(b.points, a.points)
            np.testing.assert_allclose(b.labels.boxes, a.labels.boxes)
            assert b.labels.classes == a.labels.classes
            np.testing.assert_array_equal(b.labels.track_ids, a.labels.track_ids)
            np.testing.assert_allclose(b.labels.attrs["alpha"], a.labels.attrs["alpha"])  # NaN kept
            np.testing.assert_array_equal(b.labels.attrs["occluded"], [0, 2])
            np.testing.assert_allclose(b.labels.dontcare, a.labels.dontcare)
            np.testing.assert_allclose(b.pose, a.pose)
            assert b.timestamp == pytest.approx(a.timestamp) and b.frame_id == a.frame_id


def test_json_scene_references_sources(tmp_path, kitti_object_dir):
    scene = load_dataset(kitti_object_dir)[0]
    scene.frames = scene.frames[:2]
    write_json_scene(tmp_path / "s.json", scene)  # no points_dir: point at the KITTI files
    back = read_json_scene(tmp_path / "s.json")
    for a, b in zip(scene.frames, back.frames):
        np.testing.assert_array_equal(a.points, b.points)
        np.testing.assert_allclose(a.labels.boxes, b.labels.boxes)
        np.testing.assert_allclose(a.calib.rect_from_velo, b.calib.rect_from_velo)
        np.testing.assert_allclose(a.labels.attrs["bbox2d"], b.labels.attrs["bbox2d"])


def test_json_points_format(tmp_path):
    pts = np.ones((5, 4), dtype=np.float32) * 0.5
    write_points(tmp_path / "cloud.pcd", pts)
    (tmp_path / "cloud.data").write_bytes((tmp_path / "cloud.pcd").read_bytes())
    doc = {"format": "sane-scene", "version": 1, "scene_id": "s",
           "frames": [{"frame_id": "a", "points": "cloud.data", "points_format": ".pcd"}]}
    (tmp_path / "s.json").write_text(json.dumps(doc))
    frame = read_json(tmp_path / "s.json").frames[0]
    np.testing.assert_array_equal(frame.points, pts)
    assert frame.pose is None and len(frame.labels) == 0


def _doc():
    return {"format": "sane-scene", "version": 1, "scene_id": "s",
            "frames": [{"frame_id": "a", "points": "a.bin", "pose": None, "timestamp": 0.0,
                        "boxes": [{"box": [1, 2, 3, 4, 5, 6, 0], "class": "Car", "track_id": 1}]}]}


def _broken_docs():
    d = _doc(); del d["scene_id"]; yield d, "scene_id"  # noqa: E702
    d = _doc(); del d["frames"]; yield d, "frames"  # noqa: E702
    d = _doc(); d["frames"] = []; yield d, "non-empty"  # noqa: E702
    d = _doc(); d["version"] = 2; yield d, "version"  # noqa: E702
    d = _doc(); del d["frames"][0]["points"]; yield d, "points"  # noqa: E702
    d = _doc(); del d["frames"][0]["frame_id"]; yield d, "frame_id"  # noqa: E702
    d = _doc(); d["frames"][0]["boxes"][0]["box"] = [1, 2, 3]; yield d, "7 numbers"  # noqa: E702
    d = _doc(); d["frames"][0]["boxes"][0]["box"][2] = "up"; yield d, "numbers"  # noqa: E702
    d = _doc(); d["frames"][0]["boxes"][0]["box"][3] = -1; yield d, "negative"  # noqa: E702
    d = _doc(); del d["frames"][0]["boxes"][0]["class"]; yield d, "class"  # noqa: E702
    d = _doc(); d["frames"][0]["boxes"][0]["track_id"] = "x"; yield d, "track_id"  # noqa: E702
    d = _doc(); d["frames"][0]["pose"] = [[1, 0], [0, 1]]; yield d, "4x4"  # noqa: E702
    d = _doc(); d["frames"][0]["timestamp"] = "noon"; yield d, "timestamp"  # noqa: E702
    d = _doc(); d["frames"][0]["points_format"] = ".ply"; yield d, "points_format"  # noqa: E702
    d = _doc(); d["frames"][0]["boxes"] = {"box": 1}; yield d, "list"  # noqa: E702
    d = _doc(); d["frames"][0] = 7; yield d, "object"  # noqa: E702


def test_broken_json_scenes(tmp_path):
    n = 0
    for k, (doc, needle) in enumerate(_broken_docs()):
        path = tmp_path / f"broken{k}.json"
        path.write_text(json.dumps(doc))
        with pytest.raises(InputError, match=needle) as err:
            read_json_scene(path)
        assert path.name in str(err.value)
        n += 1
    assert n == 16
    for name, text in (("bad.json", "{not json"), ("list.json", "[1, 2]"),
                       ("bin.json", "\udcff")):
        path = tmp_path / name
        path.write_bytes(text.encode("utf-8", "surrogateescape"))
        with pytest.raises(InputError) as err:
            read_json(path)
        assert name in str(err.value)


def test_nuscenes_boxes(nuscenes_dir):
    scene = read_json(nuscenes_dir / "boxes.json")
    frame = scene.frames[0]
    lab = frame.labels
    raw = json.loads((nuscenes_dir / "boxes.json").read_text())
    assert len(lab) == 69
    np.testing.assert_allclose(lab.boxes[:, :6], [o["bbox_3d"][:6] for o in raw["objects"]])
    assert list(lab.attrs["category"]) == [o["category"] for o in raw["objects"]]
    assert lab.attrs["num_lidar_pts"].tolist() == [o["num_lidar_pts"] for o in raw["objects"]]
    assert frame.points.shape == (34688, 4) and frame.timestamp == pytest.approx(raw["timestamp"])
    assert frame.frame_id == raw["sample_token"]


def test_nuscenes_class_map():
    assert [nuscenes_class(c) for c in ("car", "truck", "bus", "trailer", "construction_vehicle",
                                        "pedestrian", "bicycle", "motorcycle", "traffic_cone",
                                        "barrier", "human.pedestrian.adult", "weird")] == [
        "Car", "Truck", "Truck", "Truck", "Truck", "Pedestrian", "Cyclist", "Cyclist", "Misc",
        "Misc", "Pedestrian", "Misc"]


def test_broken_nuscenes(tmp_path):
    base = {"lidar_file": "x.pcd.bin",
            "objects": [{"category": "car", "bbox_3d": [1, 2, 3, 4, 5, 6, 0], "num_lidar_pts": 3}]}
    for k, mutate in enumerate([
        lambda d: d["objects"][0].update(bbox_3d=[1, 2]),
        lambda d: d["objects"][0].pop("category"),
        lambda d: d["objects"][0].update(num_lidar_pts="many"),
        lambda d: d.update(objects="none"),
        lambda d: d.update(lidar_file=3),
    ]):
        doc = json.loads(json.dumps(base))
        mutate(doc)
        path = tmp_path / f"nus{k}.json"
        path.write_text(json.dumps(doc))
        with pytest.raises(InputError) as err:
            read_json(path)
        assert path.name in str(err.value)


_ODD = [None, True, 1e308, -1, "x", [], {}, [1, 2], [[1]], 0.5, "nan", 10**30]


def _full_doc():
    d = _doc()
    fr = d["frames"][0]
    fr.update(index=3, dontcare=[[1, 2, 3, 4]], pose=np.eye(4).tolist(),
              calib={"rect_from_velo": np.eye(4).tolist(), "P2": np.zeros((3, 4)).tolist(),
                     "image_size": [10, 10]})
    fr["boxes"][0]["attrs"] = {"a": 1}
    return d


@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzz_json_scene(tmp_path, data):
    """Replace or drop values anywhere in a valid document: InputError or a Scene, nothing else."""
    doc = _full_doc()
    for _ in range(data.draw(st.integers(1, 3))):
        node = doc
        while True:
            keys = list(node) if isinstance(node, dict) else list(range(len(node)))
            if not keys:
                break
            key = data.draw(st.sampled_from(keys))
            child = node[key]
            if isinstance(child, (dict, list)) and child and data.draw(st.booleans()):
                node = child
                continue
            if isinstance(node, dict) and data.draw(st.booleans()):
                del node[key]
            else:
                node[key] = copy.deepcopy(data.draw(st.sampled_from(_ODD)))
            break
    path = tmp_path / "fuzz.json"
    path.write_text(json.dumps(doc))
    try:
        scene = read_json(path)
    except InputError:
        return
    assert scene.frames and np.isfinite(scene.frames[0].labels.boxes).all()
