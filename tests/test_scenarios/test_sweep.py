"""Sweeps on Dask: same rows as run() one by one, resume after a stop, bad grids, failed runs."""

from __future__ import annotations

import csv
import json
import math
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from scenarios import runner
from scenarios.loader import ScenarioError, loads
from scenarios.runner import run
from scenarios.sweep import (
    WALL_CLOCK_FIELDS,
    aggregate,
    parse_grid,
    row_from_summary,
    sweep,
    wilson_interval,
)

# Four searchers next to one slow target: detected at once, a lossy radio so the seed matters.
FAST = """
name = "sweep-fast"
seed = 0

[timing]
physics_step_s = 0.01
mission_rate_hz = 20.0
duration_s = 25.0

[arena]
min_enu_m = [-20.0, -20.0, 0.0]
max_enu_m = [20.0, 20.0, 20.0]
margin_m = 1.0

[vehicle_types.uav]
max_speed_mps = 18.0

[vehicle_types.target]
m_kg = 1.2
max_speed_mps = 16.0

[[vehicles]]
id = "uav1"
type = "uav"
role = "searcher"
start_enu_m = [-3.0, -2.0, 8.0]

[[vehicles]]
id = "uav2"
type = "uav"
role = "searcher"
start_enu_m = [-3.0, 2.0, 8.0]

[[vehicles]]
id = "uav3"
type = "uav"
role = "searcher"
start_enu_m = [-5.0, -2.0, 10.0]

[[vehicles]]
id = "uav4"
type = "uav"
role = "searcher"
start_enu_m = [-5.0, 2.0, 10.0]

[[vehicles]]
id = "target1"
type = "target"
role = "target"
start_enu_m = [2.0, 0.0, 9.0]
spot_enu_m = [0.0, 6.0, 8.0]

[mission]
detection_radius_m = 10.0
target_flee_speed_mps = 0.0
target_wander_speed_mps = 0.0
target_sensing_range_m = 0.5
capture_tolerance_m = 0.6
capture_hold_s = 1.0
radio_loss = 0.3
radio_latency_s = 0.1

[output]
plots = false
tlog = false
"""

SEEDS = 3
GRID = ["mission.rho_star_m=2.0,3.0"]
PHYSICS = "fmu"


def _strip(row: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in row.items() if k not in WALL_CLOCK_FIELDS}


def _csv_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        for k in WALL_CLOCK_FIELDS:
            r.pop(k, None)
    return rows


@pytest.fixture(scope="module")
def scenario() -> Any:
    return loads(FAST, source="sweep-fast.toml")


@pytest.fixture(scope="module")
def full_sweep(scenario: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("sweep")
    return sweep(scenario, SEEDS, GRID, out_dir=out, workers=2, physics=PHYSICS)


def test_sweep_rows_equal_runs_one_by_one(
    full_sweep: dict[str, Any], scenario: Any, tmp_path: Path
) -> None:
    res = full_sweep
    assert res["complete"] and res["ran"] == 6 and res["skipped"] == 0
    rows = res["rows"]
    assert [(r["mission.rho_star_m"], r["seed"]) for r in rows] == [
        (rho, s) for rho in (2.0, 3.0) for s in range(SEEDS)
    ]
    assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows]
    # The seed reaches the runs: the three seeds do not all give the same row.
    by_seed = {json.dumps(_strip(r) | {"run_id": 0, "seed": 0}) for r in rows[:SEEDS]}
    assert len(by_seed) > 1
    for r in rows:
        rho = r["mission.rho_star_m"]
        one = run(
            scenario,
            out_dir=tmp_path / r["run_id"],
            seed=r["seed"],
            overrides=[f"mission.rho_star_m={rho}"],
            physics=PHYSICS,
            plots=False,
        )
        expect = row_from_summary(one, r["run_id"], r["seed"], {"mission.rho_star_m": rho})
        assert _strip(r) == _strip(expect)
        on_disk = json.loads((res["table_path"].parent / "runs" / r["run_id"] / "summary.json")
                             .read_text())  # fmt: skip
        assert on_disk["seed"] == r["seed"] and on_disk["rho_star_m"] == rho


def test_sweep_outputs(full_sweep: dict[str, Any]) -> None:
    res = full_sweep
    out = res["table_path"].parent
    table = _csv_rows(res["table_path"])
    assert [t["run_id"] for t in table] == [r["run_id"] for r in res["rows"]]
    assert {"target1_captured_s", "target1_herded_s", "min_uav_uav_m", "status"} <= set(table[0])
    agg = json.loads((out / "aggregate.json").read_text())
    assert agg["runs"] == 6 and agg["complete"] is True
    assert agg["collisions_total"] == sum(r["collisions"] for r in res["rows"])
    k = sum(r["success"] for r in res["rows"])
    assert agg["success"]["successes"] == k
    lo, hi = agg["success"]["ci95"]
    assert lo <= k / 6 <= hi
    uu = [r["min_uav_uav_m"] for r in res["rows"]]
    assert agg["min_distance_m"]["uav_uav"]["min"] == pytest.approx(min(uu))
    assert agg["min_distance_m"]["uav_uav"]["max"] == pytest.approx(max(uu))
    by = agg["by_parameter"]["mission.rho_star_m"]
    assert set(by) == {"2.0", "3.0"} and all(g["runs"] == 3 for g in by.values())
    for name in ("capture_time_hist", "min_distance_hist", "success_vs_mission.rho_star_m"):
        assert (out / "plots" / f"{name}.png").stat().st_size > 1000


@pytest.mark.slow
def test_stop_then_resume_gives_the_same_table(
    full_sweep: dict[str, Any], scenario: Any, tmp_path: Path
) -> None:
    stop = threading.Event()
    jsonl = tmp_path / "runs.jsonl"

    def stop_after_three() -> None:
        while not stop.is_set():
            if jsonl.exists() and len(jsonl.read_text().splitlines()) >= 3:
                stop.set()
            time.sleep(0.02)

    watcher = threading.Thread(target=stop_after_three, daemon=True)
    watcher.start()
    first = sweep(scenario, SEEDS, GRID, out_dir=tmp_path, workers=2, physics=PHYSICS, stop=stop)
    watcher.join(5)
    assert not first["complete"]
    n_first = len(first["rows"])
    assert 3 <= n_first < 6
    mtimes = {r["run_id"]: (tmp_path / "runs" / r["run_id"] / "summary.json").stat().st_mtime_ns
              for r in first["rows"]}  # fmt: skip
    second = sweep(scenario, SEEDS, GRID, out_dir=tmp_path, workers=2, physics=PHYSICS)
    assert second["complete"]
    assert second["skipped"] == n_first and second["ran"] == 6 - n_first
    for rid, m in mtimes.items():  # finished runs were not run again
        assert (tmp_path / "runs" / rid / "summary.json").stat().st_mtime_ns == m
    assert len(jsonl.read_text().splitlines()) == 6
    assert _csv_rows(second["table_path"]) == _csv_rows(full_sweep["table_path"])


def test_bad_grid_fails_before_anything_runs(scenario: Any, tmp_path: Path) -> None:
    for grid in (
        ["mission.rho_star=2,3"],  # unknown key
        ["mission.rho_star_m=2,-1"],  # second value out of range
        ["mission.rho_star_m"],  # no values
        ["seed=1,2"],  # seeds are not a grid axis
    ):
        with pytest.raises(ScenarioError):
            sweep(scenario, 2, grid, out_dir=tmp_path / "bad", workers=2)
    assert not (tmp_path / "bad").exists()


def test_a_failed_run_is_recorded_and_the_sweep_goes_on(
    scenario: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from distributed import Client, LocalCluster

    def fake_summary(seed: int) -> dict[str, Any]:
        return {
            "seed": seed,
            "complete": seed == 0,
            "success": seed == 0,
            "collisions": seed,
            "sim_time_s": 25.0,
            "wall_time_s": 1.0,
            "real_time_factor": 25.0,
            "min_distance_m": {"uav_uav": {"value": 1.5 + seed}},
            "targets": [{"id": "target1", "captured_s": 10.0 + seed, "herded_s": None}],
        }

    def fake_run(scn: Any, **kw: Any) -> dict[str, Any]:
        if scn.seed == 1:
            raise RuntimeError("boom in seed 1")
        summary = fake_summary(scn.seed)
        if scn.seed == 2:
            summary["error"] = "FmuError: state is not finite"
        return summary

    monkeypatch.setattr(runner, "run", fake_run)
    with (
        LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                     dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):  # fmt: skip
        res = sweep(scenario, 3, out_dir=tmp_path, client=client)
    assert res["complete"]
    status = {r["seed"]: (r["status"], r["error"]) for r in res["rows"]}
    assert status == {
        0: ("ok", None),
        1: ("error", "RuntimeError: boom in seed 1"),
        2: ("error", "FmuError: state is not finite"),
    }
    agg = res["aggregate"]
    assert agg["errors"] == 2 and agg["success"]["successes"] == 1
    assert agg["capture_time_s"]["p50"] == pytest.approx(11.0)  # 10, 12 (seed 1 has none)
    assert agg["collisions_total"] == 2
    # A restart runs nothing: failed runs are finished runs.
    again = sweep(scenario, 3, out_dir=tmp_path, client=client_free())
    assert again["ran"] == 0 and again["skipped"] == 3
    # Unless asked to retry them: only the two error rows run again, and their new rows
    # (the fault gone) replace the old ones in the table and the aggregate.
    monkeypatch.setattr(runner, "run", lambda scn, **kw: {**fake_summary(scn.seed)})
    with (
        LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                     dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):  # fmt: skip
        retried = sweep(scenario, 3, out_dir=tmp_path, client=client, retry_errors=True)
    assert retried["ran"] == 2 and retried["skipped"] == 1
    assert [r["status"] for r in retried["rows"]] == ["ok", "ok", "ok"]
    assert retried["aggregate"]["errors"] == 0
    with (tmp_path / "runs.csv").open() as f:
        assert [row["status"] for row in csv.DictReader(f)] == ["ok", "ok", "ok"]


def client_free() -> Any:
    """A client that must not be used (every run is already recorded)."""

    class _NoClient:
        def submit(self, *a: Any, **k: Any) -> Any:
            raise AssertionError("nothing should be submitted")

    return _NoClient()


def test_wilson_interval_and_grid_parsing() -> None:
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    lo, hi = wilson_interval(0, 20)
    assert lo == 0.0 and 0.0 < hi < 0.2
    axes = parse_grid(
        ["vehicles[4].start_enu_m=[1, 2, 3],[4, 5, 6]", "mission.search=coverage,random"]
    )
    assert axes == {
        "vehicles[4].start_enu_m": ["[1, 2, 3]", "[4, 5, 6]"],
        "mission.search": ["coverage", "random"],
    }
    rows = [{"run_id": "a", "seed": 0, "success": True, "min_uav_uav_m": 1.0},
            {"run_id": "b", "seed": 1, "success": False, "min_uav_uav_m": 3.0}]  # fmt: skip
    agg = aggregate(rows)
    assert agg["success"]["rate"] == 0.5
    assert agg["min_distance_m"]["uav_uav"]["p50"] == pytest.approx(2.0)
    assert math.isclose(agg["min_distance_m"]["uav_uav"]["p10"], 1.2)


def test_cli_sweep_bad_grid_and_seeds(tmp_path: Path) -> None:
    from scenarios.cli import EXIT_BAD_INPUT, main
    from scenarios.sweep import parse_seeds

    scn_file = tmp_path / "fast.toml"
    scn_file.write_text(FAST, encoding="utf-8")
    out = tmp_path / "out"
    base = ["sweep", str(scn_file), "--out", str(out), "--quiet"]
    assert main([*base, "--grid", "mission.rho_star=2,3"]) == EXIT_BAD_INPUT
    assert main([*base, "--seeds", "x"]) == EXIT_BAD_INPUT
    assert not out.exists()
    assert parse_seeds("4") == 4
    assert parse_seeds("3:6") == [3, 4, 5]
    assert parse_seeds("1,5,9") == [1, 5, 9]
