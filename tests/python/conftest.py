"""Fixtures shared by several test files."""

from __future__ import annotations

from pathlib import Path

import pytest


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
