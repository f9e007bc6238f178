"""The generic Meshcat view: replay pages of any robot, and the live view's loopback server."""

import base64
import os
import re
import urllib.request

import numpy as np
import pytest
import umsgpack

from wbc_twmm.robot_view import RobotView, replay_page, save_replay_page
from wbc_twmm.tasks import load_example_robot


def commands(html: str) -> list[dict]:
    """The Meshcat commands embedded in a static page (msgpack, base64, in data: URLs)."""
    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)', html)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


@pytest.fixture(scope="module")
def ur5():
    return load_example_robot("ur5")


def test_replay_page_is_self_contained_and_animates_the_robot(ur5, tmp_path):
    n = 40
    t = np.linspace(0.0, 1.0, n)
    q = np.tile(ur5.q0, (n, 1))
    q[:, 1] = np.linspace(0.0, -1.0, n)
    path = save_replay_page(
        tmp_path / "sub" / "replay.html",
        ur5.model,
        ur5.visual_model,
        t,
        q,
        markers={"target": np.tile([0.3, 0.0, 0.4], (n, 1))},
    )
    html = path.read_text()
    assert path.parent.name == "sub" and "<html" in html.lower()
    assert "http://" not in html.split("<script", 1)[0]  # nothing fetched before the embedded scripts
    sent = commands(html)
    objects = {c["path"] for c in sent if c["type"] == "set_object"}
    for geometry in ur5.visual_model.geometryObjects:  # every visual of the URDF, under the robot's node
        assert f"/meshcat/scene/robot/visuals/{geometry.name}" in objects
    assert "/meshcat/scene/markers/target" in objects
    (animation,) = [c for c in sent if c["type"] == "set_animation"]
    tracks = {clip["path"] for clip in animation["animations"]}
    moving = f"/meshcat/scene/robot/visuals/{ur5.visual_model.geometryObjects[-1].name}"
    assert moving in tracks and "/meshcat/scene/markers/target" in tracks
    assert [p.name for p in path.parent.iterdir()] == ["replay.html"]  # written atomically: no temporary left


def test_replay_page_rejects_bad_input_naming_the_field(ur5):
    t = np.linspace(0.0, 1.0, 5)
    q = np.tile(ur5.q0, (5, 1))
    with pytest.raises(ValueError, match=r"q must have shape \(5, 6\)"):
        replay_page(ur5.model, ur5.visual_model, t, q[:, :3])
    with pytest.raises(ValueError, match="non-decreasing"):
        replay_page(ur5.model, ur5.visual_model, t[::-1], q)
    with pytest.raises(ValueError, match=r"markers\['com'\] must have shape"):
        replay_page(ur5.model, ur5.visual_model, t, q, markers={"com": np.zeros((5, 2))})
    bad = q.copy()
    bad[2, 0] = np.nan
    with pytest.raises(ValueError, match="q must be a finite"):
        replay_page(ur5.model, ur5.visual_model, t, bad)
    with pytest.raises(TypeError, match="visual_model"):
        replay_page(ur5.model, ur5.model, t, q)


def test_live_view_serves_on_loopback_and_stops_its_server(ur5):
    with RobotView(ur5.model, ur5.visual_model, markers=("hand",), q0=ur5.q0) as view:
        assert view.url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(view.url, timeout=10) as page:
            assert page.status == 200
        view.display(ur5.q0, markers={"hand": [0.2, 0.0, 0.5]})
        assert view.maybe_display(0.0, ur5.q0) and not view.maybe_display(0.01, ur5.q0)
        with pytest.raises(ValueError, match="unknown marker 'elbow'"):
            view.display(ur5.q0, markers={"elbow": [0.0, 0.0, 0.0]})
        pid = view.server_pid
    assert not view.is_open
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
