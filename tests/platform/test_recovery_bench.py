"""scripts/recovery_bench.py's pure parts: its arguments, environment, the worker's settings and the JSON line.

The measurement itself (a worker SIGKILLed mid-scene, about 5 minutes) runs as
``python scripts/recovery_bench.py``, not here.
"""

from __future__ import annotations

import json

import pytest

from tests.scripts import load_script

rb = load_script("recovery_bench")
DEFAULTS = {"visibility_timeout_s": 240, "restore_interval_s": 10, "restore_throttle": 1}


def _line(**overrides):
    values = {"frames": 12, "scene": 1, "runs_before_kill": 1, "killed_at_s": 4.44, "recovered_s": 244.04,
              "status": "ready", "frame_runs": 12, "duplicates": 0}
    values.update(overrides)
    return rb.summarize(DEFAULTS, **values)


def test_defaults():
    args = rb.parse_args([])
    assert (args.redis_db, args.frames, args.timeout, args.keep, args.json) == (13, 12, 420.0, False, None)
    assert args.postgres == "postgres://postgres@127.0.0.1:5432"


@pytest.mark.parametrize("argv", [["--postgres", "postgres://postgres@db.example:5432"], ["--frames", "1"],
                                  ["--redis-db", "16"], ["--timeout", "0"]])
def test_bad_arguments_are_refused(argv):
    with pytest.raises(SystemExit) as exc:
        rb.parse_args(argv)
    assert exc.value.code == 2


def test_env_uses_the_defaults_and_this_runs_services(tmp_path):
    base = {"PATH": "/usr/bin", "CELERY_VISIBILITY_TIMEOUT": "8", "CELERY_RESULT_BACKEND": "django-db",
            "MEDIA_ROOT": "/elsewhere", "SECRET_KEY": "kept"}
    env = rb.bench_env(base, "postgres://postgres@127.0.0.1:5432/x", "redis://127.0.0.1:6379/13", str(tmp_path))
    assert "CELERY_VISIBILITY_TIMEOUT" not in env and "CELERY_RESULT_BACKEND" not in env
    assert env["CELERY_BROKER_URL"] == env["REDIS_URL"] == "redis://127.0.0.1:6379/13"
    assert env["DATABASE_URL"].endswith("/x") and env["SANE_VAR_DIR"] == str(tmp_path)
    assert env["MEDIA_ROOT"] == str(tmp_path / "media") and env["SECRET_KEY"] == "kept"
    assert env["PATH"] == "/usr/bin" and base["CELERY_VISIBILITY_TIMEOUT"] == "8"  # the caller's dict untouched
    assert rb.bench_env({}, "d", "r", str(tmp_path))["SECRET_KEY"]  # a fresh key when none is given


def test_transport_settings_read_the_workers_reply(monkeypatch):
    from sane_platform.celery import broker_transport_options

    monkeypatch.delenv("CELERY_VISIBILITY_TIMEOUT", raising=False)
    reply = {"w@h": {"broker_transport_options": broker_transport_options(), "task_acks_late": True}}
    assert rb.transport_settings(reply, "w@h") == DEFAULTS  # what the platform's defaults come to
    nothing = dict.fromkeys(DEFAULTS)
    assert rb.transport_settings(None, "w@h") == nothing
    assert rb.transport_settings({"other@h": reply["w@h"]}, "w@h") == nothing


def test_a_ready_scene_within_the_limit_passes():
    out = _line()
    assert out["within_limit"] is True
    assert (out["recovered_s"], out["killed_at_s"], out["limit_s"]) == (244.0, 4.4, 300)
    assert set(out) >= {"visibility_timeout_s", "restore_interval_s", "frames", "runs_before_kill", "killed_at_s",
                        "recovered_s", "status", "limit_s", "within_limit"}
    assert json.loads(json.dumps(out)) == out
    assert _line(recovered_s=300.0)["within_limit"] is True  # the limit itself still counts


@pytest.mark.parametrize("overrides", [{"recovered_s": 300.1}, {"recovered_s": None, "status": "running"},
                                       {"status": "failed"}, {"frame_runs": 11}, {"duplicates": 2},
                                       {"duplicates": None}])
def test_anything_else_fails(overrides):
    assert _line(**overrides)["within_limit"] is False
