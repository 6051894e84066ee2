"""The README's Python examples run as written and compute what their comments say."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

README = Path(__file__).resolve().parents[2] / "README.md"

#: A string that identifies each ```python block of the README (one block each).
GPIS_EXAMPLE = "from gpis_grasp import GPIS"
OBJECTS_EXAMPLE = "from gpis_grasp.objects import"
GRASP_EXAMPLE = "from gpis_grasp.grasp import"


def _blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), re.S)


def _run(marker: str) -> dict:
    """Executes the one README block containing marker; returns its namespace."""
    matching = [b for b in _blocks() if marker in b]
    assert len(matching) == 1, f"README.md has {len(matching)} Python blocks with {marker!r}"
    scope: dict = {}
    exec(compile(matching[0], f"README.md ({marker})", "exec"), scope)
    return scope


def test_every_python_block_is_checked():
    blocks = _blocks()
    assert blocks, "the README has no Python example"
    for block in blocks:
        markers = [m for m in (GPIS_EXAMPLE, OBJECTS_EXAMPLE, GRASP_EXAMPLE) if m in block]
        assert len(markers) == 1, f"a README block no test checks (or two tests):\n{block}"


def test_gpis_example():
    s = _run(GPIS_EXAMPLE)
    p, gp, points, normals = s["p"], s["gp"], s["points"], s["normals"]
    assert p.mean.shape == (1000,) and p.variance.shape == (1000,)
    assert p.gradient.shape == (1000, 3) and p.hessian.shape == (1000, 3, 3)
    for a in (p.mean, p.gradient, p.hessian, p.variance):
        assert np.isfinite(a).all()
    assert (p.variance >= 0).all()
    assert gp.num_observations == 201  # 200 points and the touch
    # After the fit the GP still interpolates its data: f about 0 on the ball, grad f along the
    # normals (the noise is 1e-4 in value, so 1e-3 is generous), and f > 0 well outside.
    on = gp.predict(points, gradient=True)
    np.testing.assert_allclose(on.mean, 0.0, atol=1e-3)
    g = on.gradient / np.linalg.norm(on.gradient, axis=1, keepdims=True)
    assert np.einsum("ij,ij->i", g, normals).min() > 0.999
    assert gp.predict(np.array([[0.2, 0.0, 0.0]])).mean[0] > 0.1


def test_objects_and_controller_example():
    s = _run(OBJECTS_EXAMPLE)
    can, placement = s["can"], s["placement"]
    assert (can.radius, can.height, can.mass) == (0.035, 0.12, 0.2)  # as the comment says
    assert s["surface"].shape == (100, 3) and s["outward"].shape == (100, 3)
    np.testing.assert_allclose(np.linalg.norm(s["outward"], axis=1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(can.signed_distance(s["surface"], placement), 0.0, atol=1e-9)
    centre = np.array([[placement.x, placement.y, can.centre(placement)[2]]])
    assert s["potential"].evaluate(centre).value[0] < 0  # the potential is negative inside
    q, q_next, log, criteria = s["q"], s["q_next"], s["log"], s["criteria"]
    assert q_next.shape == (14,) and np.isfinite(q_next).all() and not np.array_equal(q_next, q)
    assert log["q"].shape == (601, 14) and log["tip_f"].shape == (600, 3)
    # The kinematic rollout grasps the can: tips on the surface, opposed, within 6 s.
    assert criteria["success"], criteria
    assert 0.5 < criteria["time_to_grasp"] < 6.0


@pytest.mark.slow
def test_grasp_example():
    s = _run(GRASP_EXAMPLE)
    summary = s["result"].summary
    assert summary["success"] is True and summary["failure"] is None
    assert math.isfinite(summary["time_to_grasp"]) and 0.0 < summary["drift"] < 0.02
