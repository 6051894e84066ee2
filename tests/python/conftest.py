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


@pytest.fixture(scope="session")
def demo_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The output directory of one ``gpis-grasp demo`` run that succeeded."""
    from gpis_grasp.cli import main

    out = tmp_path_factory.mktemp("demo")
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
