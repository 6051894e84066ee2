"""The main job: ``gpis-grasp demo`` writes its summary, figures and replay, says why a grasp
failed without printing what it never measured, and names bad input."""

from __future__ import annotations

import json
from pathlib import Path

from gpis_grasp.cli import main
from gpis_grasp.demo import outcome_lines, write_outputs


def test_demo_writes_summary_figures_and_replay(demo_dir: Path) -> None:
    s = json.loads((demo_dir / "summary.json").read_text())
    assert s["success"] is True
    assert s["failure"] is None  # the reason a grasp failed; None on success
    assert outcome_lines(s)[0] == "SUCCESS"
    for key in ("time_to_grasp", "touches_used", "similarity_final", "drift", "lift_height"):
        assert key in s
    for name in ("scene", "potential", "precisions", "palm_speed", "pressure"):
        png = demo_dir / f"{name}.png"
        assert png.stat().st_size > 10_000, name
    html = (demo_dir / "replay.html").read_text()
    assert "http://" not in html and "https://" not in html  # self-contained: nothing fetched
    assert '"frames"' in html


def test_demo_with_bad_input_says_what_is_wrong(tmp_path: Path, capsys) -> None:
    # argparse cannot see a NaN position: the command names it and exits 2, without a traceback
    assert main(["demo", "--out", str(tmp_path), "--x", "nan"]) == 2
    err = capsys.readouterr().err
    assert "gpis-grasp demo: error: GraspConfig.placement must be finite" in err
    assert not any(tmp_path.iterdir())  # nothing half-written


def test_a_failed_grasp_says_why_and_prints_no_nan(tmp_path: Path) -> None:
    from gpis_grasp.grasp import GraspConfig, ReachConfig, run_grasp

    # 0.3 s of reach is too short for any grasp: the run ends in the timeout, never lifts.
    cfg = GraspConfig(obj="ball", mode="primitive", seed=3, reach=ReachConfig(timeout=0.3))
    result = run_grasp(cfg)
    s = result.summary
    assert not s["success"] and not s["grasp_triggered"]
    outcome, numbers = outcome_lines(s)
    assert s["failure"] == "timeout before the grasp formed"
    assert outcome == "FAILED: timeout before the grasp formed"
    assert "nan" not in numbers.lower()
    assert "no grasp within 0.3 s" in numbers and "time to grasp" not in numbers
    assert "lift" not in numbers and "drift" not in numbers  # never measured
    files = write_outputs(result, tmp_path, f"failed: {outcome}")
    written = json.loads(files["summary"].read_text())
    assert written["success"] is False
    assert written["failure"] == s["failure"]
    for name in ("scene", "potential", "precisions", "palm_speed", "pressure"):
        assert files[name].stat().st_size > 10_000, name


def test_a_failed_lift_shows_the_limit_it_missed() -> None:
    # The numbers of a grasp that closed and lifted, then lost the object: the lift and the
    # drift are shown against the limits of the config, the hold's share of the drift too.
    from gpis_grasp.grasp import GraspConfig

    cfg = GraspConfig().describe()
    s = {
        "success": False,
        "failure": "dropped in the lift",
        "grasp_triggered": True,
        "time_to_grasp": 1.5,
        "time_to_first_touch": 1.4,
        "touches_used": 3,
        "lift_height": 0.012,
        "drift": 0.15,
        "hold_drift": 0.001,
        "similarity_perceived": 0.4,
        "similarity_final": float("nan"),
        "config": cfg,
    }
    outcome, numbers = outcome_lines(s)
    assert outcome == "FAILED: dropped in the lift"
    assert numbers == (
        f"time to grasp 1.50 s, touches used 3, "
        f"lift 0.012 m (needs >= {cfg['lift']['min_height']:g} m), "
        f"drift 0.1500 m (at most {cfg['lift']['max_drift']:g} m), of it in the hold 0.0010 m"
    )


def test_a_grasp_at_a_later_attempt_says_why_the_earlier_ones_failed() -> None:
    s = {
        "success": True,
        "failure": None,
        "grasp_triggered": True,
        "attempt_failures": ["timeout before the grasp formed", "dropped in the lift", None],
        "time_to_grasp": 21.5,
        "touches_used": 9,
    }
    outcome, numbers = outcome_lines(s)
    assert outcome == "SUCCESS"
    assert numbers == (
        "attempt 3 (earlier 1: timeout before the grasp formed; 2: dropped in the lift), "
        "time to grasp 21.50 s, touches used 9"
    )
    # one attempt: nothing said of attempts
    assert outcome_lines({**s, "attempt_failures": [None]})[1].startswith("time to grasp")


def test_demo_without_stereo_points_says_so(tmp_path: Path, capsys) -> None:
    # 3 m out, the object is beyond the table and out of the camera's view: nothing to fit to.
    # The demo says so and writes the summary (nothing else exists to draw); exit 1 only when
    # success is required.
    assert main(["demo", "--out", str(tmp_path), "--x", "3.0"]) == 0
    out = capsys.readouterr().out
    assert "FAILED: no stereo points" in out and "nan" not in out.lower()
    written = json.loads((tmp_path / "summary.json").read_text())
    assert written["failure"] == "no stereo points" and written["success"] is False
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]
    assert main(["demo", "--out", str(tmp_path), "--x", "3.0", "--require-success"]) == 1
