"""A scene's sensor profile: measured from its frames at import, kept on the Scene, handed to the assists.

``Scene.sensor_profile`` holds ``sane.sensor.SensorProfile.to_dict()``. Scenes imported before it
existed (or measured by an older engine) have none the assists can use: ``measure_scene`` measures
it again from the stored points (the admin action and ``manage.py measure_sensors``). With no
profile the assists read what they need from each frame, as before.
"""

from __future__ import annotations

import logging

from sane.errors import InputError
from sane.sensor import SensorProfile, measure_profile, pick_frames
from tasks.actions.frames import context_folder, delete_folder, load_frame_points
from tasks.models import Scene

log = logging.getLogger(__name__)


def profile_of_points(frames_points) -> dict:
    """The profile of a scene's frames (all of them; a few are read) as the JSON the Scene keeps."""
    points = list(frames_points)
    return measure_profile([points[i] for i in pick_frames(len(points))]).to_dict()


def scene_sensor(scene: Scene) -> SensorProfile | None:
    """The scene's stored profile, or None when it has none or one of another engine version (the
    assists then read the frame)."""
    data = scene.sensor_profile
    if not data:
        return None
    try:
        return SensorProfile.from_dict(data)
    except InputError as exc:
        log.warning("sensor profile of scene %s unusable (%s): measure it again", scene.pk, exc)
        return None


def measure_scene(scene: Scene) -> SensorProfile:
    """Measure the scene's profile from its stored frames and save it on the scene; the stored
    one-click contexts of its frames (built with the old profile, or none) are removed, so the
    next click or precompute builds them with this one."""
    frames = list(scene.frames.order_by("index"))
    if not frames:
        raise InputError(f"scene {scene.name!r} has no frames to measure")
    picked = [load_frame_points(frames[i]) for i in pick_frames(len(frames))]
    profile = measure_profile(picked)
    scene.sensor_profile = profile.to_dict()
    Scene.objects.filter(pk=scene.pk).update(sensor_profile=scene.sensor_profile)
    delete_folder(context_folder(scene.pk))
    return profile
