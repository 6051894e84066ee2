"""The HTML replay: the object's mesh of every object type and the frames go into the page as a
JSON payload that parses back, a real grasp's page names every drawn link in every frame, and a
headless browser draws the scene."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from gpis_grasp.objects import OBJECTS, MeshObject
from gpis_grasp.replay import object_mesh, write_replay
from gpis_grasp.robot import DRAW_CHAINS

DATA_TAG = '<script id="data" type="application/json">'


def _payload(html: str) -> dict:
    """The JSON between the data tag and the first ``</script>`` after it, as a browser reads it."""
    start = html.index(DATA_TAG) + len(DATA_TAG)
    return json.loads(html[start : html.index("</script>", start)])


def _capsule() -> MeshObject:
    import trimesh

    return MeshObject.from_trimesh(
        trimesh.creation.capsule(height=0.07, radius=0.032, count=[8, 8]), "capsule"
    )


def _objects() -> list:
    return [pytest.param(o, id=name) for name, o in OBJECTS.items()] + [
        pytest.param("capsule", id="mesh")
    ]


@pytest.mark.parametrize("obj", _objects())
def test_the_object_mesh_of_every_object_type_is_embedded(obj, tmp_path: Path) -> None:
    if obj == "capsule":
        obj = _capsule()
    verts, faces = object_mesh(obj)
    assert len(verts) >= 4 and len(faces) >= 4
    world_T_object = np.eye(4)
    world_T_object[:3, 3] = [0.5, 0.0, 0.8]
    links = {name: np.arange(3.0) for chain in DRAW_CHAINS for name in chain}
    snapshots = [  # out of order: the page sorts them by time
        {
            "t": 0.2,
            "tag": "grasp",
            "links": links,
            "object": world_T_object,
            "touches": [[0.5, 0.0, 0.85], [0.5, 0.01, 0.85]],
        },
        {
            "t": 0.1,
            "tag": "reach",
            "links": links,
            "object": world_T_object,
            "touches": np.zeros((0, 3)),
        },
    ]
    estimate = {"t": 0.1, "label": "30 obs", "verts": verts + [0.5, 0.0, 0.8], "faces": faces}
    table = (np.array([[0, 0, 0.7], [1, 0, 0.7], [1, 1, 0.7]]), np.array([[0, 1, 2]]))
    # a title that would end the script element early were "</" not escaped
    title = "a </script><b>title</b>"
    path = write_replay(
        tmp_path / "replay.html",
        snapshots,
        obj,
        [estimate],
        title,
        DRAW_CHAINS,
        table,
        np.array([0.5, 0.0, 0.9]),
    )
    html = path.read_text(encoding="utf-8")
    assert "http://" not in html and "https://" not in html  # self-contained: nothing fetched
    d = _payload(html)
    assert d["title"] == title
    # the mesh, rounded to 0.1 mm, in the object's body frame
    np.testing.assert_array_equal(d["object"]["verts"], np.round(verts, 4))
    np.testing.assert_array_equal(d["object"]["faces"], faces)
    assert 0 <= np.min(d["object"]["faces"]) and np.max(d["object"]["faces"]) < len(verts)
    assert [f["t"] for f in d["frames"]] == [0.1, 0.2]
    assert [f["tag"] for f in d["frames"]] == ["reach", "grasp"]
    assert d["frames"][0]["touches"] == [] and len(d["frames"][1]["touches"]) == 2
    np.testing.assert_array_equal(d["frames"][0]["object"], world_T_object)
    assert d["chains"] == [list(c) for c in DRAW_CHAINS]
    (est,) = d["estimates"]
    assert est["label"] == "30 obs" and len(est["faces"]) == len(faces)
    np.testing.assert_array_equal(d["table"]["faces"], [[0, 1, 2]])


def test_a_real_grasp_replay_names_every_drawn_link_in_every_frame(demo_dir: Path) -> None:
    d = _payload((demo_dir / "replay.html").read_text(encoding="utf-8"))
    assert len(d["frames"]) > 10
    times = [f["t"] for f in d["frames"]]
    assert times == sorted(times)
    # the page draws F.links[name] for each chain's names: a missing one would stop the drawing
    for f in d["frames"]:
        assert all(name in f["links"] for chain in d["chains"] for name in chain), f["t"]
        rotation = np.asarray(f["object"])[:3, :3]
        # rounded to 4 digits: orthonormal to about 1e-4
        np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=5e-4)
    verts, faces = object_mesh(OBJECTS["ball"])
    np.testing.assert_array_equal(d["object"]["verts"], np.round(verts, 4))
    assert d["estimates"], "no shape estimate in the replay"
    for e in d["estimates"]:
        assert len(e["faces"]) > 0 and np.max(e["faces"]) < len(e["verts"])


@pytest.mark.skipif(shutil.which("chromium") is None, reason="Debian chromium not installed")
def test_replay_draws_the_scene_in_headless_chromium(demo_dir: Path, tmp_path: Path) -> None:
    import matplotlib.image as mpimg

    shot = tmp_path / "shot.png"
    url = (demo_dir / "replay.html").resolve().as_uri() + "?frame=5"
    subprocess.run(
        [
            "chromium",
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            f"--screenshot={shot}",
            "--window-size=800,600",
            url,
        ],
        check=True,
        capture_output=True,
        timeout=120,
    )
    img = mpimg.imread(shot)[..., :3]
    assert img.shape[:2] == (600, 800)
    bg = np.array([0xF4, 0xF4, 0xF0]) / 255.0
    rgb = img.reshape(-1, 3)
    drawn = np.abs(rgb - bg).max(axis=1) > 0.05
    assert drawn.mean() > 0.05  # the page is not blank

    def share(colour: tuple[int, int, int], tol: float = 0.16) -> float:
        return float((np.abs(rgb - np.array(colour) / 255.0).max(axis=1) < tol).mean())

    # Table (brown, shaded), robot arm (grey), fingers (orange), object (blue).
    assert share((150, 105, 60), 0.25) > 0.02
    assert share((0x6B, 0x6B, 0x6B)) > 0.001
    assert share((0xE0, 0x7B, 0x00)) > 0.0005
    blue = (rgb[:, 2] > rgb[:, 0] + 0.2) & (rgb[:, 2] > rgb[:, 1] + 0.1)
    assert blue.mean() > 0.0005
