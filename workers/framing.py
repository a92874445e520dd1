"""Who may frame our pages: MTurk's worker sites for MTurk pages, nobody for everything else.

Django's XFrameOptionsMiddleware sends ``X-Frame-Options: DENY``; MTurk pages are exempt from it and
send ``Content-Security-Policy: frame-ancestors`` naming only the MTurk worker sites instead.
"""

from __future__ import annotations

from workers import conf


def allow_mturk_frame(response):
    response.xframe_options_exempt = True
    response["Content-Security-Policy"] = "frame-ancestors " + " ".join(conf.mturk_worker_origins())
    return response


def deny_frame(response):
    response["Content-Security-Policy"] = "frame-ancestors 'none'"
    return response


def is_mturk_assignment(assignment) -> bool:
    crowd = getattr(assignment, "crowd", None)  # None for staff assignments (no crowd row)
    return crowd is not None and crowd.publication.backend == "mturk"


def frame_for_assignment(response, assignment):
    """For the annotation page: frameable by MTurk only when the assignment came from an MTurk HIT."""
    return allow_mturk_frame(response) if is_mturk_assignment(assignment) else response
