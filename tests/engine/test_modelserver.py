"""The model-server contract on both sides: the platform's validation of answers, and the reference
server (``sane.serve``) through Werkzeug's test client (the real HTTP process: tests/platform)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from werkzeug.test import Client

from sane.modelserver import CONTRACT_VERSION, ContractError, decode_points, encode_points, parse_predict_response
from sane.modelserver.contract import parse_json, regions
from sane.proposals import propose_frame
from sane.serve import ModelServerApp, ReferenceDetector
from sane.synthetic import scene_with_objects

CAR = [10.0, 3.0, 0.8, 4.2, 1.8, 1.5, 0.3]


def _answer(boxes=(CAR,), classes=("Car",), scores=(0.9,), **extra):
    return {"contract": CONTRACT_VERSION, "model_version": "m1",
            "results": [{"id": "frame-1", "result": regions(np.array(boxes), classes, scores), **extra}]}


def test_a_good_answer_is_read_in_the_platforms_convention():
    (pred,) = parse_predict_response(_answer(boxes=[[*CAR[:6], 4.0]]), ["frame-1"], ["Car", "Pedestrian"])
    assert pred.boxes.shape == (1, 7) and pred.classes == ["Car"] and pred.model_version == "m1"
    assert -np.pi <= pred.boxes[0, 6] < np.pi and np.isclose(pred.boxes[0, 6], 4.0 - 2 * np.pi)
    assert pred.point_counts.tolist() == [-1]  # none given: the platform counts them
    (low,) = parse_predict_response(_answer(scores=(0.2,)), ["frame-1"], score_threshold=0.5)
    assert low.boxes.shape == (0, 7)  # below the registration's threshold: left out, not an error


@pytest.mark.parametrize("change, reason", [
    (lambda a: a["results"][0]["result"][0]["value"].update(box=[1, 2, 3]), "list of 7 numbers"),
    (lambda a: a["results"][0]["result"][0]["value"].update(box=[*CAR[:3], 1000.0, 2, 1.5, 0]), "not an object's"),
    (lambda a: a["results"][0]["result"][0]["value"].update(box=[*CAR[:3], 4, 2, -1.5, 0]), "not an object's"),
    (lambda a: a["results"][0]["result"][0]["value"].update(box=[5000.0, *CAR[1:]]), "beyond any LiDAR"),
    (lambda a: a["results"][0]["result"][0]["value"].update(box=[*CAR[:6], "x"]), "not a number"),
    (lambda a: a["results"][0]["result"][0]["value"].update(box=[*CAR[:6], float("inf")]), "not finite"),
    (lambda a: a["results"][0]["result"][0]["value"].update(score=1.5), r"outside \[0, 1\]"),
    (lambda a: a["results"][0]["result"][0]["value"].update({"class": "Tree"}), "not one the server was"),
    (lambda a: a["results"][0]["result"][0]["value"].update({"class": ""}), "non-empty string"),
    (lambda a: a["results"][0].update(id="frame-2"), "answers task"),
    (lambda a: a["results"].append(a["results"][0]), "2 results for 1 tasks"),
    (lambda a: a.update(contract="sane-detect/0"), "follows contract"),
    (lambda a: a.pop("results"), "no 'results' list"),
])
def test_a_broken_answer_is_refused_with_its_reason(change, reason):
    answer = _answer()
    change(answer)
    with pytest.raises(ContractError, match=reason):
        parse_predict_response(answer, ["frame-1"], ["Car", "Pedestrian"])


def test_the_body_must_be_json_of_the_right_content_type():
    with pytest.raises(ContractError, match="content type"):
        parse_json(b"{}", "text/html; charset=utf-8")
    with pytest.raises(ContractError, match="not JSON"):
        parse_json(b"<html>", "application/json")
    with pytest.raises(ContractError, match="NaN"):
        parse_json(b'{"results": [NaN]}', "application/json")
    assert parse_json(b'{"a": 1}', "application/json; charset=utf-8") == {"a": 1}


def test_points_travel_lossless_as_float32_and_within_5_mm_as_the_payload():
    pts = np.random.default_rng(0).normal(0, 20, (1000, 4)).astype(np.float32)
    pts[:, 3] = np.abs(pts[:, 3]) % 1
    obj = json.loads(json.dumps(encode_points(pts)))
    np.testing.assert_array_equal(decode_points(obj), pts)
    web = decode_points(json.loads(json.dumps(encode_points(pts, "sanepts"))))
    assert np.abs(web[:, :3] - pts[:, :3]).max() <= 0.0026
    with pytest.raises(ContractError, match="count says"):
        decode_points({**obj, "count": 5})
    with pytest.raises(ContractError, match="unknown points format"):
        decode_points({**obj, "format": "pcd"})


class _Stub:
    version = "stub-1"

    def detect(self, points, pose=None, sensor=None):
        return np.array([CAR, [5.0, -2, 0.9, 0.6, 0.6, 1.7, 0.0]]), ["Car", "Pedestrian"], np.array([0.9, 0.3]), \
            np.array([120, 30])


def _post(client, path, body, token=None):
    headers = {"Authorization": f"Token {token}"} if token else {}
    return client.post(path, data=json.dumps(body), content_type="application/json", headers=headers)


def _task(points):
    return {"id": "frame-1", "data": {"points": encode_points(points), "pose": None, "sensor": None}}


def test_reference_server_lifecycle_and_its_refusals():
    client = Client(ModelServerApp(_Stub(), token="s3cret"))
    health = client.get("/health")
    assert health.status_code == 200 and health.json["status"] == "UP"
    assert _post(client, "/setup", {"project": "p"}).status_code == 401  # no token
    setup = _post(client, "/setup", {"project": "p", "classes": ["Car"]}, token="s3cret")
    assert setup.json == {"model_version": "stub-1", "contract": CONTRACT_VERSION}
    pts = np.zeros((10, 4), dtype=np.float32)
    body = {"contract": CONTRACT_VERSION, "tasks": [_task(pts)], "params": {"classes": ["Car"], "score_threshold": 0}}
    answer = _post(client, "/predict", body, token="s3cret")
    assert answer.status_code == 200 and answer.headers["Content-Type"] == "application/json"
    (pred,) = parse_predict_response(answer.json, ["frame-1"], ["Car"])  # only the classes asked for
    assert pred.classes == ["Car"] and pred.point_counts.tolist() == [120]
    assert _post(client, "/predict", {"tasks": []}, token="s3cret").status_code == 400
    assert _post(client, "/predict", {**body, "contract": "other/9"}, token="s3cret").status_code == 400
    bad = _post(client, "/predict", {"tasks": [{"id": 1, "data": {"points": {"data": "!!"}}}]}, token="s3cret")
    assert bad.status_code == 400 and "base64" in bad.json["error"]
    assert client.get("/predict").status_code == 405 and client.get("/nothing").status_code == 404


def test_reference_server_answers_the_in_process_proposals():
    """The reference detector with no learned scorer: the same boxes, classes and scores as
    ``propose_frame`` in this process, point counts included."""
    frame = scene_with_objects([{"cls": "Car", "box": [10.0, 3.0, 4.2, 1.8, 1.5, 0.3]},
                                {"cls": "Pedestrian", "box": [8.0, -3.0, 0.6, 0.6, 1.75, 0.0]}]).frames[0]
    client = Client(ModelServerApp(ReferenceDetector(scorer="none")))
    answer = _post(client, "/predict", {"tasks": [_task(frame.points)]})
    (pred,) = parse_predict_response(answer.json, ["frame-1"])
    here = propose_frame(frame.points)
    assert len(here.boxes) >= 2
    np.testing.assert_array_equal(pred.boxes, here.boxes)
    assert pred.classes == here.classes
    np.testing.assert_array_equal(pred.scores, here.scores)
    np.testing.assert_array_equal(pred.point_counts, here.point_counts)


def test_reference_server_scores_with_a_promoted_segmenters_model_file():
    """``--segmenter-model FILE``: a segmenter's model file (a promoted one's, here the shipped
    denoise file) scores the proposals, as it does in the platform's precompute."""
    from pathlib import Path

    import sane
    from sane.segmentation import get_segmenter

    path = str(Path(sane.__file__).parent / "models" / "segmenter-denoise.pt")
    frame = scene_with_objects([{"cls": "Car", "box": [10.0, 3.0, 4.2, 1.8, 1.5, 0.3]}]).frames[0]
    detector = ReferenceDetector(segmenter_model=path, segmenter_loss="denoise")
    client = Client(ModelServerApp(detector))
    assert "denoise" in _post(client, "/setup", {}).json["model_version"]
    (pred,) = parse_predict_response(_post(client, "/predict", {"tasks": [_task(frame.points)]}).json, ["frame-1"])
    here = propose_frame(frame.points, scorer=get_segmenter("denoise", model=path))
    assert len(here.boxes) and pred.classes == here.classes
    np.testing.assert_array_equal(pred.scores, here.scores)


def test_the_client_retries_what_may_pass_and_limits_concurrent_calls():
    """A 503 then a good answer: one retry passes; a 400 is not retried. With max_concurrent 2,
    six threads asking at once never have more than two calls in the server."""
    import threading
    import time

    from werkzeug.serving import make_server
    from werkzeug.wrappers import Request, Response

    from sane.modelserver.client import ModelServerClient, ModelServerError

    state = {"inside": 0, "most": 0, "calls": 0, "fail": [503], "lock": threading.Lock()}

    def app(environ, start_response):
        Request(environ).get_data()
        with state["lock"]:
            state["calls"] += 1
            state["inside"] += 1
            state["most"] = max(state["most"], state["inside"])
            fail = state["fail"].pop(0) if state["fail"] else None
        time.sleep(0.05)  # a call that lasts, so calls would overlap without the limit
        with state["lock"]:
            state["inside"] -= 1
        if fail:
            return Response("no", status=fail)(environ, start_response)
        return Response(json.dumps(_answer()), mimetype="application/json")(environ, start_response)

    server = make_server("127.0.0.1", 0, app, threaded=True)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        client = ModelServerClient(f"http://127.0.0.1:{server.server_port}", timeout=10, retries=1, backoff=0.01,
                                   max_concurrent=2)
        task = _task(np.zeros((3, 4), dtype=np.float32))
        assert client.predict([task])[0].classes == ["Car"] and state["calls"] == 2  # the 503, then the answer
        state["fail"], state["calls"] = [400], 0
        with pytest.raises(ModelServerError) as err:
            client.predict([task])
        assert err.value.status == "refused" and state["calls"] == 1
        state["most"] = 0
        threads = [threading.Thread(target=client.predict, args=([task],)) for _ in range(6)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert 1 <= state["most"] <= 2
    finally:
        server.shutdown()
        thread.join(5)


def test_reference_server_fetches_points_given_as_a_url():
    """A task's points as a URL (a signed storage URL): the server fetches and decodes them."""
    import base64
    import threading

    from werkzeug.serving import make_server
    from werkzeug.wrappers import Response

    pts = np.random.default_rng(1).normal(0, 10, (500, 4)).astype(np.float32)
    blob = base64.b64decode(encode_points(pts)["data"])
    files = make_server("127.0.0.1", 0, lambda env, start: Response(blob)(env, start), threaded=True)
    thread = threading.Thread(target=files.serve_forever, daemon=True)
    thread.start()
    seen = {}

    class Recorder(_Stub):
        def detect(self, points, pose=None, sensor=None):
            seen["points"] = points
            return super().detect(points, pose, sensor)

    try:
        task = {"id": "frame-1", "data": {"points": {"format": "float32",
                                                     "url": f"http://127.0.0.1:{files.server_port}/p.bin"}}}
        answer = _post(Client(ModelServerApp(Recorder())), "/predict", {"tasks": [task]})
        assert answer.status_code == 200, answer.json
        np.testing.assert_array_equal(seen["points"], pts)
        bad = {"id": "frame-1", "data": {"points": {"format": "float32", "url": "file:///etc/passwd"}}}
        assert _post(Client(ModelServerApp(Recorder())), "/predict", {"tasks": [bad]}).status_code == 400
        gone = {"id": "frame-1", "data": {"points": {"format": "float32", "url": "http://127.0.0.1:1/p.bin"}}}
        answer = _post(Client(ModelServerApp(Recorder())), "/predict", {"tasks": [gone]})
        assert answer.status_code == 502 and "cannot fetch" in answer.json["error"]
    finally:
        files.shutdown()
        thread.join(5)


def test_the_proposals_bench_judges_a_server_as_it_judges_the_in_process_proposals():
    """``python -m sane.bench proposals --model-server URL`` on the reference server (no learned
    scorer): every figure equals the in-process run's, but the time."""
    import threading

    from werkzeug.serving import make_server

    from sane.bench.proposals import evaluate_proposals, server_proposer

    def scenes():
        return [scene_with_objects([{"cls": "Car", "box": [10.0, 3.0, 4.2, 1.8, 1.5, 0.3]},
                                    {"cls": "Car", "box": [14.0, -4.0, 4.5, 1.8, 1.5, -0.2]},
                                    {"cls": "Wall", "box": [16.0, -6.0, 3.5, 0.3, 1.6, 0.0]}])]

    server = make_server("127.0.0.1", 0, ModelServerApp(ReferenceDetector(scorer="none")), threaded=True)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        proposer, version = server_proposer(f"http://127.0.0.1:{server.server_port}")
        remote = evaluate_proposals(scenes(), {"model-server": None}, min_points=20, proposer=proposer)
    finally:
        server.shutdown()
        thread.join(5)
    here = evaluate_proposals(scenes(), {"none": None}, min_points=20)
    assert "proposals-" in version and remote["proposals_evaluated"] == here["proposals_evaluated"] > 0
    for out in (remote, here):
        for scorer in out["scorers"].values():
            scorer.pop("ms_per_frame")
    assert remote["scorers"]["model-server"] == here["scorers"]["none"]
    assert {k: v for k, v in remote.items() if k not in ("scorers", "best_ap")} == \
        {k: v for k, v in here.items() if k not in ("scorers", "best_ap")}
