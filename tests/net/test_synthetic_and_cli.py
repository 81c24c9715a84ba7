"""Synthetic scenarios convert; the CLI's exit codes and summary."""

from __future__ import annotations

import subprocess
import sys

from srpl_sumo.net import convert
from srpl_sumo.scenario.synthetic import generate_set


def test_synthetic_scenarios_convert_and_route_the_ego(tmp_path):
    scenarios = generate_set("womd-like", 2, seed=3) + generate_set("nuplan-like", 2, seed=3)
    for sc in scenarios:
        c = convert(sc, tmp_path)
        assert c.report["edges"] > 0
        xy = sc.ego.xy[sc.ego.valid]
        assert c.drivable.contains(xy).mean() >= 0.99, sc.scenario_id
        assert c.report["geometry"]["fraction_within_tolerance"] >= 0.95, sc.scenario_id


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "srpl_sumo.cli", *args], check=False, capture_output=True, text=True, timeout=300)


def test_cli_convert_exit_codes(tmp_path, shared_scenarios):
    bad = tmp_path / "broken.json"
    bad.write_text("{not json")
    good = shared_scenarios / "womd_gpudrive" / "tfrecord-ab2a72c63f8fd589.json"
    r = _cli("convert", str(good), "--out", str(tmp_path / "nets"))
    assert r.returncode == 0, r.stderr
    assert "1 converted, 0 failed" in r.stdout and "junctions" in r.stdout
    r = _cli("convert", str(good), str(bad), "--out", str(tmp_path / "nets"))
    assert r.returncode == 1
    assert "FAILED" in r.stdout and "broken.json" in r.stdout and "Traceback" not in r.stdout + r.stderr
    r = _cli("convert", str(tmp_path / "missing"), "--out", str(tmp_path / "nets"))
    assert r.returncode == 2


def test_cli_view_writes_sumocfg_and_overlay(tmp_path, shared_scenarios):
    good = shared_scenarios / "womd_gpudrive" / "tfrecord-ab2a72c63f8fd589.json"
    r = _cli("view", str(good), "--cache", str(tmp_path / "nets"), "--out", str(tmp_path / "view"))
    assert r.returncode == 0, r.stderr
    cfg = (tmp_path / "view" / "view.sumocfg").read_text()
    assert "net-file" in cfg and "route-files" in cfg
    assert (tmp_path / "view" / "overlay.png").stat().st_size > 10_000
    assert (tmp_path / "view" / "overlay.pdf").is_file()


def test_synthetic_routing_figures(tmp_path):
    """Ego routable in >= 95 % of 8 womd-like + 8 nuplan-like scenarios, >= 90 % of moving vehicles routed."""
    scenarios = generate_set("womd-like", 8, seed=11) + generate_set("nuplan-like", 8, seed=11)
    ego_routed, moving, routed = 0, 0, 0
    for sc in scenarios:
        c = convert(sc, tmp_path)
        ego_routed += bool(c.ego_route_id)
        mv = [p for p in c.plans if p.kind == "moving"]
        moving += len(mv)
        routed += sum(p.route_id is not None for p in mv)
        if c.ego_route_id:
            assert c.ego_plan.route_fit >= 0.5 and c.ego_plan.route_connected
    assert moving > 0
    assert ego_routed / len(scenarios) >= 0.95, f"ego routed in {ego_routed}/{len(scenarios)}"
    assert routed / moving >= 0.90, f"{routed}/{moving} moving vehicles routed"
