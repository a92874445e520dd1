"""One-click annotation: click one point of an object, get its 3D box (SAnE's headline tool).

``build_context`` once per frame (segmentation, ground model, foreground index), then
``one_click(context, click_xyz, params)`` per click. ``image_click(context, camera, u, v)``
boxes what a camera pixel shows (``seed_from_ray`` turns its ray into the click).
``fit_box_to_points`` and ``estimate_height`` serve the UI's "re-fit" and "estimate height" on a
box the user moved; ``refit_keep_better`` is the re-fit the UI calls, which keeps the box as it was
when the re-fit would not fit the object's points better (``sane.oneclick.compare.better_fit``).
"""

from sane.oneclick.click import NO_OBJECT, OneClickResult, one_click
from sane.oneclick.compare import FitChoice, better_fit
from sane.oneclick.context import FrameContext, RangeImage, build_context
from sane.oneclick.fit import guess_class
from sane.oneclick.image_click import NO_POINTS_ON_RAY, image_click, seed_from_ray
from sane.oneclick.lshape import RectFit, fit_rectangle
from sane.oneclick.params import SIZE_PRIORS, OneClickParams, SizePrior
from sane.oneclick.refit import Refit, estimate_height, fit_box_to_points, refit_keep_better

__all__ = [
    "NO_OBJECT",
    "NO_POINTS_ON_RAY",
    "SIZE_PRIORS",
    "FitChoice",
    "FrameContext",
    "OneClickParams",
    "OneClickResult",
    "RangeImage",
    "RectFit",
    "Refit",
    "SizePrior",
    "better_fit",
    "build_context",
    "estimate_height",
    "fit_box_to_points",
    "fit_rectangle",
    "guess_class",
    "image_click",
    "one_click",
    "refit_keep_better",
    "seed_from_ray",
]
