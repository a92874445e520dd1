"""What the work announces, for apps that build on it (the crowd) to receive.

The work never imports those apps: they connect receivers in their ``AppConfig.ready``. Each signal
is sent with ``send_robust`` where a receiver's failure must not undo the work's own write (it is
logged and reported instead).

- ``assignment_submitted(assignment)``: the assignment is stored as submitted. A receiver may return a
  dict that tells the annotation page what happens next (completion code, a form to post); the submit
  answer carries those dicts merged under ``"crowd"``.
- ``qa_report_stored(report)``: a new QA report of ``report.task`` is stored (consensus boxes, scores
  on the task's assignments). Sent after the report's transaction.
- ``annotation_page(response, assignment)``: the annotation page for ``assignment`` is about to be
  sent; a receiver may change its headers (who may frame it).
"""

from __future__ import annotations

from django.dispatch import Signal

assignment_submitted = Signal()
qa_report_stored = Signal()
annotation_page = Signal()
