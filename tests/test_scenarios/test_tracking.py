"""Experiment III-A: helix tracking converges; the literal replica stays 0.7 m behind."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from scenarios.tracking import helix_reference, plot_fuzzy_surface, run_tracking


def _fmu_available() -> bool:
    try:
        import fmus

        fmus.fmu_path()
    except (ImportError, FileNotFoundError):
        return False
    return True


def test_helix_reference_is_consistent() -> None:
    t = np.linspace(0.0, 20.0, 2001)
    pos, vel, acc = helix_reference(t)
    np.testing.assert_allclose(pos[0], [0.0, 0.0, 10.0], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(vel, axis=1), 3.0, rtol=1e-12)
    np.testing.assert_allclose(np.gradient(pos, t, axis=0)[1:-1], vel[1:-1], atol=1e-4)
    np.testing.assert_allclose(np.gradient(vel, t, axis=0)[1:-1], acc[1:-1], atol=1e-4)


def test_helix_error_stays_under_10_cm_after_15_s(tmp_path: Path) -> None:
    r = run_tracking("helix", duration_s=30.0, out_dir=tmp_path)
    late = r["t_s"] >= 15.0
    assert np.linalg.norm(r["error_enu_m"][late], axis=1).max() < 0.1
    assert r["max_error_after_settle_m"] < 0.1 and r["max_tilt_deg"] <= 30.0 + 1e-6
    assert Path(r["figure"]).is_file()


def test_replica_keeps_the_target_ahead_by_construction() -> None:
    r = run_tracking("replica", duration_s=20.0)
    err = r["error_enu_m"][1:]
    np.testing.assert_allclose(np.linalg.norm(err[:, 0:2], axis=1), 0.7, rtol=1e-12)
    # the vehicle is dragged along: slow circles (about 0.5 m/s) while climbing slowly
    assert 0.3 < r["max_speed_mps"] < 1.0
    assert r["vehicle_enu_m"][-1, 2] > 10.0


def test_surface_plot_is_written(tmp_path: Path) -> None:
    path = plot_fuzzy_surface(tmp_path / "surface.png")
    assert path.is_file() and path.stat().st_size > 10_000


@pytest.mark.slow
@pytest.mark.skipif(not _fmu_available(), reason="Quadcopter.fmu not built (pip install -e .)")
def test_helix_with_the_fmu_in_the_loop() -> None:
    r = run_tracking("helix", duration_s=30.0, physics="fmu")
    assert r["max_error_after_settle_m"] < 0.1
