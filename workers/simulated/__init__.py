"""The simulated crowd: programs that take assignments through the same links and API as a browser.

``python manage.py simulate_annotators`` (``simulate``) starts N simulated workers on a project. A
worker is a browser without a screen: it enrols through the built-in start link of each open
publication (``browser``), loads the tool's page for its capability, then works through the
annotation API exactly as ``static/annotate/`` does (``session``, ``tool``). It gets from the API
only what any worker gets. Its eyes are the reference boxes, read from the database with the
profile's perception noise (``eyes``); what it does with each object is decided by the engine's
policy, ``sane.effort.policy.annotate_object``, run literally, with the API giving the assists.

A session in HTTP calls and events:

====================================  =====================================================
the worker                            the request (and the events it queues for ``sync/``)
====================================  =====================================================
opens the start link, presses Start   GET + POST /crowd/start/<slug>/ (pid, CSRF) -> 302
loads the tool                        GET /annotate/<signed>/ (sane-config: id, capability)
the tool starts                       GET <api>, [PATCH settings/ tracker], GET boxes/?deleted=1
shows a frame                         GET frames/<i>/points, event frame_view, GET proposals/
→ to the next frame                   POST frames/<i>/track/ (all live boxes, the tracker);
                                      creates (source tracked); action carry (one)
draws a box                           create (manual); action draw
one-click                             POST frames/<i>/oneclick/; create (one_click); action click
accepts a proposal                    create (proposal); action accept
a nudge key / a drag                  update {box}; action key {op} / drag {mode, view}
a class key                           update {class_name}; action class
deletes a stale carried box           update {deleted}; action key {op: delete}
finishes                              event hidden; POST submit/
====================================  =====================================================

All box writes and events go as ``POST sync/`` batches (``{ops, events}``), each carrying the
``X-Sane-Capability`` header; nothing else is ever sent.

**The clock.** Every write and event carries ``client_time`` from the worker's simulated clock,
advanced by each Step's modelled seconds (``sane.effort.costs``), so the platform's time per object
(``tasks.timing``) and Table 2 measure the modelled time, not the program's speed. The server clamps
client times to "now", so each worker's clock starts ``PAST_HOURS`` (48 h) before the run and stays
in the past (a warning says when it would not). The server stamps its own records (``oneclick``,
``track``, ``submit`` events) at the real time of the request, which lies after the whole simulated
session: the session therefore ends with a ``hidden`` event (the tab put away), after which the
timeline counts nothing until the next event; the gaps between those real-time records (about the
program's own run time, each capped at 30 s) still count.

Deterministic for a given seed: the same objects, steps, boxes and events (the ids and absolute
times differ from run to run).
"""

from workers.simulated.client import ApiError, HttpClient, SimulationError
from workers.simulated.crowd import PAST_HOURS, Summary, participant_id, simulate

__all__ = ["PAST_HOURS", "ApiError", "HttpClient", "SimulationError", "Summary", "participant_id", "simulate"]
