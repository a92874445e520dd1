"""Reviewer pages: staff only; workers' boxes with the consensus; accept, fix, add, finish; reports.

These tests use this module as their URLconf (home, admin with the QA admin, the review pages), so
they do not depend on how the project's urls include ``tasks.review_urls``.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from django.contrib import admin
from django.contrib.auth import get_user_model
from django.urls import include, path, reverse

import tasks.admin_qa  # noqa: F401 - registers the QA admin before the admin urls are built
from sane.payload import decode_payload
from sane_platform import views
from tasks.actions.frames import load_frame_points
from tasks.actions.qa import run_task_qa
from tasks.models import AnnotationTask, ConsensusBox, QAReport
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.test_qa import qa_scene  # noqa: F401

urlpatterns = [
    path("", views.home, name="home"),  # the base template links it
    path("admin/", admin.site.urls),
    path("review/", include("tasks.review_urls")),
]

pytestmark = [pytest.mark.django_db, pytest.mark.urls(__name__)]


@pytest.fixture
def reviewed(qa_scene):
    run_task_qa(qa_scene["task"].pk)
    qa_scene["report"] = QAReport.objects.get(task=qa_scene["task"])
    return qa_scene


def test_pages_need_staff_login(client, reviewed):
    task = reviewed["task"]
    urls = [reverse("review:index"), reverse("review:task", args=[task.pk]),
            reverse("review:frame_data", args=[task.pk, 0]),
            reverse("review:project_report", args=[task.scene.project_id])]
    for url in urls:
        res = client.get(url)
        assert res.status_code == 302 and "/admin/login/" in res["Location"]
    get_user_model().objects.create_user("crowd", password="pw-12345678")
    client.login(username="crowd", password="pw-12345678")
    for url in urls:
        assert client.get(url).status_code == 302  # logged in but not staff
    res = client.post(reverse("review:accept_all", args=[task.pk]))
    assert res.status_code == 302 and not ConsensusBox.objects.filter(accepted=True).exists()


def test_index_and_task_page(admin_client, reviewed):
    task = reviewed["task"]
    index = admin_client.get(reverse("review:index")).content.decode()
    assert reverse("review:task", args=[task.pk]) in index
    page = admin_client.get(reverse("review:task", args=[task.pk]), {"frame": 3})
    assert page.status_code == 200
    html = page.content.decode()
    frame_boxes = ConsensusBox.objects.filter(report=reviewed["report"], frame__index=3)
    assert html.count('<tr data-box-id=') == frame_boxes.count() > 0
    for name in ("alice", "bob", "carl"):
        assert name in html
    assert "gold frame" in html and "review/review.js" in html
    assert admin_client.get(reverse("review:task", args=[task.pk]), {"frame": 99}).status_code == 400


def test_frame_data_overlays_workers_consensus_and_reference(admin_client, reviewed):
    task, report = reviewed["task"], reviewed["report"]
    data = admin_client.get(reverse("review:frame_data", args=[task.pk, 3])).json()
    assert len(data["workers"]) == 3
    subs = reviewed["subs"]
    for w in data["workers"]:
        expected = [b for b in subs[w["key"]] if b[0] == 3]
        assert len(w["boxes"]) == len(expected)
        got = sorted(tuple(np.round(b["box"], 9)) for b in w["boxes"])
        assert got == sorted(tuple(np.round(b[3], 9)) for b in expected)
        # members of a cluster carry their IoU with the consensus
        assert all(b["cluster"] is not None and 0 <= b["iou"] <= 1 for b in w["boxes"])
    assert len(data["consensus"]) == ConsensusBox.objects.filter(report=report, frame__index=3).count()
    for c in data["consensus"]:
        cluster = report.data["clusters"][c["cluster"]]
        assert c["agreement"] == pytest.approx(cluster["agreement"])
        assert c["box"] == pytest.approx(cluster["box"])
    assert data["frame"]["gold"] and len(data["reference"]) == len(reviewed["refs_by_frame"][3])
    # a frame that is not gold shows no reference
    assert admin_client.get(reverse("review:frame_data", args=[task.pk, 4])).json()["reference"] == []


def test_points_endpoint_serves_the_payload(admin_client, reviewed):
    frame = reviewed["frames"][3]
    res = admin_client.get(reverse("review:frame_points", args=[frame.pk]))
    assert res.status_code == 200 and res["Content-Type"] == "application/octet-stream"
    pts = decode_payload(res.getvalue())  # streamed (FileResponse)
    ref = load_frame_points(frame)
    assert pts.shape == ref.shape
    # half a 5 mm step, and float32 rounding of coordinates up to ~100 m
    assert np.abs(pts[:, :3] - ref[:, :3]).max() <= 0.0025 + 1e-5


def test_accept_fix_add_and_finish(admin_client, reviewed):
    task, report = reviewed["task"], reviewed["report"]
    res = admin_client.post(reverse("review:accept_all", args=[task.pk]), {"frame": 3})
    assert res.status_code == 302 and res["Location"].endswith("?frame=3")
    majority = sum(c["in_result"] for c in report.data["clusters"])
    assert ConsensusBox.objects.filter(report=report, accepted=True).count() == majority

    box = ConsensusBox.objects.filter(report=report, accepted=True, frame__index=3).first()
    res = admin_client.post(reverse("review:reject_box", args=[box.pk]))
    assert res.status_code == 302
    box.refresh_from_db()
    assert not box.accepted
    admin_client.post(reverse("review:accept_box", args=[box.pk]))
    box.refresh_from_db()
    assert box.accepted

    fixed = dict(zip(("x", "y", "z", "length", "width", "height", "yaw"), box.as_array() + [0.1, 0, 0, 0.2, 0, 0, 0]))
    res = admin_client.post(reverse("review:fix_box", args=[box.pk]), {**fixed, "class_name": "Car", "track_id": 42},
                            HTTP_ACCEPT="application/json")
    assert res.status_code == 200 and res.json()["ok"]
    box.refresh_from_db()
    assert box.source == ConsensusBox.Source.REVIEWER and box.accepted and box.class_name == "Car"
    assert box.track_id == 42 and box.x == pytest.approx(fixed["x"]) and box.length == pytest.approx(fixed["length"])

    # bad fixes are refused with the reason and change nothing
    before = box.as_array()
    bad = admin_client.post(reverse("review:fix_box", args=[box.pk]), {**fixed, "length": -1})
    assert bad.status_code == 400 and b"positive" in bad.content
    bad = admin_client.post(reverse("review:fix_box", args=[box.pk]), {**fixed, "class_name": "Unicorn"},
                            HTTP_ACCEPT="application/json")
    assert bad.status_code == 400 and "ontology" in bad.json()["error"]
    box.refresh_from_db()
    np.testing.assert_array_equal(box.as_array(), before)

    new = {"x": 30.0, "y": 2.0, "z": -1.0, "length": 4.0, "width": 1.8, "height": 1.5, "yaw": 0.0}
    res = admin_client.post(reverse("review:add_box", args=[task.pk]), {**new, "frame": 5, "class_name": "Car"})
    assert res.status_code == 302
    added = ConsensusBox.objects.get(report=report, source=ConsensusBox.Source.REVIEWER, frame__index=5)
    assert added.accepted and added.agreement == 0.0 and added.x == 30.0
    assert admin_client.post(reverse("review:add_box", args=[task.pk]), {**new, "frame": 40,
                                                                          "class_name": "Car"}).status_code == 400

    res = admin_client.post(reverse("review:finish", args=[task.pk]))
    assert res.status_code == 302
    task.refresh_from_db()
    report.refresh_from_db()
    assert task.status == AnnotationTask.Status.REVIEWED and report.data["review"]["by"] == "admin"
    assert len(report.data["review_log"]) >= 5
    # the page shows the decisions
    html = admin_client.get(reverse("review:task", args=[task.pk]), {"frame": 3}).content.decode()
    assert "Review finished by admin" in html and "(reviewer)" in html


def test_decisions_on_an_old_report_are_refused(admin_client, reviewed):
    old = ConsensusBox.objects.filter(report=reviewed["report"]).first()
    from tasks.models import Box

    b = Box.objects.filter(assignment=reviewed["assignments"]["bob"]).first()
    Box.objects.filter(pk=b.pk).update(x=b.x + 0.5)
    run_task_qa(reviewed["task"].pk)  # a newer report
    res = admin_client.post(reverse("review:accept_box", args=[old.pk]))
    assert res.status_code == 400
    old.refresh_from_db()
    assert not old.accepted


def test_project_report_page_and_downloads(admin_client, reviewed):
    project = reviewed["task"].scene.project
    url = reverse("review:project_report", args=[project.pk])
    html = admin_client.get(url).content.decode()
    assert "Table 1" in html and html.count("<svg") == 2 and "carl" in html
    data = admin_client.get(url, {"format": "json"}).json()
    assert data["workers"][-1]["label"] == "carl"
    csv_text = admin_client.get(url, {"format": "csv", "table": "workers"}).content.decode()
    assert csv_text.splitlines()[0].startswith("rank,worker")
    scene = reviewed["scene"]
    assert admin_client.get(url, {"scene": scene.pk, "format": "json"}).json()["scene"] == scene.name
    assert admin_client.get(url, {"format": "pdf"}).status_code == 400


def test_run_qa_button(admin_client, qa_scene):
    task = qa_scene["task"]
    res = admin_client.post(reverse("review:run_qa", args=[task.pk]), HTTP_ACCEPT="application/json")
    assert res.status_code == 200 and QAReport.objects.filter(task=task).count() == 1
    res = admin_client.post(reverse("review:run_qa", args=[task.pk]), HTTP_ACCEPT="application/json")
    assert res.json()["skipped"]


def test_qa_admin_lists_render(admin_client, reviewed):
    for model in ("qareport", "consensusbox"):
        assert admin_client.get(reverse(f"admin:tasks_{model}_changelist")).status_code == 200
    res = admin_client.get(reverse("admin:tasks_qareport_change", args=[reviewed["report"].pk]))
    assert res.status_code == 200
    url = reverse("admin:tasks_qareport_changelist")
    admin_client.post(url, {"action": "accept_majority", "_selected_action": [reviewed["report"].pk]})
    assert ConsensusBox.objects.filter(accepted=True).count() == sum(
        c["in_result"] for c in reviewed["report"].data["clusters"])


# --- the page in a real browser --------------------------------------------------------------------


@pytest.mark.browser
@pytest.mark.django_db(transaction=True)
def test_review_page_draws_the_frame_in_chromium(reviewed, live_server, admin_user, client, tmp_path):
    chromium = "/usr/bin/chromium"
    if not os.path.exists(chromium):
        from tests.conftest import IN_CI

        if IN_CI:
            pytest.fail("Chromium not installed -- required under CI=true")
        pytest.skip("Chromium not installed (Debian package chromium)")
    from playwright.sync_api import sync_playwright

    client.force_login(admin_user)
    cookie = client.cookies["sessionid"].value
    task = reviewed["task"]
    n_consensus = ConsensusBox.objects.filter(report=reviewed["report"], frame__index=3).count()
    n_workers = sum(1 for w in reviewed["subs"].values() for b in w if b[0] == 3)
    n_points = reviewed["frames"][3].point_count
    box = ConsensusBox.objects.filter(report=reviewed["report"], frame__index=3).order_by("cluster").first()
    with sync_playwright() as pw:  # no database access in here: Playwright runs an event loop
        browser = pw.chromium.launch(executable_path=chromium, args=[
            "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", "--no-first-run"])
        try:
            context = browser.new_context(viewport={"width": 1600, "height": 1200})
            context.add_cookies([{"name": "sessionid", "value": cookie, "url": live_server.url}])
            page = context.new_page()
            errors = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(f"{live_server.url}{reverse('review:task', args=[task.pk])}?frame=3")
            page.wait_for_function("document.body.dataset.reviewReady !== undefined", timeout=60000)
            assert page.evaluate("document.body.dataset.reviewReady") == "1", errors
            viewer = page.locator("#review-viewer")
            assert int(viewer.get_attribute("data-drawn-consensus")) == n_consensus
            assert int(viewer.get_attribute("data-drawn-workers")) == n_workers
            assert int(viewer.get_attribute("data-points")) == n_points
            assert int(viewer.get_attribute("data-drawn-points")) > 1000
            # clicking a consensus box selects its row
            sx, sy = page.evaluate(f"window.saneReview.toScreen({box.x}, {box.y})")
            page.locator("#review-bev").click(position={"x": sx, "y": sy})
            assert page.locator(f'#consensus-table tr[data-box-id="{box.pk}"]').get_attribute("class").count("selected")
            shots = os.environ.get("SANE_SCREENSHOT_DIR") or str(tmp_path)
            os.makedirs(shots, exist_ok=True)
            page.screenshot(path=os.path.join(shots, "review-task.png"), full_page=True)
            # accept the consensus from the page
            page.click("#accept-majority")
            page.wait_for_load_state()
            assert "consensus box(es) accepted" in page.content()
            fixed_to = _fix_by_dragging(page, box)
        finally:
            browser.close()
    in_result = [c["in_result"] for c in QAReport.objects.get(task=task).data["clusters"]]
    assert ConsensusBox.objects.filter(accepted=True).count() == sum(in_result) + (not in_result[box.cluster])
    fixed = ConsensusBox.objects.get(pk=box.pk)
    assert fixed.source == ConsensusBox.Source.REVIEWER and fixed.accepted
    np.testing.assert_allclose(fixed.as_array(), fixed_to, atol=1e-4)
    assert json.dumps(errors) == "[]"


def _fix_by_dragging(page, box) -> list[float]:
    """Drag the selected box, turn it by its handle, put it back, take a worker's box, move it, save."""
    page.wait_for_function("document.body.dataset.reviewReady !== undefined", timeout=60000)

    def screen(x, y):
        canvas = page.locator("#review-bev").bounding_box()
        border = page.evaluate("[document.getElementById('review-bev').clientLeft, "
                               "document.getElementById('review-bev').clientTop]")
        sx, sy = page.evaluate(f"window.saneReview.toScreen({x}, {y})")
        return canvas["x"] + border[0] + sx, canvas["y"] + border[1] + sy

    def drag(a, b):
        page.mouse.move(*a)
        page.mouse.down()
        page.mouse.move(*b, steps=5)
        page.mouse.up()

    form = page.locator(f'form.fix-form[data-box-id="{box.pk}"]')
    value = lambda name: float(form.locator(f'input[name="{name}"]').input_value())  # noqa: E731
    draft = lambda: page.evaluate("window.saneReview.state.edit && window.saneReview.state.edit.box")  # noqa: E731
    page.mouse.click(*screen(box.x, box.y))
    assert page.evaluate("window.saneReview.state.selected") == box.pk
    centre = screen(box.x, box.y)
    assert page.evaluate(f"document.elementFromPoint({centre[0]}, {centre[1]}).id") == "review-bev"  # no jump
    scale = page.evaluate("window.saneReview.state.view.scale")

    # drag: 30 px to the right on screen is 30 / scale metres to the right of the car (-y)
    drag(centre, (centre[0] + 30, centre[1]))
    assert value("y") == pytest.approx(box.y - 30 / scale, abs=0.02)
    assert value("x") == pytest.approx(box.x, abs=0.02) and value("length") == pytest.approx(box.length, abs=1e-4)
    assert form.locator("xpath=ancestor::details").get_attribute("open") is not None

    # the round handle turns it: drag the handle a quarter turn to the left
    moved = draft()
    reach = moved[3] / 2 + 0.8  # the handle stands 0.8 m ahead of the box's front
    handle = screen(moved[0] + reach * np.cos(moved[6]), moved[1] + reach * np.sin(moved[6]))
    target = screen(moved[0] + reach * np.cos(moved[6] + np.pi / 2), moved[1] + reach * np.sin(moved[6] + np.pi / 2))
    drag(handle, target)
    turned = np.arctan2(np.sin(moved[6] + np.pi / 2), np.cos(moved[6] + np.pi / 2))
    assert np.cos(value("yaw") - turned) > np.cos(0.02)
    assert value("y") == pytest.approx(moved[1], abs=1e-3)  # turned in place

    # Esc puts the box back as it was
    page.keyboard.press("Escape")
    assert draft() is None and value("y") == pytest.approx(box.y, abs=1e-4)

    # Shift+click on a worker's box takes that box
    worker_box = page.evaluate("window.saneReview.state.data.workers.flatMap((w) => w.boxes)"
                               f".find((b) => b.cluster === {box.cluster})")
    page.keyboard.down("Shift")
    page.mouse.click(*screen(*worker_box["box"][:2]))
    page.keyboard.up("Shift")
    taken = draft()
    workers = page.evaluate("window.saneReview.state.data.workers.flatMap((w) => w.boxes.map((b) => b.box))")
    assert any(np.allclose(taken, w, atol=1e-6) for w in workers)
    assert value("x") == pytest.approx(taken[0], abs=1e-4)

    # move it a little and save the fix
    at = screen(taken[0], taken[1])
    drag(at, (at[0], at[1] - 20))  # 20 px up the screen is forward (+x)
    final = [value(name) for name in ("x", "y", "z", "length", "width", "height", "yaw")]
    assert final[0] == pytest.approx(taken[0] + 20 / scale, abs=0.02)
    form.locator('button[type="submit"]').click()
    page.wait_for_load_state()
    assert f"box {box.pk} fixed" in page.content()
    return final
