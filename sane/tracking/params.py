"""Every knob of guided tracking in one dataclass, with the defaults the benchmark was tuned with.

The paper publishes neither its padding nor its strides; the values below were chosen with the
tracking benchmark (``sane/bench/tracking.py``) on the KITTI tracking sample and, as a check
that they generalise, on seeded synthetic streets (``sane.synthetic``): whole-rule settings, never
per frame or per object.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from sane.errors import InputError


@dataclass
class TrackingParams:
    """Parameters of the motion model, the greedy search, backtracking and refinement.

    Lengths are metres, angles radians, times seconds.
    """

    # --- motion model (a constant-velocity Kalman filter per track) ---------------------------
    dt: float = 0.1
    """Frame period (s) used when observations carry no timestamps (KITTI: 10 Hz)."""
    yaw_rate: bool = True
    """Also estimate a yaw rate, so turning vehicles keep turning (KITTI: chained iou_5 0.83 ->
    0.87). Its process noise ``yaw_accel_std`` keeps the jitter of annotated yaws from being
    extrapolated far."""
    init_velocity_std: float = 10.0
    """Prior std of the velocity of a track seen once (m/s): large, the first box says nothing."""
    init_yaw_rate_std: float = 1.0
    """Prior std of the yaw rate of a track seen once (rad/s)."""
    accel_std: float = 2.0
    """White-noise acceleration (m/s^2) of the process model: how fast speed may change."""
    yaw_accel_std: float = 1.0
    """Same for the yaw rate (rad/s^2) when ``yaw_rate`` is on; for yaw itself (rad/sqrt(s))."""
    size_std: float = 0.01
    """Process noise of the size (m/sqrt(s)): sizes of one object barely change."""
    meas_pos_std: float = 0.05
    """Measurement noise of an annotated box's position (m): small, annotated boxes are the truth
    we follow."""
    meas_yaw_std: float = 0.05
    """Measurement noise of an annotated box's yaw (rad)."""
    meas_size_std: float = 0.02
    """Measurement noise of an annotated box's size (m)."""
    proposal_std: float = 0.2
    """Position std to give a tracker proposal fed back as history without confirmation (m):
    such boxes are weaker evidence than annotated ones, so the filter stays open to the points."""
    max_history: int = 10
    """Only the latest observations of a track feed its filter (older motion is stale)."""

    # --- greedy search (Algorithm 2) ----------------------------------------------------------
    padding: float = 1.0
    """Half-width (m) of the candidate grid around the prediction (the paper's s_p)."""
    adaptive_padding: bool = True
    """Shrink the padding to ``padding_sigmas`` x the predicted position std of the filter (never
    below ``min_padding``): a track with a known velocity needs a smaller search window."""
    padding_sigmas: float = 3.0
    """Position stds the adaptive padding spans."""
    min_padding: float = 0.3
    """Smallest adaptive padding (m)."""
    stride: float = 0.1
    """Distance (m) between neighbouring candidates (the grid has 2*round(padding/stride)+1 per axis,
    the paper's s_num = 2*padding/stride)."""
    max_steps_per_axis: int = 10
    """Caps the grid at (2*max_steps+1)^2 candidates: large paddings get a coarser stride."""
    yaw_offsets: tuple[float, ...] = ()
    """Extra yaw offsets (rad) tried at every grid position besides 0 (e.g. (-0.05, 0.05))."""
    max_depth: int = 8
    """Recursion limit of the search (each level recentres the grid on the best candidate)."""
    min_points: int = 5
    """Fewer points than this in the best candidate: keep the motion prediction."""
    ground_margin: float = 0.25
    """Points lower than the box bottom + this margin (m) are treated as ground and ignored."""
    local_ground: bool = True
    """Estimate the ground height under each box from the crop (a low percentile of z near the
    box) and use ``max(box bottom, local ground) + ground_margin`` as the floor."""
    dist_tolerance: float = float("inf")
    """A candidate with the same count replaces the current one only if it brings the points
    this much closer to the edges on average (m). Infinite by default: as in the paper, the box
    moves only when the count improves (the tie-break picks among the best counts); sliding over
    a plateau of equal counts pulled small objects (pedestrians) off their centre."""

    front_gap_tolerance: float = 0.5
    """Metres a box may go on in front of its points toward the sensor (its *front gap*, see
    ``search``) before that counts against it, after the count and before the edge distance: a
    reference box is a little looser than the surface, a box pushed toward the sensor past the
    visible face is not. Infinite turns the cue off (the paper's search)."""

    # --- backtracking (Algorithm 3) -----------------------------------------------------------
    backtrack_step: float = 0.05
    """The recorded search path is resampled at this spacing (m), so backing off is fine-grained."""
    overlap_area: float = 1e-3
    """Two boxes overlap when their rotated BEV intersection exceeds this area (m^2)."""

    # --- refinement (Algorithm 2 again, much smaller padding) ---------------------------------
    refine: bool = True
    """Run the refinement pass after the search and backtracking."""
    refine_padding: float = 0.2
    """Half-width (m) of the refinement's candidate grid."""
    refine_stride: float = 0.025
    """Distance (m) between the refinement's candidates: fine enough to put a face on its points;
    17 x 17 candidates."""

    # --- blend with the prediction --------------------------------------------------------
    search_std: float = 0.08
    """How far a searched position may be from the object (m), read as a measurement std: the
    final centre is the Kalman blend of prediction and search (0 disables the blend)."""

    search_spread: bool = False
    """The search's measurement std along and across a vehicle's box (``heading_min_length`` long
    or more) is at least how far it could slide there and hold about as many points (its plateau,
    ``SearchResult.spread``): a far, sparse or end-on box its faces do not pin keeps the prediction
    along the axis they leave open. Off by default: it helps where the history is exact and hurts
    where it is a worker's. With the reference boxes as history (``sane.bench tracking``) guided
    iou_1 / iou_5 went 0.950 / 0.891 -> 0.960 / 0.905 on aiMotive and 0.915 / 0.870 -> 0.917 / 0.875
    on KITTI tracking; with the simulated annotator's accepted boxes as history (``sane.bench
    effort``, KITTI tracking) guided needed 1.093 actions per object instead of 1.047 and full 1.233
    instead of 1.093: the filter's prediction is only as sure as the boxes it was given
    (``meas_pos_std``), and a worker's box at the 0.7 target is less sure than that."""

    interpolation_search_std: float = 0.15
    """``search_std`` (m) for boxes filled between two keyframes (``sane.tracking.interpolate``): that
    path is pinned at both ends by confirmed boxes, so it is trusted more than a one-sided
    prediction (KITTI tracking, keyframes every 2 / 5 / 10 frames: 0.08 gave filled mean IoU
    0.953 / 0.939 / 0.922, 0.15 gives 0.962 / 0.950 / 0.929)."""

    # --- heading re-estimation (sane.tracking.heading) ---------------------------------------
    heading: bool = True
    """Re-fit the heading on the tracked points at every guided step (the L-shape criterion in a
    window around the predicted yaw); off: the motion model's yaw is kept."""
    heading_max_turn: float = 0.2
    """Half-width of the yaw window around the prediction (rad): how far a rigid object may turn
    between two frames beyond what the motion model expects."""
    heading_step: float = 0.01
    """Step (rad) of the yaw candidates in that window."""
    heading_margin: float = 0.3
    """The points fitted: inside the searched box enlarged by this (m) in length and width."""
    heading_min_points: int = 40
    """Fewer points than this in the fitted region: no re-fit, the predicted yaw is kept."""
    heading_max_points: int = 1500
    """The fit scores at most this many of them (thinned evenly)."""
    heading_min_elongation: float = 1.6
    """Length over width a box needs for a re-fit (see the next)."""
    heading_min_length: float = 2.5
    """Only boxes at least this long (m) and this much longer than wide have faces that tell a
    heading: vehicles. A pedestrian has no faces, and a rider on a bike is no rectangle (the fit
    turned KITTI's cyclists away from their heading)."""
    heading_min_contrast: float = 0.03
    """The best candidate's score must beat the window's worst by this share, else the fit is
    flat and refused."""
    heading_std: float = 0.03
    """How far a fitted heading may be from the object's (rad), read as a measurement std: the
    final yaw is the Kalman blend of predicted and fitted yaw."""
    heading_travel_std: float = 0.1
    """The direction of travel of a moving track read as a measurement of its yaw (rad; 0: off):
    drift and the filter's lag in turns. Turns the riders and pedestrians whose points tell no
    heading."""
    heading_chord_frames: int = 5
    """The direction of travel is the chord from the track's observation this many frames back
    to the searched centre (the filter's velocity lags in a turn), when that chord is at least
    ``heading_min_chord`` long; else the filter's velocity."""
    heading_min_chord: float = 1.0
    """Shortest chord (m) that gives the direction of travel."""
    heading_min_speed: float = 2.0
    """Speed (m/s, world frame) from which the direction of travel decides which end is the front."""

    # --- size --------------------------------------------------------------------------------
    rigid_size: bool = True
    """Carried boxes keep exactly the size they were given (a rigid object does not change size);
    off: the filter's running estimate."""

    height_follows_points: bool = True
    """A carried vehicle's top (a box at least ``heading_min_length`` long) rises to its points
    when they reach above it (``sane.tracking.height``; motion and guided, never copy; only up: a
    frame that shows less of an object says nothing of its height; a person's top is a head, not a
    roof). Off: the height is exactly the one given."""
    height_gap: float = 0.3
    """A vertical gap wider than this (m) between points over the footprint ends the object's body
    (the roof and a branch above it are apart) ..."""
    height_gap_per_metre: float = 0.0105
    """... or wider than this times the range (m per metre; scan lines lie 0.007 m per metre apart)."""
    height_max_rise: float = 0.5
    """The top rises by at most this (m) on one frame: a box much too low is the worker's to fix."""
    height_tolerance: float = 0.02
    """A rise smaller than this (m) is no rise (the points' own jitter)."""

    # --- carry to the end (sane.tracking.carry) ---------------------------------------------
    stop_min_points: int = 10
    """Fewer points than this in a carried box: the object has left (or is hidden) and the carry
    stops."""
    stop_max_range: float = 80.0
    """A carried box farther than this from the sensor (m) is out of range: the carry stops."""
    stop_count_ratio: float = 0.2
    """The fit is unsure when the box holds fewer points than this share of the track's median
    count over its recent frames (an occlusion, or the box slid onto something else)."""
    stop_max_shift: float = 1.5
    """The fit is unsure when the search moved the box more than this (m) from the prediction."""

    def __post_init__(self):
        positive = ("dt", "stride", "refine_stride", "backtrack_step", "padding_sigmas", "heading_step",
                    "heading_std", "heading_max_points")
        for name in positive:
            if not float(getattr(self, name)) > 0:
                raise InputError(f"tracking params: {name} must be > 0, got {getattr(self, name)}")
        non_negative = (
            "padding", "min_padding", "refine_padding", "search_std", "overlap_area", "accel_std",
            "yaw_accel_std", "size_std", "ground_margin", "min_points", "heading_max_turn", "heading_margin",
            "heading_min_points", "heading_min_elongation", "heading_min_length", "heading_min_contrast",
            "heading_min_speed", "heading_travel_std", "heading_min_chord", "stop_min_points",
            "stop_max_range", "stop_count_ratio", "stop_max_shift", "interpolation_search_std",
            "height_gap", "height_gap_per_metre", "height_max_rise", "height_tolerance",
        )
        for name in non_negative:
            if float(getattr(self, name)) < 0:
                raise InputError(f"tracking params: {name} must be >= 0, got {getattr(self, name)}")
        for name in ("meas_pos_std", "meas_yaw_std", "meas_size_std", "proposal_std",
                     "init_velocity_std", "init_yaw_rate_std"):
            if not float(getattr(self, name)) > 0:
                raise InputError(f"tracking params: {name} must be > 0, got {getattr(self, name)}")
        self.yaw_offsets = tuple(float(y) for y in self.yaw_offsets)

    def replace(self, **changes) -> TrackingParams:
        """A copy with some fields changed."""
        return replace(self, **changes)
