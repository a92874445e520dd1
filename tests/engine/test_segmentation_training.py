"""Training the segmenter: settings, class balance, checkpoints that resume bit-identically, model
files named by their bytes, the device choice and the command line's checkpoint."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from sane.errors import InputError
from sane.segmentation import get_segmenter
from sane.segmentation.dataset import Sample
from sane.segmentation.modelfile import file_version, load_model
from sane.segmentation.spec import TrainSpec, resolve_device
from sane.segmentation.targets import IGNORE
from sane.segmentation.train import class_weights, frame_samples, main, train_model
from sane.segmentation.weights import DEFAULT_PARAMS

TINY = {"steps": 12, "batch": 2, "widths": [4, 8, 8, 8], "synthetic": 1, "seed": 3}


@pytest.fixture(scope="module")
def frames():
    """Two labelled frames: one seen by camera 2 (targets in its view), one labelled all around."""
    from sane.synthetic import SyntheticConfig, make_scene

    scene = make_scene(SyntheticConfig(seed=11, n_frames=2, horizontal_resolution=0.35))
    scene.frames[1].calib = None
    return scene.frames


class Killed(Exception):
    """Stands for the process dying right after a checkpoint was stored."""


# --- class weights ---------------------------------------------------------------------------


def counts_sample(counts):
    t = np.concatenate([np.full(n, c, dtype=np.int64) for c, n in enumerate(counts)] + [np.full(50, IGNORE)])
    return Sample(np.zeros((t.size, 4), np.float32), t, np.ones(t.size, np.float32), "s")


def test_class_weights_weigh_rare_classes_up():
    s = counts_sample([100000, 1000, 100, 10])
    w = class_weights([s], power=0.5)
    assert w.dtype == np.float32
    assert np.allclose(w, [1.0, 1.0, np.sqrt(10.0), 10.0])
    assert np.allclose(class_weights([s], power=1.0, cap=20.0), [1.0, 1.0, 10.0, 20.0])
    assert np.all(class_weights([s], power=0.0) == 1.0)  # 0 turns it off
    # a class with no points keeps 1; the counts add up over samples
    assert np.allclose(class_weights([counts_sample([10, 400, 0, 100])] * 2), [1.0, 1.0, 1.0, 2.0])


# --- settings ----------------------------------------------------------------------------------


def test_spec_defaults_and_round_trip():
    spec = TrainSpec()
    assert (spec.loss, spec.steps, spec.seed, spec.lr, spec.batch) == ("denoise", 1000, 0, 2e-3, 4)
    assert (spec.real_fraction, spec.synthetic, spec.class_balance) == (0.5, 100, 0.5)
    assert (spec.fg_threshold, spec.class_threshold, spec.device) == (0.6, 0.9, "cpu")
    assert spec.widths == (16, 32, 48, 64) and spec.params == DEFAULT_PARAMS
    d = spec.to_dict()
    assert TrainSpec.from_dict(json.loads(json.dumps(d))) == spec
    partial = TrainSpec.from_dict({"steps": 50, "params": {"nW": 8}, "widths": [4, 8, 8, 8], "fg_threshold": None})
    assert partial.steps == 50 and partial.widths == (4, 8, 8, 8) and partial.fg_threshold is None
    assert partial.params == dict(DEFAULT_PARAMS, nW=8.0) and isinstance(partial.params["nW"], float)
    assert TrainSpec.from_dict(None) == spec and TrainSpec.from_dict({}) == spec
    # one canonical form: 8 and 8.0 serialise alike, so equal settings name equal model files
    assert json.dumps(TrainSpec(lr=1).to_dict()) == json.dumps(TrainSpec(lr=1.0).to_dict())


@pytest.mark.parametrize("bad, words", [
    ({"stepz": 10}, "unknown training setting"),
    ({"loss": "focal"}, "loss"),
    ({"steps": 0}, "steps"),
    ({"steps": "100"}, "steps"),
    ({"steps": True}, "steps"),
    ({"seed": -1}, "seed"),
    ({"lr": 0}, "lr"),
    ({"real_fraction": 1.5}, "real_fraction"),
    ({"fg_threshold": 0.0}, "fg_threshold"),
    ({"widths": [4, 8, 8]}, "widths"),
    ({"params": {"nQ": 1}}, "Algorithm 1"),
    ({"params": {"nW": float("nan")}}, "params.nW"),
    ({"device": "tpu"}, "device"),
])
def test_spec_refuses_bad_settings(bad, words):
    with pytest.raises(InputError, match=words):
        TrainSpec.from_dict(bad)


def test_spec_does_not_import_torch():
    code = "import sys, sane.segmentation.spec as s; s.TrainSpec.from_dict({}); print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_auto_device_falls_back_to_the_cpu(monkeypatch, frames):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_device("auto") == "cpu" and resolve_device("cpu") == "cpu"
    with pytest.raises(InputError, match="CUDA"):
        resolve_device("cuda")
    model = train_model(frames[:1], dict(TINY, steps=1, synthetic=0, device="auto"))
    assert load_model_bytes(model.model_bytes)["meta"]["device"] == "cpu"
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert resolve_device("auto") == "cuda"


def load_model_bytes(blob):
    return torch.load(__import__("io").BytesIO(blob), weights_only=True)


# --- checkpoints and resuming ---------------------------------------------------------------


def test_a_killed_run_resumed_from_its_checkpoint_gives_the_same_model(frames, one_torch_thread):
    stored, seen = {}, []
    straight = train_model(frames, TINY, checkpoint=lambda blob, step: stored.__setitem__(step, blob),
                           checkpoint_every=5, progress=lambda *a: seen.append(a))
    assert sorted(stored) == [5, 10]  # every 5 steps of 12
    assert [s for s, _, _ in seen] == list(range(1, 13)) and all(n == 12 for _, n, _ in seen)
    assert straight.record["steps"] == 12 and len(straight.record["losses"]) == 12

    def die_at_6(blob, step):
        if step == 6:
            kept["blob"] = blob
            raise Killed

    kept = {}
    with pytest.raises(Killed):
        train_model(frames, TINY, checkpoint=die_at_6, checkpoint_every=3)
    torch.rand(1000)  # the global generator moves on meanwhile; the checkpoint restores it
    np.random.default_rng(0).random(10)
    resumed = train_model(frames, TINY, resume=kept["blob"])
    assert resumed.record["resumed_from"] == 6
    assert resumed.record["losses"] == straight.record["losses"]
    for a, b in zip(straight.net.state_dict().values(), resumed.net.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    assert resumed.model_bytes == straight.model_bytes and resumed.version == straight.version
    # resuming the step-10 checkpoint of the straight run lands on the same model too
    assert train_model(frames, TINY, resume=stored[10]).version == straight.version


def test_a_checkpoint_of_another_run_is_refused(frames):
    kept, tiny = {}, dict(TINY, synthetic=0)
    train_model(frames, dict(tiny, steps=2), checkpoint=lambda blob, step: kept.setdefault("b", blob),
                checkpoint_every=1)
    blob = kept["b"]
    with pytest.raises(InputError, match="other settings.*steps"):
        train_model(frames, dict(tiny, steps=3), resume=blob)
    with pytest.raises(InputError, match="other settings.*nW"):
        train_model(frames, dict(tiny, steps=2, params={"nW": 8}), resume=blob)
    with pytest.raises(InputError, match="other data"):
        train_model(frames[:1], dict(tiny, steps=2), resume=blob)
    with pytest.raises(InputError, match="not a"):
        train_model(frames, dict(tiny, steps=2), resume=b"\x00garbage" * 50)
    with pytest.raises(InputError, match="checkpoint_every"):
        train_model(frames, dict(tiny, steps=2), checkpoint=lambda b, s: None, checkpoint_every=0)


# --- model files -------------------------------------------------------------------------------


def test_the_same_spec_and_data_give_the_same_model_file(tmp_path, frames):
    spec = dict(TINY, steps=3, synthetic=0, fg_threshold=0.7, class_threshold=None)
    a, b = train_model(frames, spec), train_model(frames, spec)
    assert a.model_bytes == b.model_bytes
    assert a.version == file_version(a.model_bytes) and len(a.version) == 64
    path = tmp_path / "models" / "m.pt"
    a.save(path)
    assert path.read_bytes() == a.model_bytes and file_version(path) == a.version
    net, header = load_model(path)
    assert header["loss"] == "denoise" and header["arch"]["widths"] == [4, 8, 8, 8]
    assert header["inference"] == {"fg_threshold": 0.7, "class_threshold": None}
    assert header["meta"]["spec"] == a.spec.to_dict() and header["meta"]["steps"] == 3
    assert not {"created", "seconds", "threads"} & set(header["meta"])  # no wall-clock values
    assert all(v.device.type == "cpu" for v in net.state_dict().values())
    res = get_segmenter("denoise", model=path).segment(frames[0].points)
    assert res.class_ids.shape == (frames[0].points.shape[0],)
    c = train_model(frames, dict(spec, seed=4))
    assert c.version != a.version


def test_frames_with_a_camera_are_labelled_in_its_view_only(frames):
    samples, around = frame_samples(frames, "denoise", DEFAULT_PARAMS)
    assert around == [False, True]
    in_view, everywhere = samples
    assert np.mean(in_view.targets == IGNORE) > 0.5  # behind and beside the camera
    assert np.mean(everywhere.targets == IGNORE) < 0.05  # only Misc objects
    assert np.count_nonzero(everywhere.targets > 0) > np.count_nonzero(in_view.targets > 0)


# --- the command line ------------------------------------------------------------------------


def cli_weights(path):
    return [v.clone() for v in load_model(path)[0].state_dict().values()]


def test_the_command_line_resumes_from_its_checkpoint(tmp_path, monkeypatch):
    import sane.segmentation.train as train_mod

    base = ["--synthetic", "1", "--loss", "denoise", "--steps", "4", "--batch", "1", "--no-progress"]
    assert main(base + ["--out", str(tmp_path / "straight.pt")]) == 0
    ckpt = tmp_path / "run.ckpt"
    real_write = train_mod.write_atomic

    def write_then_die(path, blob):
        real_write(path, blob)
        raise Killed

    monkeypatch.setattr(train_mod, "write_atomic", write_then_die)
    with pytest.raises(Killed):
        main(base + ["--out", str(tmp_path / "resumed.pt"), "--checkpoint", str(ckpt), "--checkpoint-every", "2"])
    monkeypatch.setattr(train_mod, "write_atomic", real_write)
    assert ckpt.is_file() and not (tmp_path / "resumed.pt").exists()
    assert main(base + ["--out", str(tmp_path / "resumed.pt"), "--checkpoint", str(ckpt),
                        "--checkpoint-every", "2", "--device", "cpu"]) == 0
    for a, b in zip(cli_weights(tmp_path / "straight.pt"), cli_weights(tmp_path / "resumed.pt"), strict=True):
        assert torch.equal(a, b)
    # the same checkpoint with other settings: a clear refusal, no model written
    other = ["--synthetic", "1", "--loss", "denoise", "--steps", "5", "--batch", "1", "--no-progress"]
    assert main(other + ["--out", str(tmp_path / "other.pt"), "--checkpoint", str(ckpt)]) == 2
    assert not (tmp_path / "other.pt").exists()
