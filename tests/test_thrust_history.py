"""The companion's record of its modelled thrust, read back as it was a delay ago (the chaser filter's input when
``estimator.filter_thrust_delay_s`` is set)."""

import pytest

from offboard.estimation.thrust_lag import ThrustHistory


def test_reads_back_recorded_values_linearly_between_them_and_held_beyond_the_ends():
    h = ThrustHistory()
    for t, a in ((1.00, 9.0), (1.02, 11.0), (1.04, 10.0)):
        h.add(t, a)
    assert h.at(1.02) == 11.0
    assert h.at(1.01) == pytest.approx(10.0)
    assert h.at(1.035) == pytest.approx(10.25)
    assert h.at(0.5) == 9.0          # older than the record: its oldest value
    assert h.at(2.0) == 10.0         # newer: its newest


def test_keeps_only_the_span_but_always_enough_to_interpolate_at_its_start():
    h = ThrustHistory(span_s=0.1)
    for k in range(100):
        h.add(0.02 * k, float(k))
    # 0.1 s back from the newest (k = 99 at 1.98 s) is k = 94: still interpolated, not held
    assert h.at(1.88) == pytest.approx(94.0)
    assert h.at(1.87) == pytest.approx(93.5)
    assert len(h._t) <= 8


def test_a_clock_that_goes_back_starts_the_record_again():
    h = ThrustHistory()
    h.add(5.0, 12.0)
    h.add(5.02, 13.0)
    h.add(0.01, 9.8)                 # vehicle rebooted
    assert h.at(5.0) == 9.8 and h.at(0.0) == 9.8


def test_reading_an_empty_record_is_an_error_not_a_made_up_thrust():
    h = ThrustHistory()
    with pytest.raises(LookupError):
        h.at(0.0)
    h.add(1.0, 9.81)
    h.reset()
    with pytest.raises(LookupError):
        h.at(1.0)


def test_a_negative_or_huge_filter_thrust_delay_is_a_config_error_naming_the_key(tmp_path):
    from pathlib import Path

    from offboard.config import ConfigError, load_offboard_config

    paper = Path(__file__).resolve().parents[1] / "configs" / "paper.toml"
    for value in (-0.01, 1.0):
        bad = tmp_path / "bad.toml"
        bad.write_text(f'extends = "{paper}"\n[estimator]\nfilter_thrust_delay_s = {value}\n')
        with pytest.raises(ConfigError, match="estimator.filter_thrust_delay_s"):
            load_offboard_config(bad)
