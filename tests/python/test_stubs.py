"""The committed type stubs of the extension are what pybind11-stubgen makes of it now."""

from __future__ import annotations

import difflib
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
COMMITTED = REPO / "python" / "gpis_grasp" / "_core.pyi"


def test_core_stubs_are_current(tmp_path):
    pytest.importorskip("pybind11_stubgen")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pybind11_stubgen",
            "gpis_grasp._core",
            "--numpy-array-use-type-var",
            "-o",
            str(tmp_path),
        ],
        check=True,
        capture_output=True,
    )
    fresh = (tmp_path / "gpis_grasp" / "_core.pyi").read_text()
    assert COMMITTED.exists(), "python/gpis_grasp/_core.pyi is missing: run scripts/stubs.sh"
    committed = COMMITTED.read_text()
    diff = "".join(
        list(difflib.unified_diff(committed.splitlines(True), fresh.splitlines(True)))[:60]
    )
    assert fresh == committed, f"_core.pyi is stale: run scripts/stubs.sh and commit it\n{diff}"
