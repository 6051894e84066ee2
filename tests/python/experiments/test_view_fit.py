"""The view-fit harness: a row per object and placement, with and without the taper."""

from __future__ import annotations

import csv

import pytest
from gpis_grasp.experiments import view_fit


def test_view_fit_writes_a_row_per_placement_and_tapers_the_cone(tmp_path, capsys):
    assert (
        view_fit.main(["--objects", "cone,can", "--placements", "1", "--out", str(tmp_path)]) == 0
    )
    with open(tmp_path / "rows.csv") as fh:
        rows = {r["object"]: r for r in csv.DictReader(fh)}
    assert sorted(rows) == ["can", "cone"]
    cone, can = rows["cone"], rows["can"]
    assert float(cone["taper"]) < -0.3 and float(cone["cost_ratio"]) <= 0.8
    assert float(cone["similarity"]) > float(cone["similarity_untapered"])
    # the can keeps the untapered fit: the same similarity both ways
    assert float(can["taper"]) == 0.0 and float(can["cost_ratio"]) > 0.8
    assert can["similarity"] == can["similarity_untapered"]
    out = capsys.readouterr().out
    assert "cone" in out and "tapered at 1 of 1" in out


@pytest.mark.parametrize(
    ("argv", "message"),
    [(["--objects", "teapot"], "--objects"), (["--placements", "0"], "--placements")],
)
def test_view_fit_refuses_bad_arguments(tmp_path, argv, message):
    with pytest.raises(SystemExit, match=message):
        view_fit.main([*argv, "--out", str(tmp_path)])
