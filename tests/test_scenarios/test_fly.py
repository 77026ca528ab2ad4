"""``fly``: the mission alone against external vehicles, here this project's own simulated
vehicles in real time with their own home as local origin (like PX4 or ArduPilot SITL)."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest

from bridge.simulator import Simulator, VehicleSpec
from scenarios.loader import loads
from scenarios.results import read_timeseries
from scenarios.runner import fly, vehicle_params

DATA = Path(__file__).parent / "data"
SMALL = (DATA / "small-capture.toml").read_text(encoding="utf-8")


@pytest.mark.slow
@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_fly_takes_off_and_guides_external_vehicles(tmp_path: Path, flavour: str) -> None:
    scn = loads(SMALL, source="small.toml")
    params = vehicle_params(scn)
    starts = scn.start_positions_enu_m()
    specs = []
    for i, v in enumerate(scn.vehicles):
        x0 = np.zeros(12)
        x0[0:2] = starts[i, 0:2]  # on the ground below the scenario's start
        home = np.array([starts[i, 0], starts[i, 1], 0.0])
        specs.append(
            VehicleSpec(
                v.id, i + 1, {k: float(a[i]) for k, a in params.items()}, x0,
                scn.vehicle_type(v).max_speed_mps, False, "fuzzy", local_origin_enu=home,
            )
        )  # fmt: skip
    sim = Simulator(specs, mode="realtime", flavour=flavour, physics="numpy")
    stop = threading.Event()
    th = threading.Thread(target=sim.run_realtime, args=(stop,), daemon=True)
    th.start()
    try:
        summary = fly(scn, connect=sim.addresses(), flavour=flavour, out_dir=tmp_path,
                      duration_s=12.0)  # fmt: skip
        truth = sim.true_states.copy()
    finally:
        stop.set()
        th.join(timeout=10)
        sim.close()
    assert summary["complete"], summary
    ts = read_timeseries(tmp_path)
    # every vehicle took off from the ground (telemetry, in the shared world frame) ...
    assert np.all(ts["states"][:, :, 2].max(axis=0) > 1.0), ts["states"][:, :, 2].max(axis=0)
    # ... and flies under the mission's control: the searchers left their start positions
    moved = np.linalg.norm(truth[:, 0:2] - starts[:, 0:2], axis=1)
    assert np.all(moved[:4] > 1.0), moved
    # telemetry (ENU, one frame from the per-vehicle origins) matches the truth
    last = ts["states"][-1, :, 0:3]
    assert np.all(np.linalg.norm(last - truth[:, 0:3], axis=1) < 3.0)
