"""The learned segmenters: targets, features, network shapes, training smoke test, model files."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sane.errors import ModelError
from sane.segmentation import BACKGROUND, CYCLIST, PEDESTRIAN, VEHICLE, get_segmenter
from sane.segmentation.dataset import Augment, encode, make_sample
from sane.segmentation.features import N_FEATURES, local_ground
from sane.segmentation.modelfile import FORMAT_VERSION, default_model_path, load_model, save_model
from sane.segmentation.network import RangeUNet
from sane.segmentation.targets import IGNORE, point_targets
from sane.segmentation.train import train


@pytest.fixture(scope="module")
def synthetic_frame():
    from sane.synthetic import SyntheticConfig, make_scene

    return make_scene(SyntheticConfig(seed=5, n_frames=1, horizontal_resolution=0.35)).frames[0]


def ground_plane(n=4000, seed=0):
    rng = np.random.default_rng(seed)
    p = np.zeros((n, 4), dtype=np.float32)
    p[:, 0] = rng.uniform(2, 30, n)
    p[:, 1] = rng.uniform(-10, 10, n)
    p[:, 2] = -1.73
    return p


# --- targets ---------------------------------------------------------------------------------


def test_targets_from_boxes():
    ground = ground_plane()
    obj = np.array([[10.0, 0.0, -0.5, 0, 0], [10.2, 0.3, -0.4, 0, 0], [20.0, 5.0, -1.0, 0, 0],
                    [15.4, -3.0, -1.0, 0, 0], [15.1, -3.0, -1.0, 0, 0]], dtype=np.float32)
    p = np.vstack([ground, obj[:, :4]])
    boxes = np.array([
        [10.0, 0.0, -0.98, 4.0, 2.0, 1.5, 0.0],  # car, down to the road
        [20.0, 5.0, -0.9, 1.0, 1.0, 1.7, 0.0],  # Misc
        [15.0, -3.0, -0.9, 1.0, 1.0, 1.7, 0.0],  # large pedestrian box ...
        [15.1, -3.0, -0.9, 0.4, 0.4, 1.7, 0.0],  # ... and a cyclist inside it: the smaller wins
    ])
    t = point_targets(p, boxes, ["Car", "Misc", "Pedestrian", "Cyclist"])
    n = ground.shape[0]
    assert t[n] == VEHICLE and t[n + 1] == VEHICLE
    assert t[n + 2] == IGNORE
    assert t[n + 3] == PEDESTRIAN and t[n + 4] == CYCLIST
    # road under the car is inside its box but on the ground: background
    under = (np.abs(ground[:, 0] - 10) < 2) & (np.abs(ground[:, 1]) < 1)
    assert under.any() and np.all(t[:n][under] == BACKGROUND)
    assert set(np.unique(t[:n])) <= {BACKGROUND, IGNORE}


def kitti_like_calib():
    from sane.synthetic import kitti_like_calibration

    return kitti_like_calibration()


def test_targets_only_in_the_camera_image_and_outside_dontcare():
    calib = kitti_like_calib()
    p = np.array([[10, 0, -0.5, 0], [-10, 0, -0.5, 0], [10, 8, -0.5, 0], [10, 0, 3.0, 0]], np.float32)
    t = point_targets(p, np.zeros((0, 7)), [], calib)
    assert t[0] == BACKGROUND and t[1] == IGNORE
    uv, _ = calib.project(p[:1, :3])
    dc = np.array([[uv[0, 0] - 5, uv[0, 1] - 5, uv[0, 0] + 5, uv[0, 1] + 5]])
    t2 = point_targets(p, np.zeros((0, 7)), [], calib, dontcare=dc)
    assert t2[0] == IGNORE


def test_local_ground_ignores_mirror_points():
    p = ground_plane(20000)
    mirror = np.array([[10.0, 0.0, -4.5, 0], [10.1, 0.0, -4.6, 0], [12.0, 2.0, -2.6, 0]], np.float32)
    g = local_ground(np.vstack([p, mirror]))
    assert np.allclose(g[: p.shape[0]], -1.73, atol=1e-4)


# --- features and network ------------------------------------------------------------------


def test_encode_covers_every_point(synthetic_frame):
    p = synthetic_frame.points
    enc = encode(p, cols=512)
    n = p.shape[0]
    assert enc.image.shape == (N_FEATURES, 64, 512)
    assert enc.pixel.shape == (n,) and enc.feats.shape == (n, N_FEATURES) and enc.behind.shape == (n,)
    assert enc.pixel.min() >= 0 and enc.pixel.max() < 64 * 512
    assert np.all(enc.behind >= 0)
    # every occupied pixel's kept point is 0 m behind it
    assert np.count_nonzero(enc.behind == 0) >= np.unique(enc.pixel).size


def test_crop_encodes_only_the_band(synthetic_frame):
    p = synthetic_frame.points
    enc = encode(p, cols=512, crop=(500, 64))
    assert enc.image.shape == (N_FEATURES, 64, 64)
    assert enc.pixel.max() < 64 * 64
    az = np.degrees(np.arctan2(p[enc.index, 1], p[enc.index, 0]))
    # column 0 looks straight behind: columns 500..511 and 0..51 of 512 span about +-36 deg of it
    assert enc.index.size > 0 and np.all(np.abs(az) > 140)


def test_network_forward_shapes():
    net = RangeUNet(widths=(8, 16, 16, 16)).eval()
    img = torch.randn(2, N_FEATURES, 64, 128)
    k = 500
    batch = torch.randint(0, 2, (k,))
    pixel = torch.randint(0, 64 * 128, (k,))
    with torch.no_grad():
        feat = net.image_features(img)
        out = net(img, batch, pixel, torch.randn(k, N_FEATURES), torch.rand(k))
    assert feat.shape == (2, 8, 64, 128)
    assert out.shape == (k, 4)


def test_a_few_training_steps_make_the_loss_fall(synthetic_frame):
    sample = make_sample(synthetic_frame, "denoise")
    assert sample.labelled > 0 and np.any(sample.targets > 0)
    still = Augment(rotation=0.0, flip=False, scale=(1.0, 1.0), dropout=(0.0, 0.0), intensity_jitter=0.0,
                    intensity_scale=(1.0, 1.0), z_shift=0.0)
    net, rec = train([sample], [], steps=40, batch=1, lr=1e-2, seed=0, widths=(8, 8, 16, 16),
                     cols=512, crop_cols=160, aug=still, progress=False)
    h = rec["history"]
    assert rec["steps"] == 40
    assert np.mean(h[-5:]) < 0.6 * np.mean(h[:5])


# --- model files ---------------------------------------------------------------------------


def tiny_model(path, **overrides):
    net = RangeUNet(widths=(8, 8, 8, 8))
    save_model(path, net, cols=256, loss="denoise", params={"nO": 0.6}, meta={"id": "test"})
    if overrides:
        payload = torch.load(path, weights_only=True)
        payload.update(overrides)
        torch.save(payload, path)
    return path


def test_model_file_round_trip(tmp_path, synthetic_frame):
    path = tiny_model(tmp_path / "m.pt")
    net, header = load_model(path)
    assert header["version"] == FORMAT_VERSION and header["classes"][0] == "background"
    assert header["arch"]["cols"] == 256
    seg = get_segmenter("denoise", model=path)
    res = seg.segment(synthetic_frame.points)
    n = synthetic_frame.points.shape[0]
    assert res.class_ids.shape == (n,) and res.class_ids.dtype == np.int8
    assert res.confidence.shape == (n,) and res.confidence.dtype == np.float32
    assert np.all((res.confidence >= 0.25 - 1e-6) & (res.confidence <= 1.0))


def test_thresholds_trade_recall_and_hide_unsure_classes(tmp_path, synthetic_frame):
    from sane.errors import InputError
    from sane.segmentation import UNKNOWN_FOREGROUND

    path = tiny_model(tmp_path / "m.pt")
    p = synthetic_frame.points
    loose = get_segmenter("denoise", model=path, fg_threshold=1.0).segment(p)
    assert np.all(loose.class_ids != BACKGROUND)  # P(background) < 1 everywhere
    agnostic = get_segmenter("denoise", model=path, fg_threshold=1.0, class_threshold=1.01).segment(p)
    assert np.all(agnostic.class_ids == UNKNOWN_FOREGROUND)
    assert np.all(agnostic.foreground)
    with pytest.raises(InputError):
        get_segmenter("denoise", model=path, fg_threshold=0.0)


def test_model_file_errors(tmp_path):
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"\x00not a model at all" * 100)
    with pytest.raises(ModelError, match="not a readable"):
        load_model(garbage)
    with pytest.raises(ModelError, match="not found"):
        load_model(tmp_path / "missing.pt")
    with pytest.raises(ModelError, match="version"):
        load_model(tiny_model(tmp_path / "v99.pt", version=99))
    with pytest.raises(ModelError, match="features"):
        load_model(tiny_model(tmp_path / "f.pt", features={"names": ["x"], "normalisation": {}}))
    with pytest.raises(ModelError, match="not a SAnE"):
        load_model(tiny_model(tmp_path / "fmt.pt", format="something-else"))
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(tiny_model(tmp_path / "whole.pt").read_bytes()[:2000])
    with pytest.raises(ModelError):
        get_segmenter("ce", model=truncated)


# --- the shipped models on a real frame ------------------------------------------------------


@pytest.mark.parametrize("name", ["ce", "denoise"])
def test_shipped_model_labels_a_real_kitti_frame(name, kitti_object_dir):
    from sane.io import load_dataset

    assert default_model_path(name).is_file(), f"shipped model {default_model_path(name)} missing"
    seg = get_segmenter(name)
    assert seg.name == name
    frame = load_dataset(kitti_object_dir)[0].frames[3]
    p = frame.points
    res = seg.segment(p)
    n = p.shape[0]
    assert res.class_ids.shape == (n,) and res.confidence.shape == (n,)
    # UNKNOWN_FOREGROUND: foreground whose class the model is unsure of (class_threshold)
    assert set(np.unique(res.class_ids)) <= {BACKGROUND, VEHICLE, PEDESTRIAN, CYCLIST, -1}
    in_view = frame.calib.in_image(p)
    share = float(np.mean(res.foreground[in_view]))
    assert 0.002 < share < 0.3, share
    # most of the car's points above the road are found, and called vehicles when classified
    t = point_targets(p, frame.labels.boxes, frame.labels.classes, frame.calib, frame.labels.dontcare)
    obj = t == VEHICLE
    assert obj.sum() > 100
    assert np.mean(res.foreground[obj]) > 0.5
    named = res.class_ids[obj][res.class_ids[obj] > 0]
    assert named.size == 0 or np.mean(named == VEHICLE) > 0.5
