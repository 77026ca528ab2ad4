"""The run folder's streamed files read back as written, and survive a torn write."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from scenarios.results import RunWriter, read_events, read_timeseries


def test_timeseries_round_trip(tmp_path: Path) -> None:
    names, roles = ["uav1", "target1"], ["searcher", "target"]
    w = RunWriter(tmp_path, names, roles)
    rng = np.random.default_rng(1)
    states = rng.normal(size=(3, 2, 12))
    sps = rng.normal(size=(3, 2, 3))
    for k in range(3):
        w.sample(0.05 * k, states[k], sps[k], ["offboard", "hold"])
    w.close()
    ts = read_timeseries(tmp_path)
    assert ts["names"] == names and ts["roles"] == roles
    np.testing.assert_allclose(ts["t_s"], [0.0, 0.05, 0.10])
    np.testing.assert_allclose(ts["states"], states, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(ts["setpoints"], sps, rtol=1e-5, atol=1e-6)
    assert ts["modes"][2, 1] == "hold"


def test_decision_log_survives_torn_last_line(tmp_path: Path) -> None:
    w = RunWriter(tmp_path, ["a"], ["searcher"])
    w.events([{"t_s": 1.0, "kind": "detected", "target": "t1"}, {"t_s": 2.0, "kind": "bid"}])
    w.close()
    with (tmp_path / "decisions.jsonl").open("a") as f:
        f.write('{"t_s": 3.0, "kind": "assi')  # a crash mid-write
    ev = read_events(tmp_path)
    assert [e["kind"] for e in ev] == ["detected", "bid"]


def test_summary_is_plain_json_with_nonfinite_as_null(tmp_path: Path) -> None:
    w = RunWriter(tmp_path, ["a"], ["searcher"])
    w.summary({"x": np.float64(1.5), "y": float("inf"), "z": np.arange(3)})
    w.close()
    data = json.loads((tmp_path / "summary.json").read_text())
    assert data == {"x": 1.5, "y": None, "z": [0, 1, 2]}
