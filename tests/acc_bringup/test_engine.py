"""The in-process closed loop with a perception outage (issue #15's watchdog case)."""

from __future__ import annotations

from pathlib import Path

from acc_bringup.engine import EnsemblePerception, run_in_process
from acc_msgs_py import contract
from acc_msgs_py.bag import read_messages
from acc_perception.inference import HeadwayEstimator
from acc_sim.scenario import load_scenario


def test_a_3_s_perception_outage_in_the_step_scenario(tmp_path: Path) -> None:
    """The step scenario (shipped ensemble, safe profile) with perception silent from
    20 to 23 s: the stale-estimate fallback engages at the first tick past the 1 s
    estimate timeout (within one control period of it), holds for the rest of the
    outage, and control resumes on fresh estimates only once they come back; no
    collision."""
    scenario = load_scenario('step')
    res = run_in_process(scenario, tmp_path / 'bag',
                         perception=EnsemblePerception(HeadwayEstimator(None)),
                         record_images=False, outage_s=(20.0, 23.0))
    assert res.collision_time_s is None
    offset = 0.5   # simulated time starts one control period after scenario time 0
    ticks = []
    for _t, stamp, msg in read_messages(tmp_path / 'bag', [contract.DIAGNOSTICS.name]):
        for st in msg.status:
            if st.name == contract.DIAG_CONTROLLER:
                values = {kv.key: kv.value for kv in st.values}
                ticks.append((round(stamp / 1e9 - offset, 3), values['status'],
                              float(values['estimate_age_s'])))
    stale = [t for t, status, _age in ticks if status == 'stale_estimate']
    assert stale == [21.0, 21.5, 22.0, 22.5]
    last_estimate = 19.9   # the last frame before the outage (10 Hz camera)
    assert last_estimate + 1.0 < stale[0] <= last_estimate + 1.0 + 0.5
    # outside the stale window every tick solves, on an estimate of its own frame
    after = [(t, status, age) for t, status, age in ticks if t >= 23.0]
    assert after and all(status == 'solved' and age == 0.0 for _t, status, age in after)
    assert all(status == 'solved' for t, status, _a in ticks if 1.0 <= t < 21.0)
