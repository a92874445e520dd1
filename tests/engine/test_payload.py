"""The web payload: compact, exact to its quantum, and refusing garbage with InputError."""

from __future__ import annotations

import gzip

import numpy as np
import pytest

from sane.errors import InputError
from sane.payload import DEFAULT_SCALE, decode_payload, encode_payload


def test_round_trip_within_half_a_step():
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(-80, 80, (5000, 3)), rng.uniform(0, 1, 5000)]).astype(np.float32)
    blob, info = encode_payload(pts)
    out = decode_payload(blob)
    assert info["points"] == 5000 and info["dropped"] == 0
    assert np.max(np.abs(out[:, :3] - pts[:, :3])) <= DEFAULT_SCALE / 2 + 1e-5
    assert np.max(np.abs(out[:, 3] - pts[:, 3])) <= 0.5 / 255 + 1e-6


def test_points_beyond_range_are_dropped_and_counted():
    pts = np.array([[0, 0, 0, 0.5], [500, 0, 0, 0.5], [np.nan, 0, 0, 0]], dtype=np.float32)
    blob, info = encode_payload(pts)
    assert info["points"] == 1 and info["dropped"] == 2
    assert decode_payload(blob).shape == (1, 4)


def test_real_kitti_frame_is_under_one_megabyte(kitti_object_dir):
    raw = np.fromfile(kitti_object_dir / "training" / "velodyne" / "000000.bin", dtype="<f4").reshape(-1, 4)
    blob, info = encode_payload(raw)
    assert raw.shape[0] > 100_000
    assert info["bytes"] <= 1_000_000
    assert decode_payload(blob).shape[0] == raw.shape[0] - info["dropped"]


@pytest.mark.parametrize("blob", [b"", b"not gzip", gzip.compress(b"SANEPTS1"), gzip.compress(b"X" * 40),
                                  gzip.compress(encode_payload(np.zeros((3, 4), np.float32))[0][:-1])])
def test_garbage_is_an_input_error(blob):
    with pytest.raises(InputError):
        decode_payload(blob)


def test_bad_shape_is_an_input_error():
    with pytest.raises(InputError):
        encode_payload(np.zeros((3, 3), np.float32))
