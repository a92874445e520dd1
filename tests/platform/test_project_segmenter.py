"""A project's precompute and one-click use its active model (else exactly today's geometric default),
and a promotion recomputes only the frames no worker has started on."""

from __future__ import annotations

import gzip
import hashlib

import numpy as np
import pytest
from django.core.files.base import ContentFile
from django.core.files.storage import default_storage
from django.core.management import call_command

from sane import proposals
from sane.errors import InputError, ModelError
from tasks.actions import precompute, segmenters
from tasks.actions.frames import load_frame_points
from tasks.jobs import start_precompute
from tasks.models import AnnotationTask, Assignment, Frame, PrecomputeRun, Proposal, Scene, SegmenterModel
from tests.platform.fixtures import media_dir  # noqa: F401

pytestmark = pytest.mark.django_db


@pytest.fixture
def var_dir(tmp_path, settings):
    settings.VAR_DIR = tmp_path / "var"  # the local model cache: never the repository's var/
    segmenters.clear_cache()
    yield settings.VAR_DIR
    segmenters.clear_cache()


def tiny_model_bytes(tmp_path) -> bytes:
    """A tiny untrained model file (as tests/engine/test_segmentation.py tiny_model makes one)."""
    from sane.segmentation.modelfile import save_model
    from sane.segmentation.network import RangeUNet

    path = tmp_path / "tiny.pt"
    save_model(path, RangeUNet(widths=(4, 8, 8, 8)), cols=256, loss="denoise", params={"nO": 0.6},
               meta={"id": "test"})
    return path.read_bytes()


def add_model(project, blob: bytes, oneclick="learned", active=True) -> SegmenterModel:
    version = hashlib.sha256(blob).hexdigest()
    name = default_storage.save(f"models/{version}.pt", ContentFile(blob))
    return SegmenterModel.objects.create(project=project, version=version, loss="denoise", file=name,
                                         status=SegmenterModel.Status.PROMOTED, active=active,
                                         oneclick_segmenter=oneclick)


def import_scene(frames: int) -> Scene:
    call_command("import_scenes", "--project", "p", "--synthetic", "1", "--synthetic-frames", str(frames),
                 verbosity=0)
    return Scene.objects.get()


def stored_ids(frame: Frame) -> np.ndarray:
    with default_storage.open(frame.segmentation_file.name, "rb") as fh:
        return np.frombuffer(gzip.decompress(fh.read()), dtype=np.int8)


def test_no_active_model_is_todays_default(media_dir, var_dir):
    scene = import_scene(1)
    project = scene.project
    today = proposals.proposer_version(precompute.scorer_name())
    assert precompute.model_version(project) == precompute.model_version() == today
    segs = segmenters.project_segmenters(project)
    assert segs.version == today and segs.model is None
    assert segs.oneclick.name == proposals.default_segmenter_name()
    assert segs.scorer is proposals.get_scorer(precompute.scorer_name())
    SegmenterModel.objects.create(project=project, version="0" * 64, loss="denoise", file="models/x.pt",
                                  active=False)  # a candidate that was never promoted changes nothing
    assert precompute.model_version(project) == today
    assert not var_dir.exists()  # nothing fetched


def test_active_model_segments_scores_and_names_the_version(media_dir, var_dir, tmp_path, settings):
    scene = import_scene(1)
    frame = scene.frames.get()
    blob = tiny_model_bytes(tmp_path)
    model = add_model(scene.project, blob, oneclick="learned")
    version = precompute.model_version(scene.project)
    assert version != precompute.model_version() and model.version[:16] in version and "learned" in version
    assert len(version) <= 100  # PrecomputeRun.model_version and Proposal.model_version hold 100 characters
    start_precompute(scene)
    scene.refresh_from_db()
    assert scene.status == Scene.Status.READY
    assert PrecomputeRun.objects.filter(frame=frame, model_version=version).exists()
    assert (var_dir / "models" / f"{model.version}.pt").read_bytes() == blob  # fetched from the storage
    frame.refresh_from_db()
    learned = segmenters.project_segmenters(scene.project).oneclick
    assert learned.name == "denoise"
    expected = learned.segment(load_frame_points(frame)).class_ids
    assert np.array_equal(stored_ids(frame), expected)  # one-click's context is built on the model's classes
    for row in Proposal.objects.filter(frame=frame, kind=Proposal.Kind.AUTO):
        assert row.model_version == version and "scored by denoise" in row.model_name
    # the settings' scorer off: the model still scores, so the tool still hides low scores
    settings.SANE_PROPOSAL_SCORER = "none"
    assert precompute.min_shown_score(scene.project) == proposals.MIN_SHOWN_SCORE
    assert precompute.min_shown_score() == 0.0


def test_hybrid_and_geometric_oneclick_with_the_model_scoring(media_dir, var_dir, tmp_path):
    scene = import_scene(1)
    model = add_model(scene.project, tiny_model_bytes(tmp_path), oneclick="hybrid")
    segs = segmenters.project_segmenters(scene.project)
    assert segs.oneclick.name == "hybrid" and segs.scorer.name == "denoise" and segs.model == model
    hybrid_version = segs.version
    model.oneclick_segmenter = "geometric"
    model.save()
    segs = segmenters.project_segmenters(scene.project)
    assert segs.oneclick.name == "geometric" and segs.scorer.name == "denoise"
    assert segs.version != hybrid_version  # what one-click uses is part of the version
    model.oneclick_segmenter = "magic"
    model.save()
    with pytest.raises(InputError, match="one-click segmenter"):
        segmenters.project_segmenters(scene.project)


def test_a_model_file_that_does_not_match_its_version_is_refused(media_dir, var_dir, tmp_path):
    scene = import_scene(1)
    blob = tiny_model_bytes(tmp_path)
    model = add_model(scene.project, blob)
    model.version = hashlib.sha256(b"another file").hexdigest()
    model.save()
    with pytest.raises(ModelError, match="hashes to"):
        segmenters.local_model_path(model)
    assert not list((var_dir / "models").iterdir())  # no partial file left behind
    model.version = hashlib.sha256(blob).hexdigest()
    model.save()
    path = segmenters.local_model_path(model)
    default_storage.delete(model.file.name)
    assert segmenters.local_model_path(model) == path  # cached by version: the storage is not asked again


def test_a_job_queued_before_a_promotion_computes_what_its_version_names(media_dir, var_dir, tmp_path):
    scene = import_scene(1)
    frame = scene.frames.get()
    old = precompute.model_version(scene.project)
    add_model(scene.project, tiny_model_bytes(tmp_path), oneclick="learned")
    precompute.precompute_frame(frame.pk, old)  # the geometric default's job, run after the promotion
    row = Proposal.objects.filter(frame=frame).first()
    assert row is None or (row.model_version == old and row.model_name.startswith("geometric"))
    frame.refresh_from_db()
    geometric = segmenters.default_segmenters().oneclick
    assert np.array_equal(stored_ids(frame), geometric.segment(load_frame_points(frame)).class_ids)
    with pytest.raises(InputError, match="names no segmenter"):
        precompute.precompute_frame(frame.pk, "some-other-version")


def test_rerun_after_a_promotion_leaves_started_frames_alone(media_dir, var_dir, tmp_path):
    scene = import_scene(4)
    start_precompute(scene)
    old = precompute.model_version(scene.project)
    frames = list(scene.frames.order_by("index"))
    started = AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=1)
    Assignment.objects.create(task=started, status=Assignment.Status.IN_PROGRESS)
    waiting = AnnotationTask.objects.create(scene=scene, frame_start=2, frame_end=3)
    Assignment.objects.create(task=waiting, status=Assignment.Status.ASSIGNED)
    Assignment.objects.create(task=waiting, status=Assignment.Status.EXPIRED)
    seg_before = {f.pk: f.segmentation_file.name for f in frames}
    add_model(scene.project, tiny_model_bytes(tmp_path), oneclick="geometric")
    new = precompute.model_version(scene.project)
    assert precompute.rerun_unannotated(scene.project) == 2
    scene.refresh_from_db()
    assert scene.status == Scene.Status.READY and scene.progress == 1.0
    rerun = set(PrecomputeRun.objects.filter(step=precompute.FRAME_STEP, model_version=new)
                .values_list("frame__index", flat=True))
    assert rerun == {2, 3}
    assert PrecomputeRun.objects.filter(scene=scene, frame=None, step=precompute.TRACKS_STEP,
                                        model_version=new).exists()
    for f in frames:
        f.refresh_from_db()
        if f.index < 2:  # the worker's frames: same segmentation, only the old proposals
            assert f.segmentation_file.name == seg_before[f.pk]
            assert set(f.proposals.values_list("model_version", flat=True)) <= {old}
        else:
            assert f.segmentation_file.name != seg_before[f.pk]
    assert precompute.rerun_unannotated(scene.project) == 0  # idempotent: nothing left to queue
    assert PrecomputeRun.objects.filter(model_version=new).count() == 3  # two frames and the tracks, once
