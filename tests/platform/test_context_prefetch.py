"""Contexts loaded ahead: a web process that meets a frame loads the stored one-click contexts of
the next frames in the background, so the worker's first click there finds it in memory."""

from __future__ import annotations

import pytest

from tasks.actions import annotation as act
from tasks.actions.annotation import contexts, prefetch
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.test_api import api, api_sequence, make_assignment, scene, worker_client  # noqa: F401

pytestmark = pytest.mark.django_db


def _frames(scene):
    return list(scene.frames.order_by("index"))


def _cached(frame) -> bool:
    return contexts.is_context_cached(contexts.context_key(frame))


@pytest.fixture
def stored(scene):
    """Every frame's context stored (as precompute leaves them), none in this process's memory."""
    for frame in _frames(scene):
        contexts.load_or_build_context(frame)
    act.clear_context_cache()
    yield scene
    prefetch.wait_idle()
    act.clear_context_cache()


def test_meeting_a_frame_loads_the_next_ones(stored):
    f = _frames(stored)
    act.frame_context(f[0])
    assert prefetch.wait_idle()
    assert [_cached(x) for x in f] == [True, True, True, False, False][:len(f)]
    # the loaded context is the stored one: the same one-click answer as a fresh build gives
    assert contexts.frame_context(f[1]).points.shape == contexts.load_or_build_context(f[1], store=False).points.shape


def test_prefetch_never_builds_a_context(scene):
    f = _frames(scene)
    act.clear_context_cache()
    assert contexts.prefetch_contexts(f[:2]) == 2
    assert prefetch.wait_idle()
    assert not any(_cached(x) for x in f)  # nothing stored: left to the click that needs it
    assert not contexts.default_storage.exists(contexts.context_storage_name(f[0]))


def test_a_frame_queued_twice_is_loaded_once(stored):
    f = _frames(stored)
    first = contexts.prefetch_contexts([f[2], f[2]])
    prefetch.wait_idle()
    assert first == 1 and _cached(f[2])
    assert contexts.prefetch_contexts([f[2]]) == 0  # cached already


def test_fetching_a_frames_points_warms_it_and_the_next(stored):
    f = _frames(stored)
    a = make_assignment(stored)
    assert worker_client(a).get(api(a, "frames/2/points")).status_code == 200
    assert prefetch.wait_idle()
    assert [_cached(x) for x in f] == [False, False, True, True, False][:len(f)]


def test_no_warming_without_one_click(stored):
    a = make_assignment(stored, tool_config="baseline")
    assert worker_client(a).get(api(a, "frames/2/points")).status_code == 200
    assert prefetch.wait_idle()
    assert not any(_cached(x) for x in _frames(stored))
