"""A tiny real SUMO network built with netconvert: a straight two-lane road, 500 m along +x."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

NODES = '<nodes><node id="a" x="0" y="0"/><node id="b" x="500" y="0"/></nodes>\n'
EDGES = '<edges><edge id="road" from="a" to="b" numLanes="2" speed="20" width="3.5"/></edges>\n'
ROUTES = """<routes>
  <vType id="bg" carFollowModel="IDM" length="4.5" width="1.9" minGap="2.0" accel="2.6" decel="4.5"/>
  <vType id="ego" length="4.5" width="1.9" minGap="0"/>
  <route id="r_road" edges="road"/>
</routes>
"""


@pytest.fixture(scope="session")
def tiny_net(tmp_path_factory) -> tuple[Path, Path]:
    """(net_file, route_file) of the straight road; lane road_0 centre at y = -5.25, road_1 at -1.75."""
    binary = shutil.which("netconvert")
    assert binary, "netconvert must be on PATH (pip install eclipse-sumo)"
    d = tmp_path_factory.mktemp("tiny_net")
    (d / "n.nod.xml").write_text(NODES)
    (d / "n.edg.xml").write_text(EDGES)
    (d / "n.rou.xml").write_text(ROUTES)
    subprocess.run([binary, "--node-files", str(d / "n.nod.xml"), "--edge-files", str(d / "n.edg.xml"),
                    "-o", str(d / "n.net.xml"), "--offset.disable-normalization", "true", "--no-turnarounds", "true"],
                   check=True, capture_output=True, timeout=60)
    return d / "n.net.xml", d / "n.rou.xml"
