"""The scene's sensor profile as the admin shows it: a short table a project manager reads at a glance."""

from __future__ import annotations

from django.utils.html import format_html, format_html_join

from tasks.actions.sensor import scene_sensor


def _deg(value) -> str:
    return "?" if value is None else f"{value:+.1f}°"


def profile_rows(scene) -> list[tuple[str, str]]:
    """(what, value) rows of the scene's profile; empty when it has none the assists can use."""
    p = scene_sensor(scene)
    if p is None:
        return []
    rows = [("beams", f"{p.beams} rings" if p.beams else "unknown (no ring structure seen)")]
    rows.append(("vertical field of view", f"{_deg(p.elevation_top_deg)} to {_deg(p.elevation_bottom_deg)}"))
    if p.ring_spacing_deg:
        rows.append(("ring spacing", f"{p.ring_spacing_deg:.2f}° typical, {p.ring_step_min_deg:.2f}° to "
                                     f"{p.ring_step_max_deg:.2f}° ({p.ring_pattern})"))
    rows.append(("several scanners merged", "likely: " + p.notes[0] if p.merged and p.notes else
                 "likely" if p.merged else "no sign of it"))
    rows.append(("horizontal field of view", "360° (a full turn)" if p.full_turn else
                 f"{p.azimuth_coverage_deg:.0f}° sector, {p.azimuth_start_deg:+.0f}° to {p.azimuth_end_deg:+.0f}°"))
    rows.append(("mounting height", "unknown (too little road near the sensor)" if p.mounting_height is None
                 else f"{p.mounting_height:.2f} m above the road (road tilt {p.ground_tilt_deg:.1f}°)"))
    rows.append(("range", f"median {p.range_p50:.0f} m, 95 % within {p.range_p95:.0f} m, farthest {p.range_max:.0f} m"))
    rows.append(("intensity", f"{p.intensity_scale} scale: {p.intensity_min:g} to {p.intensity_max:g}, median "
                              f"{p.intensity_p50:g}, step {p.intensity_step:g}"))
    rows.append(("points per frame", f"{p.points_per_frame:,} (from {p.points_min:,} to {p.points_max:,}; "
                                     f"{p.frames} frame(s) measured)"))
    return rows


def profile_html(scene):
    """The profile as an HTML table, or a line saying how to measure it."""
    rows = profile_rows(scene)
    if not rows:
        return format_html("{}", "not measured: run the action \"Measure the sensor profile\" "
                                 "(or manage.py measure_sensors)")
    body = format_html_join("", '<tr><th scope="row">{}</th><td>{}</td></tr>', rows)
    return format_html('<table class="sensor-profile">{}</table>', body)
