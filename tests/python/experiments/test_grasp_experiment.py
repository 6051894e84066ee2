"""Experiment B's bookkeeping: the Wilson interval against closed forms and scipy, tasks per
(object, placement), the summary and its table on made-up records, the mesh objects, and one real
grasp through the command."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from gpis_grasp.cli import main
from gpis_grasp.experiments import grasp_experiment as ge
from gpis_grasp.scene import placement_grid

Z95 = 1.959963984540054  # the standard normal's 0.975 quantile, as scipy uses it


def test_wilson_interval_at_the_ends_has_a_closed_form() -> None:
    # k = 0: [0, z^2 / (n + z^2)]; k = n: [n / (n + z^2), 1]
    lo, hi = ge.wilson_interval(0, 10)
    assert lo == pytest.approx(0.0, abs=1e-15)
    assert hi == pytest.approx(1.96**2 / (10 + 1.96**2), rel=1e-12)
    lo, hi = ge.wilson_interval(10, 10)
    assert lo == pytest.approx(10 / (10 + 1.96**2), rel=1e-12)
    assert hi == pytest.approx(1.0, abs=1e-15)
    # half the trials: symmetric about 1/2
    lo, hi = ge.wilson_interval(5, 10)
    assert lo + hi == pytest.approx(1.0, rel=1e-12)
    assert (lo, hi) == pytest.approx((0.23659, 0.76341), abs=1e-5)
    assert ge.wilson_interval(0, 0) == (0.0, 1.0)  # no trials: nothing known


@pytest.mark.parametrize(("k", "n"), [(0, 10), (10, 10), (5, 10), (1, 3), (27, 27), (73, 81)])
def test_wilson_interval_equals_scipys(k: int, n: int) -> None:
    from scipy.stats import binomtest

    ref = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    np.testing.assert_allclose(ge.wilson_interval(k, n, z=Z95), (ref.low, ref.high), atol=1e-12)


def test_make_tasks_one_per_object_and_placement() -> None:
    placements = placement_grid(2, 1, yaws=(0.0, 0.6))
    tasks = ge.make_tasks(("ball", "box"), placements, "primitive", noise=False)
    assert [t.key for t in tasks] == [
        f"primitive/{o}/{k:03d}" for o in ("ball", "box") for k in range(4)
    ]
    assert tasks[5].params == {
        "object": "box",
        "x": placements[1].x,
        "y": placements[1].y,
        "yaw": 0.6,
        "mode": "primitive",
        "noise": False,
    }
    assert "mesh_dir" not in tasks[0].params and "attempts" not in tasks[0].params
    assert (
        ge.make_tasks(("box",), placements[:1], "gpis", True, attempts=2)[0].params["attempts"] == 2
    )
    assert (
        ge.make_tasks(("cone",), placements[:1], "gpis", True, "/m")[0].params["mesh_dir"] == "/m"
    )


def _row(
    obj: str,
    success: bool,
    t: float | None,
    touches: int,
    sim: float | None,
    perceived: float | None = 0.65,
) -> dict:
    return {
        "mode": "gpis",
        "object": obj,
        "success": success,
        "time_to_grasp": t,
        "touches_used": touches,
        "similarity_perceived": perceived,
        "similarity_final": sim,
        "iou_final": None if sim is None else sim + 0.05,
    }


RECORDS = [
    {"key": "a", "rows": [_row("can", True, 1.0, 3, 0.8)]},
    # grasped at the second attempt
    {
        "key": "b",
        "rows": [
            {
                **_row("can", True, 3.0, 5, 0.6, perceived=0.75),
                "first_attempt_success": False,
                "attempts": 2,
            }
        ],
    },
    {"key": "c", "rows": [_row("can", False, None, 9, None)]},
    {"key": "d", "rows": [_row("ball", True, 2.0, 2, 0.9)]},
    {"key": "e", "rows": [{**_row("ball", True, 2.5, 4, 0.7), "mode": "primitive"}]},
]


def test_summarise_counts_and_takes_medians_of_what_was_measured() -> None:
    table = ge.summarise(RECORDS)
    assert [(t["mode"], t["object"]) for t in table] == [
        ("gpis", "ball"),
        ("gpis", "can"),
        ("primitive", "ball"),
    ]
    can = table[1]
    assert (can["n"], can["successes"]) == (3, 2)
    assert can["rate"] == pytest.approx(2 / 3)
    assert (can["wilson_lo"], can["wilson_hi"]) == ge.wilson_interval(2, 3)
    # rows without the attempts' fields (one attempt) count their success as the first's
    assert can["first_attempt_successes"] == 1
    assert table[0]["first_attempt_successes"] == 1
    assert can["time_to_grasp_median"] == 2.0  # of the successful grasps only
    assert can["touches_median"] == 5.0  # of every grasp, the failed one's 9 too
    assert can["similarity_final_median"] == pytest.approx(0.7)  # None left out
    assert can["similarity_perceived_median"] == pytest.approx(0.65)  # of all three
    assert can["iou_final_median"] == pytest.approx(0.75)
    # final above perceived in one of the two grasps that have both
    assert can["touch_improved"] == pytest.approx(0.5)
    assert table[0]["n"] == 1 and table[0]["time_to_grasp_median"] == 2.0


def test_format_table_one_line_per_mode_and_object() -> None:
    lines = ge.format_table(ge.summarise(RECORDS)).splitlines()
    assert len(lines) == 2 + 3
    assert lines[0].startswith("| mode | object | n | success | 95% Wilson |")
    assert lines[0].count("|") == lines[1].count("|") == lines[3].count("|")
    lo, hi = ge.wilson_interval(2, 3)
    assert lines[3] == (
        f"| gpis | can | 3 | 2/3 (67%) | [{100 * lo:.0f}%, {100 * hi:.0f}%] | 1 | 2.00 | 5 "
        "| 0.65 / 0.70 | 0.75 | 50% |"
    )


def test_mesh_objects_are_written_and_read_back(tmp_path: Path) -> None:
    objs = ge.mesh_objects(tmp_path)
    assert sorted(objs) == ["capsule", "cone", "hexprism"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["capsule.stl", "cone.obj", "hexprism.stl"]
    # heights as made: the capsule's cylinder plus two caps, the cone, the prism
    assert objs["capsule"].height == pytest.approx(0.07 + 2 * 0.032, abs=1e-6)
    assert objs["cone"].height == pytest.approx(0.11, abs=1e-6)
    assert objs["hexprism"].height == pytest.approx(0.1, abs=1e-6)
    # centred at the centre of mass, so the body frame is the mesh's
    for o in objs.values():
        assert o.mass == 0.12
        assert np.abs(o.vertices.mean(axis=0)[:2]).max() < 1e-3


def test_one_grasp_through_the_command(tmp_path: Path, capsys) -> None:
    argv = [
        "grasp-experiment",
        "--out",
        str(tmp_path),
        "--mode",
        "primitive",
        "--objects",
        "ball",
        "--nx",
        "1",
        "--ny",
        "1",
        "--yaws",
        "0",
        "--workers",
        "0",
        "--seed",
        "7",
    ]
    assert main(argv) == 0
    (record,) = [
        json.loads(x) for x in (tmp_path / "results-primitive.jsonl").read_text().splitlines()
    ][1:]
    (row,) = record["rows"]
    assert row["object"] == "ball" and row["mode"] == "primitive"
    assert (row["failure"] is None) == bool(row["success"])  # why it failed, if it did
    assert (row["x"], row["y"], row["yaw"]) == (0.5, 0.0, 0.0)
    # JSON without NaN: what a grasp never measured is null
    assert all(v is None or not isinstance(v, float) or math.isfinite(v) for v in row.values())
    (t,) = json.loads((tmp_path / "table-primitive.json").read_text())
    assert t["n"] == 1 and t["successes"] == int(row["success"])
    md = (tmp_path / "table-primitive.md").read_text()
    assert md.strip() in capsys.readouterr().out
    assert md.splitlines()[2].startswith("| primitive | ball | 1 |")
    first = md
    assert main(argv + ["--resume"]) == 0  # nothing left to run: the same table
    assert (tmp_path / "table-primitive.md").read_text() == first


def test_random_placements_cover_the_range_and_sizes_spread() -> None:
    placements, scales = ge.random_placements(200, 2011, 0.15)
    x = np.array([p.x for p in placements])
    y = np.array([p.y for p in placements])
    yaw = np.array([p.yaw for p in placements])
    assert 0.43 <= x.min() and x.max() <= 0.57 and -0.13 <= y.min() and y.max() <= 0.13
    assert yaw.min() >= 0 and yaw.max() < 2 * np.pi and yaw.max() - yaw.min() > 5.0
    assert 0.85 <= min(scales) and max(scales) <= 1.15 and np.std(scales) > 0.05
    again, _ = ge.random_placements(200, 2011, 0.15)
    assert again == placements  # drawn from the seed alone
    assert ge.random_placements(5, 2011)[1] == [1.0] * 5


def test_scaled_objects_grow_in_every_direction_and_weigh_by_volume() -> None:
    from gpis_grasp.objects import OBJECTS, Placement, scaled

    pl = Placement(0.5, 0.0)
    for name, obj in OBJECTS.items():
        big = scaled(name, 1.1)
        lo, hi = obj.bounds(pl, 0.0)
        blo, bhi = big.bounds(pl, 0.0)
        np.testing.assert_allclose(bhi - blo, 1.1 * (hi - lo), rtol=1e-12)
        assert big.mass == pytest.approx(obj.mass * 1.1**3)
    with pytest.raises(ValueError, match="factor must be positive"):
        scaled("ball", 0.0)
    tasks = ge.make_tasks(("ball",), [pl, pl], "gpis", True, None, [1.0, 1.1])
    assert "scale" not in tasks[0].params and tasks[1].params["scale"] == 1.1


def test_the_command_runs_on_a_running_scheduler_as_in_this_process(tmp_path: Path) -> None:
    from distributed import LocalCluster

    argv = ["grasp-experiment", "--mode", "primitive", "--objects", "ball", "--nx", "1"]
    argv += ["--ny", "1", "--yaws", "0.6", "--seed", "7"]
    assert main(argv + ["--out", str(tmp_path / "here"), "--workers", "0"]) == 0
    with LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0"
    ) as cluster:
        out = tmp_path / "there"
        argv_there = argv + ["--out", str(out), "--scheduler", cluster.scheduler_address]
        assert main(argv_there + ["--workers", "0"]) == 0
        assert cluster.scheduler.task_prefixes  # the grasp ran there, not in this process

    def rows(d: Path) -> list[dict]:
        lines = (d / "results-primitive.jsonl").read_text().splitlines()[1:]
        return [
            {k: v for k, v in json.loads(x)["rows"][0].items() if k != "wall_time"} for x in lines
        ]

    assert rows(out) == rows(tmp_path / "here")
