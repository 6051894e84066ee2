"""Fixtures shared by several test files."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

# Hypothesis profiles: "ci" (the default) runs a few derandomized examples per property so the
# suite stays fast and repeatable; "nightly" (GPIS_GRASP_HYPOTHESIS_PROFILE=nightly) many more,
# randomized. Neither keeps an example database in the working directory.
settings.register_profile(
    "ci",
    max_examples=100,
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile(
    "nightly",
    max_examples=1000,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile(os.environ.get("GPIS_GRASP_HYPOTHESIS_PROFILE", "ci"))


_DEMO_RUNS: dict[int, Path] = {}


@pytest.fixture
def demo_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The output directory of one ``gpis-grasp demo`` run that succeeded, made once per test
    run (the factory lives as long as the run) and shared by the demo and replay tests."""
    if id(tmp_path_factory) not in _DEMO_RUNS:
        _DEMO_RUNS[id(tmp_path_factory)] = _run_demo(tmp_path_factory.mktemp("demo"))
    return _DEMO_RUNS[id(tmp_path_factory)]


def _run_demo(out: Path) -> Path:
    from gpis_grasp.cli import main

    # The ball in the primitive mode is the quickest full run; the default (the can) runs the same
    # code.
    code = main(
        [
            "demo",
            "--out",
            str(out),
            "--object",
            "ball",
            "--mode",
            "primitive",
            "--seed",
            "3",
            "--require-success",
        ]
    )
    assert code == 0
    return out
