"""A reviewer's first hour with the review pages (issue 26), in headless Chromium against a live server,
on the demo's situation: a task published to the built-in crowd, three crowd workers (named as
``simulate_annotators`` names them) and the staff assignment ``demo_setup`` opens for the admin, left
open (KITTI sequence 0006 where the shared data is, else a synthetic street):

- QA starts by itself when the crowd's three submissions are in: the staff assignment does not hold
  it up, nobody presses Run QA;
- before QA the task's page draws the boxes submitted so far, one colour per worker, and the workers'
  toggle hides and shows them; the page says whom QA waits for;
- at 1280 x 800 and 1440 x 900 the per-box and worker tables fit the panel: no cell cut, the accept
  buttons in view, each worker column headed by its own name and assignment id;
- the QA report's table captions are readable on the dark page (contrast of at least 4.5).
"""

from __future__ import annotations

import numpy as np
import pytest
from django.urls import reverse

from tasks import qa
from tasks.actions.annotation.submit import submit
from tasks.actions.qa import accept_boxes, fix_box, run_task_qa
from tasks.management.commands.demo_setup import staff_annotation_link
from tasks.models import AnnotationTask, Assignment, Box, QAReport, ReferenceBox
from tests.platform.test_qa import CARELESS, GOOD, simulate
from workers.actions.enrolment import start_builtin
from workers.actions.publishing import publish_project
from workers.models import Publication, Worker

pytestmark = [pytest.mark.browser, pytest.mark.django_db(transaction=True)]

SIZES = [(1280, 800), (1440, 900)]
PROFILES = (GOOD, GOOD, CARELESS)


def _demo_task(tool_scene, admin_user) -> dict:
    """The demo's situation: one task (frames 0-4, gold frames 0 and 2) published to the built-in crowd
    for three workers, the admin's own assignment on it (``demo_setup``'s, open), and three crowd workers
    who took their assignment through the start link and drew their boxes (not submitted yet)."""
    scene = tool_scene.scene
    end = min(scene.frames.count() - 1, 4)
    task = AnnotationTask.objects.create(scene=scene, frame_start=0, frame_end=end, gold_frames=[0, 2],
                                         assignments_wanted=3, status=AnnotationTask.Status.PUBLISHED)
    assert staff_annotation_link(scene.project, create=True)  # the demo's staff link: an open assignment
    staff = Assignment.objects.get(task=task, user=admin_user)
    assert publish_project(scene.project, "builtin", tasks=[task]).published
    pub = Publication.objects.get(task=task, backend="builtin")
    frames = {f.index: f for f in scene.frames.filter(index__lte=end)}
    refs: dict = {i: [] for i in frames}
    for r in ReferenceBox.objects.filter(frame__in=frames.values()).select_related("frame").order_by("frame__index",
                                                                                                     "pk"):
        refs[r.frame.index].append((r.track_id, r.class_name, r.as_array()))
    rng = np.random.default_rng(26)
    crowd = []
    for k, profile in enumerate(PROFILES):
        worker = Worker.objects.create(backend="builtin", external_id=f"sim-{scene.project_id}-s0-w{k}")
        a = start_builtin(pub, worker)
        for f, tid, cls, box in simulate(refs, profile, rng, offset=100 * (k + 1)):
            Box.objects.create(assignment=a, frame=frames[f], track_id=tid, class_name=cls, source=Box.Source.MANUAL,
                               **Box.geometry_kwargs(box))
        Assignment.objects.filter(pk=a.pk).update(visited_frames=sorted(frames), status=Assignment.Status.IN_PROGRESS)
        a.refresh_from_db()
        crowd.append(a)
    return {"task": task, "staff": staff, "crowd": crowd, "pub": pub}


def _reviewer(chromium, live_server, client, admin_user, size=(1440, 900)):
    client.force_login(admin_user)
    context = chromium.new_context(viewport={"width": size[0], "height": size[1]})
    context.add_cookies([{"name": "sessionid", "value": client.cookies["sessionid"].value, "url": live_server.url}])
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    return context, page, errors


def _open_task(page, live_server, task, frame=0):
    page.goto(f"{live_server.url}{reverse('review:task', args=[task.pk])}?frame={frame}")
    page.wait_for_function("document.body.dataset.reviewReady !== undefined", timeout=60_000)
    assert page.evaluate("document.body.dataset.reviewReady") == "1"


def _gold_frame_with_boxes(task) -> int:
    """A gold frame on which the workers drew boxes (the reference is drawn there too)."""
    counts = {i: Box.objects.filter(assignment__task=task, frame__index=i, deleted=False).count()
              for i in task.gold_frames}
    return max(counts, key=lambda i: (counts[i], -i))


# --- 1. QA starts by itself ------------------------------------------------------------------------


def test_qa_starts_by_itself_beside_an_open_staff_assignment(chromium, live_server, tool_scene, admin_user, client):
    demo = _demo_task(tool_scene, admin_user)
    task = demo["task"]
    for a in demo["crowd"]:
        submit(a)  # what the tool's Submit does: the submission's signal is what starts QA
    assert Assignment.objects.get(pk=demo["staff"].pk).status == Assignment.Status.ASSIGNED  # still open
    context, page, errors = _reviewer(chromium, live_server, client, admin_user)
    page.goto(f"{live_server.url}{reverse('review:index')}")
    row = page.locator(f'tr[data-task="{task.pk}"]')
    assert row.get_attribute("data-qa") == "report", row.inner_text()
    _open_task(page, live_server, task, _gold_frame_with_boxes(task))
    assert page.locator("#qa-state").count() == 0  # no "QA pending", no partial report
    assert page.locator("#consensus-table tr[data-box-id]").count() > 0
    assert page.locator("#worker-table tbody tr").count() == 3
    context.close()
    report = QAReport.objects.get(task=task)
    assert report.data["coverage"]["partial"] is False and report.data["coverage"]["submitted"] == 3
    assert not errors, errors


# --- 2. the submitted boxes before QA ----------------------------------------------------------------


def test_before_qa_the_review_draws_the_submitted_boxes(chromium, live_server, tool_scene, admin_user, client,
                                                        screenshot_dir):
    demo = _demo_task(tool_scene, admin_user)
    task, (first, second, third) = demo["task"], demo["crowd"]
    submit(first)
    submit(second)  # the third is still at work: QA waits for it
    assert not QAReport.objects.filter(task=task).exists()
    frame = _gold_frame_with_boxes(task)
    expected = {a.pk: Box.objects.filter(assignment=a, frame__index=frame, deleted=False).count()
                for a in (first, second)}
    assert all(expected.values())
    context, page, errors = _reviewer(chromium, live_server, client, admin_user)
    _open_task(page, live_server, task, frame)
    viewer = page.locator("#review-viewer")
    assert int(viewer.get_attribute("data-drawn-workers")) == sum(expected.values())
    drawn = page.evaluate("window.saneReview.state.data.workers.map((w) => [w.assignment, w.boxes.length, w.colour])")
    assert {a: n for a, n, _ in drawn} == expected and len({c for *_, c in drawn}) == 2  # one colour each
    legend = page.locator(".review-legend .swatch[title*='assignment']").all_inner_texts()
    assert len(legend) == 2 and len(set(legend)) == 2, legend
    # the toggle hides them and shows them again
    toggle = page.locator("#show-workers")
    assert toggle.is_enabled() and toggle.is_checked()
    toggle.uncheck()
    assert int(viewer.get_attribute("data-drawn-workers")) == 0
    toggle.check()
    assert int(viewer.get_attribute("data-drawn-workers")) == sum(expected.values())
    # the page says whom QA waits for: the third crowd worker, not the admin's own assignment
    waits = page.locator("#qa-waits")
    assert "QA waits for it" in waits.locator(f'tr[data-assignment="{third.pk}"]').inner_text()
    assert "not waited for" in waits.locator(f'tr[data-assignment="{demo["staff"].pk}"]').inner_text()
    assert f"#{third.pk}" in page.locator("#qa-state strong").inner_text()
    page.screenshot(path=str(screenshot_dir / "review-before-qa.png"), full_page=True)
    context.close()
    assert not errors, errors


# --- 3. the tables fit ---------------------------------------------------------------------------------

# every cell of the review's tables whose content is wider than the cell (cut), and where the tables and
# the buttons are against the panel (its visible box) and the viewport
MEASURE = """() => {
  const panel = document.querySelector('.review-boxes'), pr = panel.getBoundingClientRect();
  const cut = [...document.querySelectorAll('#consensus-table tr:not(.fix-row) > *, #worker-table tr > *')]
    .filter((c) => c.offsetParent !== null && c.scrollWidth > c.clientWidth + 1)
    .map((c) => `${c.closest('table').id}: ${c.textContent.trim().slice(0, 30)} (${c.scrollWidth} > ${c.clientWidth})`);
  const right = (sel) => document.querySelector(sel).getBoundingClientRect().right;
  return {cut, panelScrolls: panel.scrollWidth > panel.clientWidth + 1, panelRight: pr.left + panel.clientWidth,
          tables: [right('#consensus-table'), right('#worker-table')], view: innerWidth,
          headers: [...document.querySelectorAll('#consensus-table th.worker-col')].map((th) => th.innerText.trim())};
}"""


@pytest.mark.parametrize("size", SIZES, ids=[f"{w}x{h}" for w, h in SIZES])
def test_tables_fit_with_distinct_worker_headers(chromium, live_server, tool_scene, admin_user, client, size,
                                                 screenshot_dir):
    demo = _demo_task(tool_scene, admin_user)
    task = demo["task"]
    for a in demo["crowd"]:
        submit(a)
    run_task_qa(task.pk)  # (a no-op where the submissions ran it)
    report = qa.latest_report(task)
    # the widest rows a reviewer makes: the majority accepted, one box fixed (a reviewer's), the rest open
    accept_boxes(report)
    frame = max(range(task.frame_start, task.frame_end + 1),
                key=lambda i: (report.boxes.filter(frame__index=i).count(), -i))
    fixed = report.boxes.filter(frame__index=frame).order_by("cluster").first()
    fix_box(fixed, list(fixed.as_array() + [0.1, 0, 0, 0, 0, 0, 0]), "Pedestrian")
    context, page, errors = _reviewer(chromium, live_server, client, admin_user, size)
    _open_task(page, live_server, task, frame)
    got = page.evaluate(MEASURE)
    page.screenshot(path=str(screenshot_dir / f"review-tables-{size[0]}x{size[1]}.png"))
    assert not got["cut"], got
    assert not got["panelScrolls"] and all(r <= got["panelRight"] + 1 for r in got["tables"]), got
    assert got["panelRight"] <= got["view"] + 0.5, got
    # one column per crowd worker, each headed by its own name and assignment id
    assert len(got["headers"]) == 3 and len(set(got["headers"])) == 3, got["headers"]
    for a in demo["crowd"]:
        assert any(h.endswith(f"#{a.pk}") and "sim-" in h for h in got["headers"]), got["headers"]
    # every accept button is in view once its row is: inside the panel and the viewport, not covered
    buttons = page.locator("#consensus-table td.row-actions button")
    assert buttons.count() > 0
    for k in range(buttons.count()):
        button = buttons.nth(k)
        button.scroll_into_view_if_needed()
        where = button.evaluate("""(b) => { const r = b.getBoundingClientRect();
            const p = b.closest('.review-boxes').getBoundingClientRect();
            const hit = document.elementFromPoint(r.left + r.width / 2, r.top + r.height / 2);
            return {r: [r.left, r.right], p: [p.left, p.left + b.closest('.review-boxes').clientWidth],
                    view: innerWidth, shown: hit === b || b.contains(hit)}; }""")
        assert where["p"][0] - 1 <= where["r"][0] and where["r"][1] <= min(where["p"][1], where["view"]) + 1, where
        assert where["shown"], where
    context.close()
    assert not errors, errors


# --- 4. the report's captions ----------------------------------------------------------------------------

CONTRAST = """() => {
  const rgb = (s) => s.match(/[\\d.]+/g).map(Number);
  const lin = (c) => { c /= 255; return c <= 0.03928 ? c / 12.92 : ((c + 0.055) / 1.055) ** 2.4; };
  const lum = ([r, g, b]) => 0.2126 * lin(r) + 0.7152 * lin(g) + 0.0722 * lin(b);  // WCAG's relative luminance
  // what is painted behind an element: the first ancestor (itself included) with a background, its table
  // excluded for a caption (a table's background is not drawn behind its caption)
  const behind = (el) => {
    for (let e = el; e; e = e.parentElement) {
      if (e !== el && e.tagName === 'TABLE' && el.tagName === 'CAPTION') continue;
      const c = rgb(getComputedStyle(e).backgroundColor);
      if (c.length < 4 || c[3] > 0) return c.slice(0, 3);
    }
    return [255, 255, 255];
  };
  return [...document.querySelectorAll('.qa-report caption')].map((c) => {
    const a = lum(rgb(getComputedStyle(c).color)), b = lum(behind(c));
    return {text: c.textContent.slice(0, 40), ratio: (Math.max(a, b) + 0.05) / (Math.min(a, b) + 0.05)};
  });
}"""


def test_report_captions_are_readable(chromium, live_server, tool_scene, admin_user, client, screenshot_dir):
    demo = _demo_task(tool_scene, admin_user)
    for a in demo["crowd"]:
        submit(a)
    context, page, errors = _reviewer(chromium, live_server, client, admin_user)
    page.goto(f"{live_server.url}{reverse('review:project_report', args=[demo['task'].scene.project_id])}")
    captions = page.evaluate(CONTRAST)
    assert len(captions) >= 3, captions
    assert all(c["ratio"] >= 4.5 for c in captions), captions
    page.screenshot(path=str(screenshot_dir / "review-report.png"), full_page=True)
    context.close()
    assert not errors, errors
