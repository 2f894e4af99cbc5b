"""The supervisor: a_{k-1} against the kinematics, history selection and the watchdog."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acc_controller.errors import InputError, ParameterError
from acc_controller.prediction import Estimate
from acc_controller.supervisor import (
    NS,
    Supervisor,
    SupervisorParams,
    TickStatus,
    effective_accel,
    emergency_brake_needed,
)
from acc_sim.plant import PlantParams, VehicleState, kinematic_step


def test_effective_accel_makes_prop2_exact() -> None:
    """With 0.5 s commands a1, a2 over Dt = 1 s, a_eff = (a1 + 3 a2)/4 recovers the true
    relative speed from two exact headways (lead at constant speed)."""
    a1, a2, v_lead = -2.0, 1.0, 15.0
    assert effective_accel([(0, a1), (NS // 2, a2)], 0, NS) == pytest.approx((a1 + 3 * a2) / 4)
    ego, dt = VehicleState(0.0, 18.0, 0.0), 0.001
    lead_x = 20.0
    for k in range(1000):
        ego = kinematic_step(ego, a1 if k < 500 else a2, dt)
    lead_x += v_lead * 1.0
    d0, d1 = 20.0, lead_x - ego.position_m
    a_eff = effective_accel([(0, a1), (NS // 2, a2)], 0, NS)
    rel = (d1 - d0) / 1.0 - a_eff * 1.0 / 2
    assert rel == pytest.approx(v_lead - ego.speed_mps, abs=1e-6)
    # the naive choice (last command) is wrong by (a2 - a1)/8 * Dt... here 0.375 m/s
    naive = (d1 - d0) / 1.0 - a2 / 2
    assert abs(naive - (v_lead - ego.speed_mps)) > 0.3


def test_effective_accel_edge_cases() -> None:
    """No commands is zero; a single command is itself."""
    assert effective_accel([], 0, NS) == 0.0
    assert effective_accel([(0, 1.5)], 0, NS) == pytest.approx(1.5)
    assert effective_accel([(-NS, 0.7)], 0, NS) == pytest.approx(0.7)


def _feed(sup: Supervisor, t_end_s: float, *, headway: float = 30.0, speed: float = 15.0) -> None:
    for k in range(int(t_end_s * 10) + 1):
        s = k * NS // 10
        sup.add_estimate(s, headway - 0.5 * k / 10, 0.2)
        sup.set_speed(s, speed)


def _feed_until(sup: Supervisor, now_ns: int, seconds: float, *, headway: float,
                var: float, speed: float) -> None:
    """Constant estimates and speeds at 10 Hz over the ``seconds`` before ``now_ns``
    (excluded), checked against the receiver's clock ``now_ns``."""
    for k in range(int(seconds * 10)):
        t = now_ns - int(seconds * NS) + k * NS // 10
        sup.add_estimate(t, headway, var, now_ns=now_ns)
        sup.set_speed(t, speed, now_ns=now_ns)


def test_uses_estimate_dt_earlier() -> None:
    """At t = 2 s the previous estimate is the one at 1 s (gap = Dt)."""
    sup = Supervisor()
    _feed(sup, 2.0)
    r = sup.tick(2 * NS)
    assert r.status is TickStatus.SOLVED and r.gap_s == pytest.approx(1.0)


def test_startup_uses_shorter_gap_then_none() -> None:
    """Before 1 s of history the oldest estimate >= min_gap is used; with none, brake."""
    sup = Supervisor()
    _feed(sup, 0.5)
    r = sup.tick(NS // 2)
    assert r.status is TickStatus.SOLVED and r.gap_s == pytest.approx(0.5)
    sup2 = Supervisor()
    sup2.add_estimate(0, 30.0, 0.2)
    sup2.set_speed(0, 15.0)
    r2 = sup2.tick(NS // 10)
    assert r2.status is TickStatus.NO_HISTORY and r2.accel_mps2 < 0


def test_watchdog_stale_estimate_and_missing_odometry() -> None:
    """No estimate, a stale one, or no odometry -> fallback braking, flagged."""
    sup = Supervisor()
    assert sup.tick(0).status is TickStatus.NO_ESTIMATE
    _feed(sup, 1.0)
    r = sup.tick(int(2.5 * NS))
    assert r.status is TickStatus.STALE_ESTIMATE and r.accel_mps2 == -2.0
    sup2 = Supervisor()
    for k in range(11):
        sup2.add_estimate(k * NS // 10, 30.0, 0.2)
    r2 = sup2.tick(NS)
    assert r2.status is TickStatus.NO_ODOMETRY and r2.accel_mps2 < 0
    sup3 = Supervisor()
    _feed(sup3, 1.0, headway=8.0)
    assert sup3.tick(int(2.5 * NS)).accel_mps2 == -6.0   # inside d_s: brake hard


def test_bad_inputs_are_counted() -> None:
    """NaN estimates, headways outside [0, 1000] m and negative speeds raise InputError
    and are counted."""
    sup = Supervisor()
    with pytest.raises(InputError):
        sup.add_estimate(0, math.nan, 1.0)
    with pytest.raises(InputError):
        sup.set_speed(0, -3.0)
    with pytest.raises(InputError):
        sup.set_set_speed(math.inf)
    assert sup.rejected_inputs == 3
    for mean in (-5.0, 2000.0):                 # a headway outside [0, 1000] m
        with pytest.raises(InputError, match='outside'):
            sup.add_estimate(0, mean, 1.0)
    assert sup.rejected_inputs == 5 and sup.newest_estimate_ns is None
    sup.add_estimate(0, 0.0, 1.0)               # the edges are headways
    sup.add_estimate(1, 1000.0, 1.0)


def test_out_of_order_estimates_are_sorted() -> None:
    """A late estimate is inserted in stamp order."""
    sup = Supervisor(params=SupervisorParams())
    for s in (0, 2, 1):
        sup.add_estimate(s * NS // 10, 30.0, 0.1)
    assert sup.newest_estimate_ns == 2 * NS // 10
    assert np.all(np.diff([e[0] for e in sup._estimates]) > 0)


def test_plant_step_unused_import_guard() -> None:
    """PlantParams defaults match the controller's acceleration limits."""
    assert PlantParams().accel_min_mps2 == Supervisor().mpc.params.accel_min_mps2


def test_emergency_rule_by_hand() -> None:
    """Closing at 6 m/s with a 1 s dead time and a_min = -6 needs 6 + 3 = 9 m."""
    assert emergency_brake_needed(Estimate(8.9, 0.0), -6.0, -6.0, 2.0, 1.0)
    assert not emergency_brake_needed(Estimate(9.1, 0.0), -6.0, -6.0, 2.0, 1.0)
    # the pessimistic headway uses z sigma: 10 m with sigma 0.5 m and z = 2 is 9 m
    assert emergency_brake_needed(Estimate(10.0, 0.25), -6.0, -6.0, 2.5, 1.0)
    assert not emergency_brake_needed(Estimate(10.0, 0.25), -6.0, -6.0, 1.5, 1.0)
    # an opening gap never needs it, however close
    assert not emergency_brake_needed(Estimate(0.5, 0.0), 1.0, -6.0, 2.0, 1.0)


def _closing(sup: Supervisor) -> None:
    """A lead 12 m ahead closing at 8 m/s, ego at 20 m/s, set speed 20 m/s."""
    for k in range(11):
        s = k * NS // 10
        sup.add_estimate(s, 20.0 - 8.0 * k / 10, 0.04)
        sup.set_speed(s, 20.0)


def test_emergency_layer_overrides_a_weak_mpc_action() -> None:
    """Off (the paper): the MPC's own command. On: a_min, flagged, with the reason."""
    paper = Supervisor()
    _closing(paper)
    r = paper.tick(NS)
    assert r.status is TickStatus.SOLVED and r.accel_mps2 > -6.0 + 1e-3
    guarded = Supervisor(params=SupervisorParams(emergency_brake=True))
    _closing(guarded)
    g = guarded.tick(NS)
    assert g.status is TickStatus.EMERGENCY_BRAKE and g.accel_mps2 == -6.0
    assert 'closing at 8.0 m/s' in g.detail and g.mpc is not None
    # with a far lead the layer stays out of the way
    calm = Supervisor(params=SupervisorParams(emergency_brake=True))
    _feed(calm, 2.0)
    assert calm.tick(2 * NS).status is TickStatus.SOLVED


@pytest.mark.parametrize('field', ['emergency_sigma', 'emergency_reaction_s'])
def test_emergency_parameters_validated(field: str) -> None:
    """Negative z or dead time is refused, naming the parameter."""
    with pytest.raises(ParameterError, match=field):
        SupervisorParams(**{field: -1.0})


def test_hole_in_history_is_reported_not_filled_with_the_oldest() -> None:
    """With 3 s of estimates but none within the tolerance of Dt before the newest, the
    closest one is used with its own gap and the tick says so (history_gap); the oldest
    estimate in the history (3 s back) is not taken silently."""
    sup = Supervisor()
    for k in range(31):
        s = k * NS // 10
        if not 1.75 <= k / 10 <= 2.25:
            sup.add_estimate(s, 30.0 - 0.5 * k / 10, 0.2)
        sup.set_speed(s, 15.0)
    r = sup.tick(3 * NS)
    assert r.status is TickStatus.HISTORY_GAP and not r.status.fallback
    assert r.gap_s == pytest.approx(1.3) or r.gap_s == pytest.approx(0.7)
    assert 'no estimate within' in r.detail and r.mpc is not None and r.mpc.ok
    # the relative speed of that gap is right (constant closing at 0.5 m/s)
    assert r.mpc.rel_speed_now_mps == pytest.approx(-0.5, abs=1e-9)
    ok = Supervisor()
    _feed(ok, 3.0)
    assert ok.tick(3 * NS).status is TickStatus.SOLVED


def _safe(range_m: float = 50.0) -> Supervisor:
    """The safe profile with a perception range of ``range_m`` (50 m: the 30 m leads of
    these tests are in range; the range's own behaviour is tested separately)."""
    from acc_controller.profiles import profile_params
    return Supervisor(profile_params('safe'),
                      SupervisorParams(lead_range_max_m=range_m, no_lead_min_m=3 * range_m))


def test_filter_solves_from_the_first_frame() -> None:
    """prediction: filter needs no history: one estimate and one speed give a solved
    tick, planned from the filter's state with its wide relative-speed prior."""
    sup = _safe()
    sup.add_estimate(0, 20.0, 0.2)
    sup.set_speed(0, 15.0)
    r = sup.tick(0)
    assert r.status is TickStatus.SOLVED and r.lead is not None
    assert r.lead.p_rr == pytest.approx(sup.filter.params.initial_rel_speed_std_mps ** 2,
                                        rel=0.05)
    # the paper's profile cannot solve this tick
    paper = Supervisor()
    paper.add_estimate(0, 40.0, 0.2)
    paper.set_speed(0, 15.0)
    assert paper.tick(0).status is TickStatus.NO_HISTORY


def test_filter_predicts_through_a_dropout_and_counts_late_estimates() -> None:
    """Estimates stop for 0.6 s (within the timeout): the ticks still solve from the
    predicted state, with a wider gap variance; an estimate older than the filter's
    time is counted as late and not fused."""
    sup = _safe()
    for k in range(21):
        s = k * NS // 10
        sup.add_estimate(s, 30.0 - 0.1 * k, 0.1)        # closing at 1 m/s
        sup.set_speed(s, 15.0)
    r0 = sup.tick(2 * NS)
    for k in range(21, 27):
        sup.set_speed(k * NS // 10, 15.0)
    r1 = sup.tick(int(2.6 * NS))
    assert r0.status is r1.status is TickStatus.SOLVED
    assert r0.lead is not None and r1.lead is not None
    assert r1.lead.p_dd > r0.lead.p_dd
    assert r1.lead.gap_m == pytest.approx(r0.lead.gap_m + 0.6 * r0.lead.rel_speed_mps,
                                          abs=0.05)
    sup.add_estimate(int(1.55 * NS), 28.0, 0.1)
    assert sup.filter is not None and sup.filter.late == 1


def test_filter_ego_acceleration_from_odometry() -> None:
    """The filter's known input is the ego acceleration the odometry shows, interpolated
    between readings; without odometry at the stamps it is the commands' mean."""
    sup = _safe()
    for k in range(11):
        sup.set_speed(k * NS // 10, 10.0 + 0.2 * k)     # +2 m/s^2
    assert sup.ego_accel(NS // 20, NS // 2) == pytest.approx(2.0)
    empty = _safe()
    empty._commands = [(0, -1.0), (NS // 2, 1.0)]
    assert empty.ego_accel(0, NS) == pytest.approx(0.0)


def test_ego_acceleration_where_odometry_covers_part_of_the_interval() -> None:
    """Late odometry: the speed change over the covered part is the odometry's, the
    commands' only over the rest (the whole interval from the commands read a slower
    lead where the ego did not follow them). Checked against the integral by hand."""
    sup = _safe()
    for k in range(6):
        sup.set_speed(k * NS // 10, 10.0 + 0.2 * k)     # +2 m/s^2 up to 0.5 s
    sup._commands = [(0, -1.0), (int(0.7 * NS), -3.0)]
    # [0.1, 0.5] from odometry (+0.8 m/s), [0.5, 0.7] at -1, [0.7, 0.9] at -3
    late = sup.ego_accel(NS // 10, int(0.9 * NS))
    assert late == pytest.approx((0.8 - 0.2 - 0.6) / 0.8)
    # odometry starting after the interval's start: commands before its first reading
    sup2 = _safe()
    for k in range(3, 8):
        sup2.set_speed(k * NS // 10, 10.0 + 0.2 * k)    # +2 m/s^2 from 0.3 s to 0.7 s
    sup2._commands = [(0, 1.0)]
    assert sup2.ego_accel(0, int(0.7 * NS)) == pytest.approx((0.3 + 0.8) / 0.7)
    # no overlap at all: the commands' mean, as before
    assert sup2.ego_accel(int(0.8 * NS), int(1.2 * NS)) == pytest.approx(1.0)
    # still limited to the vehicle's range
    sup2._commands = [(0, 1.0), (int(0.8 * NS), -50.0)]
    assert sup2.ego_accel(int(0.5 * NS), int(1.5 * NS)) == sup2.mpc.params.accel_min_mps2


def test_speeds_and_set_speeds_out_of_range() -> None:
    """An odometry speed above 100 m/s is rejected (it overflowed the cost before); a set
    speed above v_max is clamped and counted; a late odometry reading does not move the
    speed back."""
    sup = _safe()
    with pytest.raises(InputError):
        sup.set_speed(0, 1e300)
    sup.set_set_speed(1e6)
    assert sup.set_speed_mps == sup.mpc.params.speed_max_mps and sup.clamped_set_speeds == 1
    sup.set_speed(2 * NS, 10.0)
    sup.set_speed(NS, 5.0)
    assert sup.speed_mps == 10.0 and sup.speed_stamp_ns == 2 * NS


def test_future_stamps_and_a_clock_that_jumps_back() -> None:
    """An estimate stamped an hour ahead of the receiver's clock is rejected and counted
    (it no longer prunes the history); odometry stamped in the future does not keep the
    watchdog quiet; a clock jumping back (a restarted simulation) resets the histories
    and the ticks solve again on the new estimates."""
    sup = Supervisor()
    _feed(sup, 2.0)
    with pytest.raises(InputError, match='future'):
        sup.add_estimate(3600 * NS, 30.0, 0.2, now_ns=2 * NS)
    assert sup.tick(2 * NS).status is TickStatus.SOLVED
    odd = _safe()
    odd.add_estimate(0, 30.0, 0.2)
    odd.set_speed(100 * NS, 15.0)
    assert odd.tick(0).status is TickStatus.NO_ODOMETRY
    jump = _safe()
    for k in range(100):
        jump.add_estimate(k * NS // 10 + 60 * NS, 30.0, 0.2)
        jump.set_speed(k * NS // 10 + 60 * NS, 15.0)
    assert jump.tick(int(69.9 * NS)).status is TickStatus.SOLVED
    for k in range(11):
        jump.add_estimate(k * NS // 10, 30.0, 0.2)
        jump.set_speed(k * NS // 10, 15.0)
    r = jump.tick(NS)
    assert jump.time_resets == 1 and r.status is TickStatus.SOLVED


def test_stamps_outside_the_clock_window_are_refused() -> None:
    """Given the receiver's clock: odometry stamped an hour ahead is refused (as the
    newest reading it made every later one look late, and the controller braked on
    stale odometry for that hour); an estimate or odometry stamped an hour ago, or at 0,
    is refused too instead of passing for a clock that jumped back (which reset every
    history and the filter); the next tick solves and no history was reset."""
    sup = _safe()
    now = 100 * NS
    _feed_until(sup, now, 3.0, headway=30.0, var=0.2, speed=15.0)
    for stamp in (now + 3600 * NS, now - 3600 * NS, 0):
        with pytest.raises(InputError, match='future|past'):
            sup.set_speed(stamp, 15.0, now_ns=now)
        with pytest.raises(InputError, match='future|past'):
            sup.add_estimate(stamp, 30.0, 0.2, now_ns=now)
    sup.add_estimate(now, 30.0, 0.2, now_ns=now)
    sup.set_speed(now, 15.0, now_ns=now)
    assert sup.tick(now).status is TickStatus.SOLVED
    assert sup.time_resets == 0 and sup.rejected_inputs == 6


def _drive(sup: Supervisor, readings: list[tuple[float, float]], speed: float,
           t0_s: float = 0.0) -> list[object]:
    """Feed 10 Hz (mean, var) readings with a constant ego speed, ticking every 0.5 s;
    return the tick results."""
    out = []
    for k, (mean, var) in enumerate(readings):
        t = int((t0_s + k / 10) * NS)
        sup.add_estimate(t, mean, var)
        sup.set_speed(t, speed)
        if k % 5 == 0:
            out.append(sup.tick(t))
    return out


def test_beyond_range_readings_are_not_distances() -> None:
    """Without a track, readings beyond the 25 m range (or of no lead) start none: the
    tick plans against a virtual lead at the range's edge (at the ego's speed by
    default, standing with range_edge_lead: standing, which then brakes), the reports
    say what the readings read as, and /acc/lead's state is the edge as a lower bound
    with an unknown relative speed."""
    from acc_msgs_py.lead_status import LeadStatus

    sup = _safe(25.0)
    results = _drive(sup, [(45.0, 150.0)] * 11, 20.0)
    r = results[-1]
    assert r.status is TickStatus.SOLVED and 'beyond the range' in r.detail
    assert r.lead is not None and r.lead.gap_m == 25.0 and r.lead.rel_speed_mps == 0.0
    assert sup.filter is not None and sup.filter.full is None and sup.filter.updates == 0
    assert sup.lead_status is LeadStatus.BEYOND_RANGE and sup.beyond_range_estimates == 11
    assert r.accel_mps2 >= 0.0                       # nothing seen closing: cruise
    report = sup.fuse_ready()
    assert report == []                              # every reading already processed
    standing = Supervisor(_safe().mpc.params, SupervisorParams(range_edge_lead='standing'))
    r2 = _drive(standing, [(45.0, 150.0)] * 11, 20.0)[-1]
    assert r2.accel_mps2 < -1.0 and r2.lead is not None and r2.lead.rel_speed_mps == -20.0
    empty = _safe(25.0)
    r3 = _drive(empty, [(120.0, 900.0)] * 6, 15.0)[-1]
    assert empty.lead_status is LeadStatus.NO_LEAD and r3.detail.startswith('no lead')
    with pytest.raises(ParameterError, match='range_edge_lead'):
        SupervisorParams(range_edge_lead='fast')
    with pytest.raises(ParameterError, match='no_lead_min_m'):
        SupervisorParams(lead_range_max_m=25.0, no_lead_min_m=20.0)


def test_fuse_ready_reports_status_and_edge_state() -> None:
    """Each processed reading is reported with its status; a beyond-range reading
    without a track reports the range edge with the reading's variance and the prior's
    relative-speed variance."""
    from acc_msgs_py.lead_status import LeadStatus

    sup = _safe(25.0)
    sup.add_estimate(0, 12.0, 0.2)
    sup.add_estimate(NS // 10, 50.0, 200.0)
    sup.set_speed(NS // 10, 10.0)
    reports = sup.fuse_ready()
    assert [r.status for r in reports] == [LeadStatus.IN_RANGE, LeadStatus.BEYOND_RANGE]
    assert reports[1].state.gap_m > 25.0        # the track, truncated at the range
    fresh = _safe(25.0)
    fresh.add_estimate(0, 50.0, 200.0)
    fresh.set_speed(0, 10.0)
    (rep,) = fresh.fuse_ready()
    sr = fresh.lead_filter.params.initial_rel_speed_std_mps
    assert rep.state == (0, 25.0, 0.0, 200.0, 0.0, sr * sr)


def test_a_lead_leaving_the_range_is_tracked_then_dropped() -> None:
    """A lead pulling away from 20 m at 3 m/s leaves the 25 m range: the track coasts
    on the censored readings (gap above 25 m, still pulling away), and 2 s later it is
    dropped and the tick plans to the range's edge; a lead coming back into range
    starts a new track at once."""
    sup = _safe(25.0)
    ego = 15.0
    readings = [(20.0 + 0.3 * k, 0.2) for k in range(17)] + [(40.0, 100.0)] * 10
    results = _drive(sup, readings, ego)
    coasting = results[-1]
    assert coasting.lead is not None and coasting.lead.gap_m > 25.0
    assert coasting.lead.rel_speed_mps > 1.0 and 'range edge' not in coasting.detail
    assert sup.filter is not None and sup.filter.beyond_updates == 9   # k = 17..25 by the tick
    later = _drive(sup, [(40.0, 100.0)] * 21, ego, t0_s=2.7)
    assert sup.filter.full is None and sup.filter.drops == 1
    assert 'range edge' in later[-1].detail
    back = _drive(sup, [(22.0, 0.3)] * 3, ego, t0_s=4.8)
    assert sup.filter.full is not None and back[-1].lead is not None
    assert back[-1].lead.gap_m == pytest.approx(22.0, abs=1.0)


def test_paper_profile_takes_every_reading_as_given() -> None:
    """The paper's formulation is unchanged by the range logic: its MPC uses a far,
    uncertain reading as the Gaussian it is."""
    paper = Supervisor()
    results = _drive(paper, [(45.0, 150.0)] * 21, 15.0)
    assert results[-1].status is TickStatus.SOLVED and results[-1].lead is None


def test_an_odometry_jump_leaves_the_qp_solvable() -> None:
    """Two odometry readings 3 ms apart, 0 then 20 m/s (both accepted), made a kinematic
    acceleration of thousands of m/s^2: the delay compensation planned from 87 m/s and
    the QP was infeasible (found by the node's property test on a slower machine). The
    acceleration is now limited to the vehicle's, and the tick solves."""
    sup = _safe()
    now = 100 * NS
    _feed_until(sup, now, 2.0, headway=40.0, var=1.0, speed=20.0)
    sup.set_speed(now - 3_000_000, 0.0, now_ns=now)
    sup.set_speed(now, 20.0, now_ns=now)
    sup.add_estimate(now, 40.0, 1.0, now_ns=now)
    p = sup.mpc.params
    assert p.accel_min_mps2 <= sup.ego_accel(now - NS // 10, now) <= p.accel_max_mps2
    r = sup.tick(now)
    assert r.status is TickStatus.SOLVED, r.detail


def test_a_speed_above_v_max_is_braked_back_not_infeasible() -> None:
    """Odometry up to 100 m/s is accepted, but v_max is 34 m/s: full braking cannot get
    there in one step, and the speed rows used to make the QP infeasible. They are now
    never tighter than full braking reaches, so the plan brakes hard."""
    from acc_controller.lead_filter import LeadState
    from acc_controller.mpc import StochasticMpc
    from acc_controller.profiles import profile_params

    mpc = StochasticMpc(profile_params('safe'))
    state = LeadState(0, 80.0, 0.0, 1.0, 0.0, 1.0)
    r = mpc.solve_state(state, 1.0, 0.0, 60.0, 20.0)
    assert r.ok, r.status
    assert r.command_mps2 == pytest.approx(mpc.params.accel_min_mps2, abs=1e-3)
