"""The emulated flight controller's position loop: PX4's D term on the measured velocity's derivative."""

from __future__ import annotations

import pytest

from sitl.config import PositionGains
from sitl.flight.emulated.position_controller import PositionController

G, AMAX, DT = 9.81, 19.62, 0.001


def _thrust_vector(q, thrust):
    """The commanded specific thrust (ENU) from the controller's attitude and normalised thrust."""
    w, x, y, z = q
    bz = (2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y))
    return tuple(thrust * AMAX * c for c in bz)


def _run(gains: PositionGains, velocities, p_sp=(0.0, 0.0, 1.0)):
    pc = PositionController(gains, G, AMAX, DT)
    out = None
    for v in velocities:
        out = pc.update((0.0, 0.0, 1.0), v, p_sp, 0.0)
    return _thrust_vector(*out)


def test_d_term_opposes_the_measured_acceleration():
    base = PositionGains(pos_p=[0.95, 0.95, 1.0], vel_p=[1.8, 1.8, 4.0], vel_i=[0.0, 0.0, 0.0])
    with_d = base.model_copy(update={"vel_d": [0.2, 0.2, 0.0]})
    accel = 1.0                                       # m/s^2 along x, for 2 s (the 5 Hz low-pass has settled)
    vs = [(accel * k * DT, 0.0, 0.0) for k in range(2000)]
    f0, f1 = _run(base, vs), _run(with_d, vs)
    assert f1[0] - f0[0] == pytest.approx(-0.2 * accel, abs=2e-3)
    assert f1[2] == pytest.approx(f0[2], abs=1e-6)     # no D on z (MPC_Z_VEL_D_ACC 0)


def test_d_term_does_not_kick_on_a_setpoint_step():
    gains = PositionGains(pos_p=[0.95, 0.95, 1.0], vel_p=[1.8, 1.8, 4.0], vel_i=[0.0, 0.0, 0.0], vel_d=[0.2, 0.2, 0.0])
    still = [(0.0, 0.0, 0.0)] * 10
    f_far = _run(gains, still, p_sp=(1.0, 0.0, 1.0))
    f_no_d = _run(gains.model_copy(update={"vel_d": [0.0, 0.0, 0.0]}), still, p_sp=(1.0, 0.0, 1.0))
    assert f_far == pytest.approx(f_no_d, abs=1e-9)   # derivative of the measurement, not of the error


def test_default_gains_have_no_d_and_bad_d_settings_are_config_errors_naming_the_key():
    from pathlib import Path

    from sitl.config import SitlConfigError, load_sitl_config

    paper = Path(__file__).resolve().parents[1] / "configs" / "paper.toml"
    assert load_sitl_config(paper).sitl.position.vel_d == [0.0, 0.0, 0.0]
    realistic = load_sitl_config(paper.parent / "realistic.toml").sitl.position
    assert realistic.vel_d == [0.2, 0.2, 0.0] and realistic.pos_p == [0.95, 0.95, 1.0]   # PX4's defaults
    with pytest.raises(SitlConfigError, match=r"sitl\.position\.vel_d_lp_hz"):
        load_sitl_config(paper, {"sitl": {"position": {"vel_d_lp_hz": 0.0}}})
    with pytest.raises(SitlConfigError, match=r"sitl\.position\.vel_d"):
        load_sitl_config(paper, {"sitl": {"position": {"vel_d": [0.2, -0.1, 0.0]}}})
