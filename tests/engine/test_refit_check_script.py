"""scripts/refit_check.py (the re-fit's check on real frames) runs end to end and reports per start
kind and group; here on a synthetic frame, so it runs without the shared data."""

from __future__ import annotations

import json

from sane.synthetic import scene_with_objects
from tests.scripts import load_script


def test_the_check_reports_start_refit_and_kept_per_group(monkeypatch, capsys):
    script = load_script("refit_check")
    scene = scene_with_objects([{"cls": "Car", "box": [12, 2, 0, 4.2, 1.8, 1.5, 0.3]},
                                {"cls": "Pedestrian", "box": [9, -4, 0, 0.8, 0.6, 1.75, 1.0]}])
    monkeypatch.setattr(script, "load_dataset", lambda folder: [scene])
    assert script.main(["--data", "synthetic", "--per-object", "2"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    rows = out["starts"]["perturbed"]
    assert set(rows) == {"vehicle", "Pedestrian"} and rows["vehicle"]["n"] == 2
    for row in rows.values():
        assert 0 <= row["iou_start"] <= 1 and 0 <= row["iou_kept"] <= 1 and 0 <= row["refit_kept_share"] <= 1
        assert row["iou_kept"] >= row["iou_start"] - 0.05  # on clean synthetic objects G never loses much
    assert "oneclick" in out["starts"]
