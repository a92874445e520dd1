"""A crowd worker's first hour with the annotation tool (issue 17), in headless Chromium against a
live server (KITTI sequence 0006 where the shared data is, else a synthetic street):

- the bytes transferred before the first frame renders (three.js goes out gzip-compressed: see
  sane_platform/devstatic.py for the development servers, WhiteNoise in production), and the
  first-render time, unthrottled and on a 20 Mbit/s line; printed as one JSON line;
- at 1024×700, 1440×900 and 1920×1080 the toolbar is one row inside the viewport, the hint line is
  not cut off, and the help's Start button is in sight without scrolling;
- the dialogs (help, settings, submit, "Thank you") take the focus on their primary button, keep it
  (Tab cycles inside), close on Esc and give the focus back; no key reaches the tool behind them;
- the proposals, one by one from the keyboard (J highlights, Enter accepts), and the guard that hides
  a proposal with no points of an object in it (the empty ring around the ego car);
- the staff link, signed out, says why it asks for a sign-in.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from sane.boxes import points_in_box
from tasks.actions.frames import load_frame_points
from tasks.models import AnnotationTask, Box, Proposal
from tests.browser.test_annotation_tool import crowd_assignment, open_tool, state, wait_saved

pytestmark = [pytest.mark.browser, pytest.mark.django_db(transaction=True)]

FIRST_RENDER_MAX_BYTES = 1_200_000
SIZES = [(1024, 700), (1440, 900), (1920, 1080)]

# Bytes and timings of the page up to its first rendered frame, from the browser's resource timing:
# the document and every response that had ended by then (transferSize: headers and the body as sent).
MEASURE = """() => {
  const fr = saneTool.metrics.first_render_ms;
  const nav = performance.getEntriesByType('navigation')[0];
  const before = performance.getEntriesByType('resource').filter((e) => e.responseEnd <= fr);
  const three = before.find((e) => e.name.endsWith('/three.core.js'));
  return { first_render_ms: Math.round(fr), bytes: nav.transferSize + before.reduce((s, e) => s + e.transferSize, 0),
           requests: before.length + 1, three_core_sent: three ? three.encodedBodySize : null,
           three_core_size: three ? three.decodedBodySize : null };
}"""


def _task(tool_scene, end=None, precompute_frames=()):
    from tasks.actions import precompute

    frames = tool_scene.scene.frames.count()
    task = AnnotationTask.objects.create(scene=tool_scene.scene, frame_start=0,
                                         frame_end=min(frames - 1, 4) if end is None else end)
    for i in precompute_frames:
        precompute.precompute_frame(tool_scene.scene.frames.get(index=i).pk, precompute.model_version())
    return task


def _link(live_server, assignment):
    from workers.links import annotation_path

    return live_server.url + annotation_path(assignment)


def _focused(page) -> str:
    return page.evaluate("document.activeElement ? document.activeElement.id : ''")


def _inside(page, selector) -> bool:
    """The element is wholly inside the viewport, and it is what shows at its own centre (not covered)."""
    where = page.evaluate("""(sel) => {
        const el = document.querySelector(sel);
        const r = el.getBoundingClientRect();
        const hit = document.elementFromPoint(r.left + r.width / 2, r.top + r.height / 2);
        return {rect: [r.left, r.top, r.right, r.bottom], view: [innerWidth, innerHeight],
                shown: !!hit && (hit === el || el.contains(hit)), hit: hit ? hit.outerHTML.slice(0, 80) : null};
    }""", selector)
    left, top, right, bottom = where["rect"]
    ok = right > left and bottom > top and left >= 0 and top >= 0 and right <= where["view"][0] + 0.5 \
        and bottom <= where["view"][1] + 0.5 and where["shown"]
    if not ok:
        print("outside or covered:", selector, where)

    return ok


# --- bytes before the first render ---------------------------------------------------------------


def test_bytes_before_first_render(chromium, live_server, tool_scene):
    assignment = crowd_assignment(_task(tool_scene, end=min(11, tool_scene.scene.frames.count() - 1)), "bytes")
    url = _link(live_server, assignment)
    runs = {"local": [], "20mbit": []}
    for name, line in [("local", None), ("20mbit", (20e6 / 8, 20))] * 2:
        context = chromium.new_context(viewport={"width": 1440, "height": 900})  # a fresh cache each time
        page = context.new_page()
        if line:
            cdp = context.new_cdp_session(page)
            cdp.send("Network.enable")
            cdp.send("Network.emulateNetworkConditions", {"offline": False, "latency": line[1],
                                                          "downloadThroughput": line[0], "uploadThroughput": line[0]})
        page.goto(url)
        page.wait_for_function("window.saneTool && window.saneTool.metrics.first_render_ms !== null", timeout=90_000)
        runs[name].append(page.evaluate(MEASURE))
        context.close()
    first = runs["local"][0]
    print("first_render:", json.dumps({
        "bytes": first["bytes"], "requests": first["requests"], "three_core_sent": first["three_core_sent"],
        "first_render_ms": {k: sorted(r["first_render_ms"] for r in v) for k, v in runs.items()}}))
    assert all(r["bytes"] <= FIRST_RENDER_MAX_BYTES for v in runs.values() for r in v), runs
    # three.js is sent compressed (1.47 MB as npm ships three.core.js)
    assert first["three_core_sent"] and first["three_core_sent"] < first["three_core_size"] / 3, first


# --- layout ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("size", SIZES, ids=[f"{w}x{h}" for w, h in SIZES])
def test_controls_inside_the_viewport(chromium, live_server, tool_scene, size):
    width, height = size
    assignment = crowd_assignment(_task(tool_scene, precompute_frames=[0]), f"layout-{width}")
    context = chromium.new_context(viewport={"width": width, "height": height})
    errors: list[str] = []
    page = open_tool(context, _link(live_server, assignment), errors)
    # the help of the first visit: its Start button in sight, without scrolling
    assert page.locator("#help").is_visible()
    assert _inside(page, "#help-close")
    page.keyboard.press("Escape")
    page.wait_for_function("saneTool.state().proposals.length > 0", timeout=30_000)
    page.keyboard.press("j")
    page.keyboard.press("Enter")  # a box selected: the longest hint line
    page.wait_for_function("saneTool.state().selected !== null")
    # the toolbar is one row, every control of it inside the viewport and uncovered
    bar = page.locator(".topbar").bounding_box()
    assert bar["height"] <= 52, bar
    ids = page.evaluate("[...document.querySelectorAll('#toolbar button, #toolbar .save-status')]"
                        ".filter((el) => el.offsetParent !== null).map((el) => el.id || el.dataset.mode)")
    assert len(ids) >= 9
    for key in ids:
        selector = f"[data-mode='{key}']" if key in ("select", "oneclick", "draw") else f"#{key}"
        assert _inside(page, selector), (size, key)
    # ... also while it saves (the status then took the busy line's place, over the mode buttons)
    page.evaluate("saneTool.app.session.showSaveStatus({pending: 3, running: true})")
    assert _inside(page, "#save-status"), size
    page.evaluate("saneTool.app.session.showSaveStatus(saneTool.app.sync.status())")
    rects = page.evaluate("[...document.querySelectorAll('#toolbar button')].filter((el) => el.offsetParent !== null)"
                          ".map((el) => el.getBoundingClientRect()).map((r) => [r.left, r.right])")
    rects.sort()
    assert all(a[1] <= b[0] + 0.5 for a, b in zip(rects, rects[1:], strict=False)), rects  # no overlaps
    # the hint line: all of it shows (two lines at most), inside the viewport
    hint = page.evaluate("""(() => {
        const el = document.getElementById('hint-line'), r = el.getBoundingClientRect();
        return {text: el.textContent, cut: el.scrollHeight > el.clientHeight + 1 || el.scrollWidth > el.clientWidth + 1,
                bottom: r.bottom, lines: Math.round(el.clientHeight / 16)}; })()""")
    assert not hint["cut"] and hint["bottom"] <= height + 0.5, hint
    assert "Del delete" in hint["text"] and "? all keys" in hint["text"]
    # the header names the frame as the chips do
    chip = page.locator("#frame-chips li.current").inner_text().replace("✓", "").strip()
    assert page.locator("#frame-label").inner_text().startswith(f"Frame {chip} ")
    # the sidebar's buttons (the selected box's, the proposals', the carry ones) fit its width
    for sel in ("#btn-size-track", "#btn-interpolate", "#btn-delete", "#btn-next-proposal", "#btn-carry-end"):
        page.locator(sel).scroll_into_view_if_needed()
        assert _inside(page, sel), (size, sel)
    # the help opened again: Start still in sight
    page.keyboard.press("?")
    assert _inside(page, "#help-close")
    context.close()
    assert not errors, errors


# --- dialogs ---------------------------------------------------------------------------------------


def _tab_stays_inside(page, overlay, presses=6):
    for key in ["Tab"] * presses + ["Shift+Tab"] * 3:
        page.keyboard.press(key)
        assert page.evaluate("(id) => document.getElementById(id).contains(document.activeElement)", overlay), key


def test_dialogs_take_keep_and_give_back_the_focus(chromium, live_server, tool_scene):
    assignment = crowd_assignment(_task(tool_scene, end=0), "dialogs")
    context = chromium.new_context(viewport={"width": 1024, "height": 700})
    errors: list[str] = []
    page = open_tool(context, _link(live_server, assignment), errors)

    # the help of the first visit: focus on Start, held inside, keys don't reach the tool, Esc closes
    assert _focused(page) == "help-close"
    _tab_stays_inside(page, "help")
    for key in ("b", "c", "ArrowRight", "Delete", "Shift+P"):
        page.keyboard.press(key)
    assert state(page)["mode"] == "select" and page.locator("#help").is_visible()
    page.keyboard.press("Escape")
    assert not page.locator("#help").is_visible()
    # opened from its button, the help gives the focus back to that button
    page.locator("#btn-help").click()
    assert _focused(page) == "help-close"
    page.keyboard.press("Escape")
    assert _focused(page) == "btn-help" and not page.locator("#help").is_visible()

    # settings (O): focus on Done, Esc closes it, also from inside one of its inputs
    page.keyboard.press("o")
    assert _focused(page) == "settings-close"
    _tab_stays_inside(page, "settings", presses=10)
    page.locator("#set-size").focus()
    page.keyboard.press("Escape")
    assert not page.locator("#settings").is_visible()

    # submit (Ctrl+Enter, every frame visited): focus on Submit; Tab cycles its two buttons
    page.locator("#btn-submit").click()
    assert page.locator("#submit").is_visible() and _focused(page) == "submit-confirm"
    page.keyboard.press("Tab")
    assert _focused(page) == "submit-cancel"
    page.keyboard.press("Tab")
    assert _focused(page) == "submit-confirm"
    page.keyboard.press("Shift+Tab")
    assert _focused(page) == "submit-cancel"
    page.keyboard.press("v")
    page.keyboard.press("b")
    assert state(page)["mode"] == "select"
    page.keyboard.press("Escape")
    assert not page.locator("#submit").is_visible() and _focused(page) == "btn-submit"
    # the toolbar behind an open dialog takes no focus
    page.keyboard.press("Control+Enter")
    assert page.evaluate("document.querySelector('.topbar').inert && document.getElementById('tool').inert")
    # Enter on the focused Submit submits; the "Thank you" dialog takes the focus and the keys
    page.keyboard.press("Enter")
    page.wait_for_function("!document.getElementById('done').hidden", timeout=30_000)
    assert page.evaluate("document.getElementById('done').contains(document.activeElement) "
                         "&& document.activeElement.classList.contains('primary')")
    _tab_stays_inside(page, "done")
    page.keyboard.press("b")
    page.keyboard.press("?")
    assert state(page)["mode"] == "select" and not page.locator("#help").is_visible()
    page.keyboard.press("Escape")
    assert not page.locator("#done").is_visible()
    assert not page.evaluate("document.querySelector('.topbar').inert")
    context.close()
    assert not errors, errors


# --- proposals -------------------------------------------------------------------------------------


def test_keyboard_only_accepts_a_single_proposal(chromium, live_server, tool_scene):
    assignment = crowd_assignment(_task(tool_scene, precompute_frames=[0]), "keys")
    context = chromium.new_context(viewport={"width": 1440, "height": 900})
    errors: list[str] = []
    page = open_tool(context, _link(live_server, assignment), errors)
    page.keyboard.press("Escape")
    page.wait_for_function("saneTool.state().proposals.length > 1", timeout=30_000)
    shown = state(page)["proposals"]
    assert "J proposals" in page.locator("#hint-line").inner_text()
    # J highlights the nearest, J again the next, Shift+J back
    page.keyboard.press("j")
    assert state(page)["highlightedProposal"] == shown[0]["id"]
    assert "Enter accept" in page.locator("#hint-line").inner_text()
    page.keyboard.press("j")
    assert state(page)["highlightedProposal"] == shown[1]["id"]
    page.keyboard.press("Shift+J")
    assert state(page)["highlightedProposal"] == shown[0]["id"]
    # Enter accepts that one only
    page.keyboard.press("Enter")
    (box,) = state(page)["boxes"]
    assert box["source"] == "proposal" and box["uid"] == state(page)["selected"]
    np.testing.assert_allclose(box["box"], shown[0]["box"], atol=1e-6)
    assert [p["id"] for p in state(page)["proposals"]] == [p["id"] for p in shown[1:]]
    wait_saved(page)
    (row,) = Box.objects.filter(assignment=assignment, deleted=False)
    assert row.source == "proposal" and str(row.uid) == box["uid"]
    # J goes on to the next one; undo takes the accepted one back (one step)
    page.keyboard.press("j")
    assert state(page)["highlightedProposal"] == shown[1]["id"] and state(page)["selected"] is None
    page.keyboard.press("Control+z")
    assert not state(page)["boxes"]
    context.close()
    assert not errors, errors


def test_a_proposal_without_object_points_is_not_shown(chromium, live_server, tool_scene):
    """One in the empty ring around the ego car (nothing but ground under it), one over the ego car
    itself: the server scores them as likely, with many points, yet the page does not show them."""
    task = _task(tool_scene, precompute_frames=[0])
    frame = tool_scene.scene.frames.get(index=0)
    points = load_frame_points(frame)[:, :3].astype(np.float64)
    real = Proposal.objects.filter(frame=frame).order_by("-score").first()
    ground = float(np.percentile(points[np.hypot(points[:, 0], points[:, 1]) < 12, 2], 10))

    def ring_box():  # a 5.1 m box beside the ego car with no point above the ground
        for y in (3.0, -3.0, 3.4, -3.4):
            for x in (0.0, 1.0, -1.0, 2.0):
                b = np.array([x, y, ground + 0.75, 5.1, 1.9, 1.5, 0.0])
                inside = points_in_box(points, b) & (points[:, 2] > b[2] - b[5] / 2 + 0.3)
                if inside.sum() == 0:
                    return b
        pytest.skip("no empty spot beside the ego car on this frame")

    fakes = {}
    for ordinal, b in ((900, ring_box()), (901, np.array([0.3, 0.0, ground + 0.9, 4.5, 1.8, 1.6, 0.0]))):
        p = Proposal.objects.create(frame=frame, kind="auto", ordinal=ordinal, class_name="Car", score=1.0,
                                    point_count=500, model_name=real.model_name, model_version=real.model_version,
                                    **dict(zip(Proposal.GEOMETRY_FIELDS, map(float, b), strict=True)))
        fakes[p.pk] = b
    assignment = crowd_assignment(task, "ring")
    context = chromium.new_context(viewport={"width": 1440, "height": 900})
    errors: list[str] = []
    page = open_tool(context, _link(live_server, assignment), errors)
    page.keyboard.press("Escape")
    page.wait_for_function("saneTool.state().proposals.length > 0", timeout=30_000)
    shown = {p["id"] for p in state(page)["proposals"]}
    assert not shown & set(fakes)
    served = page.evaluate("saneTool.app.proposals.byFrame.get(0).map((p) => p.id)")
    assert set(fakes) <= set(served)  # the server sent them; the page left them out
    context.close()
    assert not errors, errors


# --- the staff link --------------------------------------------------------------------------------


def test_staff_link_signed_out_says_why(chromium, live_server, tool_scene):
    from django.contrib.auth import get_user_model

    from tasks.models import Assignment

    lead = get_user_model().objects.create_user("lead", password="a-long-password-1", is_staff=True)
    assignment = Assignment.objects.create(task=_task(tool_scene, end=0), user=lead)
    context = chromium.new_context(viewport={"width": 1024, "height": 700})
    page = context.new_page()
    page.goto(f"{live_server.url}/annotate/assignment/{assignment.pk}/")
    assert "/admin/login/" in page.url and f"next=/annotate/assignment/{assignment.pk}/" in page.url
    text = page.locator("body").inner_text()
    assert f"staff link of assignment {assignment.pk}" in text and "staff must sign in" in text
    assert "start link" in text
    context.close()
