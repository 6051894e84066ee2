"""The rollout figure drawn from a short real rollout: its three panels carry the log's series."""

from __future__ import annotations

from pathlib import Path

import gpis_grasp
import numpy as np
from gpis_grasp.controller import rollout
from gpis_grasp.objects import OBJECTS
from gpis_grasp.plots import ROLLOUT_PRECISIONS, plot_grasp_rollout
from gpis_grasp.scene import DEFAULT_PLACEMENT


def test_plot_grasp_rollout_draws_the_log_and_writes_the_figure(tmp_path: Path) -> None:
    import matplotlib.pyplot as plt

    robot = gpis_grasp.load_default_robot()
    log = rollout(robot, OBJECTS["ball"].potential(DEFAULT_PLACEMENT), steps=40)
    path = tmp_path / "rollout.png"
    fig = plot_grasp_rollout(log, "ball, analytic", path)
    try:
        assert path.stat().st_size > 10_000
        assert [text.get_text() for text in fig.texts] == ["ball, analytic"]  # the suptitle
        f_ax, rho_ax, speed_ax = fig.axes[:3]
        t = np.asarray(log["t"])
        # f: the palm and the three tips over time (and the zero line)
        by_label = {line.get_label(): line for line in f_ax.get_lines()}
        np.testing.assert_array_equal(by_label["palm centre"].get_xdata(), t)
        np.testing.assert_array_equal(by_label["palm centre"].get_ydata(), log["palm_f"])
        for k, name in enumerate(("finger 1 tip", "finger 2 tip", "thumb tip")):
            np.testing.assert_array_equal(by_label[name].get_ydata(), log["tip_f"][:, k])
        # precisions: every f-blended task the log has, first row, floored at 1e-3 for the log axis
        assert rho_ax.get_yscale() == "log"
        drawn = {line.get_label(): line.get_ydata() for line in rho_ax.get_lines()}
        expected = [n for n in ROLLOUT_PRECISIONS if f"{n}/rho" in log]
        assert list(drawn) == expected and len(expected) >= 4
        for name in expected:
            rho = np.maximum(np.asarray(log[f"{name}/rho"])[:, 0], 1e-3)
            np.testing.assert_array_equal(drawn[name], rho)
        (speed,) = speed_ax.get_lines()
        np.testing.assert_array_equal(speed.get_ydata(), log["palm_speed"])
        assert speed_ax.get_xlabel() == "time (s)"
    finally:
        plt.close(fig)


def test_without_a_path_nothing_is_written(tmp_path: Path, monkeypatch) -> None:
    import matplotlib.pyplot as plt

    robot = gpis_grasp.load_default_robot()
    log = rollout(robot, OBJECTS["ball"].potential(DEFAULT_PLACEMENT), steps=5)
    monkeypatch.chdir(tmp_path)
    fig = plot_grasp_rollout(log)
    plt.close(fig)
    assert fig.texts == []  # no title asked for
    assert not any(tmp_path.iterdir())
