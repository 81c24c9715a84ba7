"""One scene failing in an unexpected way in the middle of an `evaluate` batch costs only its own row."""

from __future__ import annotations

import importlib
import shutil

import pandas as pd
import shapely.errors

from srpl_sumo.cli import main
from srpl_sumo.evaluation.episodes import failure_cause


def test_a_scene_failing_mid_batch_leaves_every_other_row(shared_scenarios, tmp_path, monkeypatch, capsys):
    files = sorted((shared_scenarios / "womd_gpudrive").glob("*.json"))[:3]
    folder = tmp_path / "set"
    folder.mkdir()
    for f in files:
        shutil.copy(f, folder / f.name)
    broken = files[1].stem
    convert_module = importlib.import_module("srpl_sumo.net.convert")  # the module, not the lazy `net.convert`

    real_build = convert_module.build_drivable_area

    def build(scenario, *args, **kwargs):
        if scenario.scenario_id == broken or broken in str(scenario.source_path):
            raise shapely.errors.GEOSException("TopologyException: Ring edge missing at 1 2")
        return real_build(scenario, *args, **kwargs)

    monkeypatch.setattr(convert_module, "build_drivable_area", build)
    out = tmp_path / "rows.csv"
    code = main(["evaluate", "--policy", "expert", "--scenarios", str(folder), "--traffic", "replay",
                 "--cache-root", str(tmp_path / "nets"), "--out", str(out)])
    assert code == 0
    df = pd.read_csv(out)
    assert len(df) == 3
    bad = df[df.simulation_error.fillna("") != ""]
    assert len(bad) == 1 and bad.scenario_index.iloc[0] == 1
    assert "GEOSException" in bad.simulation_error.iloc[0] and "Ring edge missing" in bad.simulation_error.iloc[0]
    assert df.drop(bad.index).success.all()
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "1 episode(s) failed, by cause:" in err and sum(ln.startswith("FAILED ") for ln in err.splitlines()) == 1


def test_failures_are_counted_by_cause():
    a = failure_cause("/d/a.json: tracks[12]: parked ego: logged path 0.4 m [screened out]")
    b = failure_cause("/d/b.json: tracks[7]: parked ego: logged path 1.9 m [screened out]")
    assert a == b and a.startswith("parked ego: logged path")
    assert failure_cause("x.pkl: GEOSException: TopologyException: Ring edge missing at 3 4") != a
