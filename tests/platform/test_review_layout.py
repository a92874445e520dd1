"""The review page at 1440 x 900 (and 1024 x 700, 1920 x 1080): the box-fix form wraps inside the panel
with "save fix" on screen, the Workers table and the unaccept buttons are not cut off (issue 17)."""

from __future__ import annotations

import os

import pytest
from django.urls import reverse

from tasks.actions.qa import accept_boxes, run_task_qa
from tasks.models import ConsensusBox, QAReport
from tests.platform.fixtures import media_dir  # noqa: F401
from tests.platform.test_qa import qa_scene  # noqa: F401

CHROMIUM = "/usr/bin/chromium"


def inside(inner: dict, outer: dict, slack: float = 1.0) -> bool:
    return (inner["x"] >= outer["x"] - slack and inner["x"] + inner["width"] <= outer["x"] + outer["width"] + slack
            and inner["width"] > 0)


@pytest.mark.browser
@pytest.mark.django_db(transaction=True)
@pytest.mark.parametrize("size", [(1440, 900), (1024, 700), (1920, 1080)])
def test_fix_form_workers_table_and_unaccept_fit_the_panel(qa_scene, live_server, admin_user, client, size,
                                                           tmp_path):
    if not os.path.exists(CHROMIUM):
        from tests.conftest import IN_CI

        if IN_CI:
            pytest.fail("Chromium not installed -- required under CI=true")
        pytest.skip("Chromium not installed (Debian package chromium)")
    from playwright.sync_api import sync_playwright

    task = qa_scene["task"]
    run_task_qa(task.pk)
    report = QAReport.objects.get(task=task)
    accept_boxes(report)
    box = ConsensusBox.objects.filter(report=report, frame__index=3, accepted=True).order_by("cluster").first()
    client.force_login(admin_user)
    cookie = client.cookies["sessionid"].value
    width, height = size
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=[
            "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", "--no-first-run"])
        try:
            context = browser.new_context(viewport={"width": width, "height": height})
            context.add_cookies([{"name": "sessionid", "value": cookie, "url": live_server.url}])
            page = context.new_page()
            page.goto(f"{live_server.url}{reverse('review:task', args=[task.pk])}?frame=3")
            page.wait_for_function("document.body.dataset.reviewReady !== undefined", timeout=60000)
            panel = page.locator(".review-boxes")
            assert page.evaluate("(() => { const p = document.querySelector('.review-boxes');"
                                 " return p.scrollWidth <= p.clientWidth + 1; })()"), "the panel scrolls sideways"
            assert page.evaluate("document.documentElement.scrollWidth") <= width
            box_of_panel = panel.bounding_box()
            assert box_of_panel["x"] + box_of_panel["width"] <= width + 1
            # every unaccept button and the whole Workers table are inside the panel
            buttons = page.locator("#consensus-table button", has_text="unaccept")
            assert buttons.count() >= 1
            for k in range(buttons.count()):
                assert inside(buttons.nth(k).bounding_box(), box_of_panel)
            assert inside(page.locator("#worker-table").bounding_box(), box_of_panel)
            for cell in page.locator("#worker-table th").all():
                assert inside(cell.bounding_box(), box_of_panel)
            # no fix form until a box is selected; then it wraps inside the panel, "save fix" on screen
            form = page.locator(f'form.fix-form[data-box-id="{box.pk}"]')
            assert not form.is_visible()
            page.evaluate(f"window.saneReview.select({box.pk})")
            assert form.is_visible()
            save = form.locator('button[type="submit"]')
            save.scroll_into_view_if_needed()
            assert inside(save.bounding_box(), box_of_panel) and save.bounding_box()["x"] < width
            assert inside(form.locator('input[name="x"]').bounding_box(), box_of_panel)
            assert inside(form.locator('input[name="yaw"]').bounding_box(), box_of_panel)
            rows = page.evaluate(f"[...document.querySelectorAll('form.fix-form[data-box-id=\"{box.pk}\"] label')]"
                                 ".map((l) => l.getBoundingClientRect().top)")
            assert len(set(round(t) for t in rows)) >= 2 or width >= 1920  # it wraps where the panel is narrow
            shots = os.environ.get("SANE_SCREENSHOT_DIR") or str(tmp_path)
            os.makedirs(shots, exist_ok=True)
            page.screenshot(path=os.path.join(shots, f"review-fix-{width}x{height}.png"))
        finally:
            browser.close()
