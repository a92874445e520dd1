"""scripts/capacity_bench.py's cheap parts: its arguments, the shared S3 server it starts, the storage
environment it hands its processes and the web summary. The measurement itself (minutes) runs as
``make capacity-bench``, not here."""

from __future__ import annotations

import os

import pytest

from tests.scripts import load_script

cb = load_script("capacity_bench")


def test_defaults_and_limits(tmp_path):
    args = cb.parse_args(["--data", str(tmp_path)])
    assert (args.storage, args.web, args.precompute, args.seconds, args.annotators) == ("s3", [1, 2], [1, 2, 4],
                                                                                        30.0, 30)
    assert args.synthetic  # no KITTI sequence under --data: the synthetic scene stands in
    (tmp_path / "training" / "velodyne" / "0000").mkdir(parents=True)
    assert not cb.parse_args(["--data", str(tmp_path)]).synthetic
    short = cb.parse_args(["--web", "--precompute", "1", "2", "--storage", "local", "--seconds", "5"])
    assert short.web == [] and short.precompute == [1, 2] and short.storage == "local"
    for bad in (["--web", "0"], ["--precompute", "64"], ["--postgres", "postgres://db.example.com:5432"]):
        with pytest.raises(SystemExit):
            cb.parse_args(bad)


def test_web_summary_gives_throughput_and_p95_per_endpoint():
    raw = {"seconds": 10.0, "errors": 0, "lost_saves": 0, "error_examples": [],
           "endpoints": {"points": {"n": 40, "p50_ms": 9.0, "p95_ms": 30.5, "p99_ms": 40.0, "errors": 0},
                         "sync": {"n": 60, "p50_ms": 12.0, "p95_ms": 50.0, "p99_ms": 80.0, "errors": 0},
                         "points_bucket": {"n": 40, "p50_ms": 3.0, "p95_ms": 9.0, "p99_ms": 9.0, "errors": 0}}}
    out = cb.summarize_web(raw)
    assert out["throughput_rps"] == 10.0 and out["requests"] == 100
    assert out["requests"] == 100  # the bucket's answers are not the web's
    assert out["p95_ms"] == {"points": 30.5, "sync": 50.0, "points_bucket": 9.0} and out["rps"]["points"] == 4.0


def test_the_processes_get_only_the_benchmarks_storage(tmp_path, monkeypatch):
    monkeypatch.setenv("SANE_S3_BUCKET", "somebody-elses")
    monkeypatch.setenv("DATABASE_URL", "postgres://elsewhere/db")
    env = cb.clean_env()
    assert "SANE_S3_BUCKET" not in env and "DATABASE_URL" not in env and env.get("PATH") == os.environ["PATH"]
    local = cb.storage_env(None, "web-1", str(tmp_path))
    assert local == {"MEDIA_ROOT": str(tmp_path / "media-web-1")} and (tmp_path / "media-web-1").is_dir()
    assert cb.local_files(tmp_path / "media-web-1") == []


def test_the_shared_s3_server_starts_with_its_bucket_and_stops(tmp_path):
    pytest.importorskip("moto")
    server = cb.S3Server(str(tmp_path))
    try:
        env = cb.storage_env(server, "precompute", str(tmp_path))
        assert env["SANE_S3_BUCKET"] == cb.BUCKET and env["SANE_S3_ENDPOINT_URL"] == server.url
        assert env["SANE_S3_PREFIX"] == "precompute" and server.url.startswith("http://127.0.0.1:")
        server.client().put_object(Bucket=cb.BUCKET, Key="precompute/points/a.bin", Body=b"1234")
        assert server.keys("precompute") == ["precompute/points/a.bin"] and server.keys("web-1") == []
    finally:
        server.stop()
    assert server.proc.poll() is not None
