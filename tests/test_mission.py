from offboard.app.mission import Mission, MissionInputs, MissionPhase, MissionSettings


def inputs(t, **kw):
    base = dict(
        vehicle_time_s=t,
        link_connected=True,
        chaser_estimate_ready=True,
        target_fresh=True,
        estimator_healthy=True,
        standoff_reached=False,
        captured=False,
    )
    base.update(kw)
    return MissionInputs(**base)


def test_nominal_sequence_connect_wait_standoff_approach_captured():
    m = Mission(MissionSettings(standoff_dwell_s=0.2, resume_dwell_s=0.5))
    assert m.update(inputs(0.0, link_connected=False)) is MissionPhase.CONNECT
    assert m.update(inputs(0.1, target_fresh=False)) is MissionPhase.WAIT_TARGET
    assert m.update(inputs(0.2, target_fresh=False)) is MissionPhase.WAIT_TARGET
    assert m.update(inputs(0.3)) is MissionPhase.STANDOFF
    assert m.update(inputs(0.4, standoff_reached=True)) is MissionPhase.STANDOFF  # dwell not yet over
    assert m.update(inputs(0.65, standoff_reached=True)) is MissionPhase.APPROACH
    assert m.update(inputs(1.0, captured=True)) is MissionPhase.CAPTURED
    # captured is final, whatever follows
    assert m.update(inputs(1.1, target_fresh=False, link_connected=False)) is MissionPhase.CAPTURED


def test_standoff_dwell_restarts_when_condition_breaks():
    m = Mission(MissionSettings(standoff_dwell_s=0.3))
    m.update(inputs(0.0))
    m.update(inputs(0.1))
    assert m.phase is MissionPhase.STANDOFF
    m.update(inputs(0.2, standoff_reached=True))
    m.update(inputs(0.4, standoff_reached=False))
    assert m.update(inputs(0.6, standoff_reached=True)) is MissionPhase.STANDOFF
    assert m.update(inputs(0.95, standoff_reached=True)) is MissionPhase.APPROACH


def test_stale_target_aborts_and_resumes_after_dwell():
    m = Mission(MissionSettings(standoff_dwell_s=0.0, resume_dwell_s=0.5))
    m.update(inputs(0.0))
    m.update(inputs(0.1))
    m.update(inputs(0.2, standoff_reached=True))
    assert m.phase is MissionPhase.APPROACH
    assert m.update(inputs(0.3, target_fresh=False)) is MissionPhase.ABORT
    assert m.abort_count == 1
    assert m.update(inputs(0.4)) is MissionPhase.ABORT
    assert m.update(inputs(0.7)) is MissionPhase.ABORT
    assert m.update(inputs(0.95)) is MissionPhase.STANDOFF


def test_estimator_divergence_aborts():
    m = Mission()
    m.update(inputs(0.0))
    m.update(inputs(0.1))
    assert m.update(inputs(0.2, estimator_healthy=False)) is MissionPhase.ABORT


def test_link_loss_returns_to_connect():
    m = Mission()
    m.update(inputs(0.0))
    m.update(inputs(0.1))
    assert m.update(inputs(0.2, link_connected=False)) is MissionPhase.CONNECT
    assert m.history[-1][2] == "vehicle link lost"


def test_leaving_the_geofence_hands_over_for_good():
    m = Mission()
    m.update(inputs(0.0))
    m.update(inputs(0.1))
    assert m.phase is MissionPhase.STANDOFF
    assert m.update(inputs(0.2, inside_geofence=False)) is MissionPhase.HANDOVER
    assert m.update(inputs(0.3)) is MissionPhase.HANDOVER


def test_takeover_is_refused_outside_the_geofence():
    m = Mission()
    m.update(inputs(0.0))
    assert m.update(inputs(0.1, inside_geofence=False)) is MissionPhase.WAIT_TARGET
    assert m.update(inputs(0.2)) is MissionPhase.STANDOFF


def test_a_release_ends_the_mission_from_any_flying_phase_and_a_capture_after_it_changes_nothing():
    for reach in ("standoff", "approach", "abort"):
        m = Mission(MissionSettings(standoff_dwell_s=0.1))
        m.update(inputs(0.0))
        m.update(inputs(0.1))
        if reach == "approach":
            m.update(inputs(0.2, standoff_reached=True))
            m.update(inputs(0.35, standoff_reached=True))
        elif reach == "abort":
            m.update(inputs(0.2, target_fresh=False))
        assert m.phase.value == reach
        assert m.update(inputs(1.0, released=True)) is MissionPhase.RELEASED
        # final: the target, the link, a capture report (whoever flies it now may dock by hand) change nothing
        assert m.update(inputs(1.1, released=False)) is MissionPhase.RELEASED
        assert m.update(inputs(1.2, captured=True)) is MissionPhase.RELEASED
        assert m.update(inputs(1.3, link_connected=False)) is MissionPhase.RELEASED
        m.restart(2.0, "vehicle clock reset")   # only a reboot of the autopilot starts it again
        assert m.phase is MissionPhase.CONNECT


def test_a_release_before_the_mission_flies_is_not_a_phase_change():
    m = Mission()
    assert m.update(inputs(0.0, link_connected=False, released=True)) is MissionPhase.CONNECT
    assert m.update(inputs(0.1, target_fresh=False, released=True)) is MissionPhase.WAIT_TARGET
