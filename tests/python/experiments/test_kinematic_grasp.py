"""Kinematic reach-and-grasp rollouts over the table grid: one case grasps the ball, the GPIS case
is seeded, a bad model is named, the success table and its legend, the command."""

from __future__ import annotations

from pathlib import Path

import gpis_grasp
import numpy as np
import pytest
from gpis_grasp.cli import main
from gpis_grasp.experiments.kinematic_grasp import format_table, run_case
from gpis_grasp.objects import OBJECTS
from gpis_grasp.scene import DEFAULT_PLACEMENT


@pytest.fixture(scope="module")
def robot() -> gpis_grasp.Robot:
    return gpis_grasp.load_default_robot()


def test_run_case_grasps_the_analytic_ball(robot: gpis_grasp.Robot) -> None:
    crit, log = run_case(robot, "ball", DEFAULT_PLACEMENT)
    assert crit["success"], crit
    assert 0.0 < crit["time_to_grasp"] < 6.0
    assert len(log["t"]) == 600  # the default: 6 s at 100 Hz
    # the tips' distance to the true surface in mm, from the last logged tip points: the ball
    # potential's smooth distance sqrt(|v|^2 + eps^2) - sqrt(R^2 + eps^2), eps its smoothing
    tips = np.asarray(log["points"])[-1, 1:4]
    ball = OBJECTS["ball"]
    eps = ball.potential(DEFAULT_PLACEMENT).smoothing
    r = np.linalg.norm(tips - ball.centre(DEFAULT_PLACEMENT), axis=1)
    expected = 1e3 * (np.sqrt(r**2 + eps**2) - np.hypot(ball.radius, eps))
    np.testing.assert_allclose(crit["tip_distance_mm"], expected, rtol=1e-9)
    assert np.abs(crit["tip_distance_mm"]).max() < 2.0


def test_run_case_gpis_is_seeded_and_a_bad_model_is_named(robot: gpis_grasp.Robot) -> None:
    a, _ = run_case(robot, "ball", DEFAULT_PLACEMENT, "gpis", points=60, steps=80, seed=3)
    b, _ = run_case(robot, "ball", DEFAULT_PLACEMENT, "gpis", points=60, steps=80, seed=3)
    c, _ = run_case(robot, "ball", DEFAULT_PLACEMENT, "gpis", points=60, steps=80, seed=4)
    np.testing.assert_array_equal(a["final_tip_f"], b["final_tip_f"])
    assert not np.array_equal(a["final_tip_f"], c["final_tip_f"])  # another fit, other noise
    with pytest.raises(ValueError, match="model is 'mesh', expected 'analytic' or 'gpis'"):
        run_case(robot, "ball", DEFAULT_PLACEMENT, "mesh")


def test_format_table_of_a_grasp_shows_its_numbers(robot: gpis_grasp.Robot) -> None:
    crit, _ = run_case(robot, "ball", DEFAULT_PLACEMENT)
    text = format_table(
        [{"object": "ball", "placement": DEFAULT_PLACEMENT, "model": "analytic", **crit}]
    )
    lines = text.splitlines()
    row = lines[2].split()
    assert row[:5] == ["ball", "analytic", "0.50", "+0.00", "yes"]
    assert float(row[5]) == pytest.approx(np.abs(crit["final_tip_f"]).max(), abs=1e-4)
    assert float(row[6]) == pytest.approx(crit["final_opposition"], abs=1e-3)
    assert [float(v) for v in row[7:10]] == pytest.approx(crit["tip_distance_mm"], abs=0.05)
    assert float(row[10]) == pytest.approx(crit["time_to_grasp"], abs=0.005)
    assert len(row) == 11  # no notes: every criterion held
    assert lines[3] == "analytic: 1 / 1 grasped"


def test_kinematic_grasp_table_explains_its_columns(robot: gpis_grasp.Robot) -> None:
    rows = []
    # 50 steps (0.5 s): too short to grasp, so the row shows a failure and an undefined t_grasp.
    for model in ("analytic", "gpis"):
        crit, _ = run_case(robot, "ball", DEFAULT_PLACEMENT, model, points=60, steps=50)
        rows.append({"object": "ball", "placement": DEFAULT_PLACEMENT, "model": model, **crit})
    assert not any(r["success"] for r in rows)
    assert all(np.isnan(r["time_to_grasp"]) for r in rows)
    text = format_table(rows)
    header = text.splitlines()[0]
    legend = text.split("\n\n", 1)[1]
    for column in ("model", "x", "y", "ok", "max|f_tip|", "opposition", "tip d (mm)", "t_grasp"):
        assert column in header
    for entry in ("model:", "x, y:", "ok:", "max|f_tip|:", "opposition:", "tip d (mm):"):
        assert entry in legend, entry
    assert "t_grasp:" in legend and "notes:" in legend
    assert "nan" not in text  # a rollout that never grasped shows "-", not nan
    assert all(len(line) <= 100 for line in legend.splitlines())


def test_cli_prints_the_success_table(capsys, tmp_path: Path) -> None:
    assert main(["kinematic-grasp", "--models", "analytic", "--figures", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "analytic: 27 / 27 grasped" in out
    # the figures of the default placement, one per object and model
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted(f"kinematic_grasp_{o}_analytic.png" for o in OBJECTS)
    assert all((tmp_path / n).stat().st_size > 10_000 for n in names)
