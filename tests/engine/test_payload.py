"""The web payload: compact, exact to its quantum, and refusing garbage with InputError."""

from __future__ import annotations

import gzip

import numpy as np
import pytest

from sane.errors import InputError
from sane.payload import DEFAULT_SCALE, HEADER, MAGIC_V1, decode_payload, encode_payload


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


def _v1_blob(pts: np.ndarray, scale: float = DEFAULT_SCALE) -> bytes:
    """A payload in the first layout (plain int16 rows), as payloads stored before the second have it."""
    q = np.rint(pts[:, :3].astype(np.float64) / scale).astype("<i2")
    inten = np.clip(np.rint(pts[:, 3] * 255.0), 0, 255).astype(np.uint8)
    return gzip.compress(HEADER.pack(MAGIC_V1, len(pts), scale, 0.0, 0.0, 0.0) + q.tobytes() + inten.tobytes(),
                         mtime=0)


def test_jumps_across_the_whole_range_come_back_exactly():
    """Differences of up to twice the int16 range wrap to 16 bits and unwrap again."""
    rng = np.random.default_rng(1)
    pts = np.column_stack([rng.uniform(-163, 163, (3000, 3)), rng.uniform(0, 1, 3000)]).astype(np.float32)
    pts[::2, :3] = [163.8, -163.8, 163.8]  # every other point at the opposite corner
    pts[1::4, :3] = [-163.8, 163.8, -163.8]
    out = decode_payload(encode_payload(pts)[0])
    assert np.max(np.abs(out[:, :3] - pts[:, :3])) <= DEFAULT_SCALE / 2 + 1e-5


def test_payloads_of_the_first_layout_still_decode():
    rng = np.random.default_rng(2)
    pts = np.column_stack([rng.uniform(-80, 80, (500, 3)), rng.uniform(0, 1, 500)]).astype(np.float32)
    np.testing.assert_allclose(decode_payload(_v1_blob(pts)), decode_payload(encode_payload(pts)[0]), atol=1e-6)


def test_a_scanners_frame_packs_into_about_half_the_plain_rows():
    """A scan-ordered frame (the synthetic HDL-64E's) takes at most 60 % of the plain int16 rows' bytes."""
    from sane.synthetic import SyntheticConfig, make_scene

    pts = make_scene(SyntheticConfig(seed=0, n_frames=1)).frames[0].points
    blob, info = encode_payload(pts)
    assert info["bytes"] <= 0.6 * len(_v1_blob(pts))
    assert decode_payload(blob).shape[0] == pts.shape[0]


def test_the_browsers_decoder_reads_both_layouts_as_the_engine_does(tmp_path):
    """static/common/payload.js (the tool's and the review page's decoder), run by Node."""
    import json
    import shutil
    import subprocess

    from tests.conftest import IN_CI, ROOT

    node = shutil.which("node")
    if node is None:
        if IN_CI:
            pytest.fail("node is not installed -- required under CI=true")
        pytest.skip("node is not installed")
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(-163, 163, (4000, 3)), rng.uniform(0, 1, 4000)]).astype(np.float32)
    pts[:2000] = np.sort(pts[:2000], axis=0)  # a run of near neighbours, then jumps
    for name, blob in (("v2", encode_payload(pts)[0]), ("v1", _v1_blob(pts))):
        (tmp_path / f"{name}.gz").write_bytes(blob)
    script = tmp_path / "decode.mjs"
    script.write_text(
        f"import {{ decodePayload }} from {json.dumps((ROOT / 'static' / 'common' / 'payload.js').as_uri())};\n"
        "import fs from 'fs';\n"
        "for (const name of ['v1', 'v2']) {\n"
        f"  const buf = fs.readFileSync({json.dumps(str(tmp_path))} + '/' + name + '.gz');\n"
        "  const d = await decodePayload(buf.buffer.slice(buf.byteOffset, buf.byteOffset + buf.byteLength));\n"
        f"  fs.writeFileSync({json.dumps(str(tmp_path))} + '/' + name + '.f32', Buffer.from(d.positions.buffer));\n"
        f"  fs.writeFileSync({json.dumps(str(tmp_path))} + '/' + name + '.u8', Buffer.from(d.intensity));\n"
        "}\n")
    subprocess.run([node, str(script)], check=True, capture_output=True, timeout=60)
    want = decode_payload(encode_payload(pts)[0])
    for name in ("v1", "v2"):
        xyz = np.fromfile(tmp_path / f"{name}.f32", dtype=np.float32).reshape(-1, 3)
        inten = np.fromfile(tmp_path / f"{name}.u8", dtype=np.uint8)
        np.testing.assert_allclose(xyz, want[:, :3], atol=1e-4)
        np.testing.assert_allclose(inten / 255.0, want[:, 3], atol=1e-6)
