"""The whole system over DDS: acc run, in-process equivalence, replay, failures, Ctrl-C.

Every run uses its own ROS domain (ACC_RUN_DOMAIN_ID) and the tests check that no node
process of that domain is left behind.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from procs import domain_processes as _domain_procs

from acc_msgs_py import contract
from acc_msgs_py.bag import BagReader, read_messages
from acc_msgs_py.publish_log import read_publish_log, read_publish_rows
from acc_sim.scenario import load_scenario

ACC = [sys.executable, '-m', 'acc_bringup.cli']


def _env(domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env['ACC_RUN_DOMAIN_ID'] = str(domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return env


def _commands(bag: Path) -> list[tuple[int, float]]:
    return [(s, float(m.accel.linear.x))
            for _t, s, m in read_messages(bag, [contract.ACCEL_CMD.name])]


def _outside_trained_range(bag: Path) -> int:
    """Estimates in the bag whose mean lies outside the models' 1-25 m training range."""
    return sum(not 1.0 <= float(m.pose.pose.position.x) <= 25.0
               for _t, _s, m in read_messages(bag, [contract.HEADWAY.name]))


@pytest.fixture(scope='module')
def dds_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """One short lockstep run over DDS with the shipped model, shared by the tests below."""
    from acc_perception.checkpoint import DEFAULT_CHECKPOINT
    checkpoint = DEFAULT_CHECKPOINT
    out = tmp_path_factory.mktemp('run') / 'short'
    domain = 211
    # the renamed scenario reaches sim_node through DIR/scenario.yaml, which acc run
    # writes and the node loads (nothing else changes: the in-process run below uses the
    # plain file)
    proc = subprocess.run([*ACC, 'run', '--scenario', 'short', '--set', 'name=short_dds',
                           '--out', str(out), '--checkpoint', str(checkpoint)],
                          env=_env(domain), capture_output=True, text=True, timeout=600,
                          check=False)
    return {'out': out, 'proc': proc, 'domain': domain, 'checkpoint': checkpoint}


def _sim_scenario_names(bag: Path) -> set[str]:
    """The scenario names sim_node reported in its /diagnostics."""
    return {kv.value for _t, _s, m in read_messages(bag, [contract.DIAGNOSTICS.name])
            for st in m.status if st.name == 'acc/sim' for kv in st.values
            if kv.key == 'scenario'}


def test_short_run_records_every_contract_topic(dds_run: dict[str, Any]) -> None:
    """The bag holds every contract topic with the expected counts; the summary is sane."""
    proc, out = dds_run['proc'], dds_run['out']
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert 'all nodes up' in proc.stdout and 'collision: no' in proc.stdout
    reader = BagReader(out / 'bag')
    assert not reader.truncated
    counts = {t: s.count for t, s in reader.topics.items()}
    frames = 40
    for topic in (contract.LEFT_IMAGE, contract.RIGHT_IMAGE, contract.LEFT_INFO,
                  contract.RIGHT_INFO, contract.EGO_ODOM, contract.GT_HEADWAY,
                  contract.GT_LEAD_ODOM, contract.HEADWAY, contract.HEADWAY_MEMBERS,
                  contract.CLOCK):
        assert counts[topic.name] == frames, topic.name
    assert counts[contract.ACCEL_CMD.name] == 8   # ticks at scenario t = 0, 0.5, ... 3.5 s
    assert counts[contract.SPEED_CMD.name] == 8   # lockstep: one command per tick
    assert counts[contract.LEAD_STATE.name] == frames     # one lead state per estimate
    assert counts[contract.SET_SPEED.name] == 1
    assert counts[contract.DIAGNOSTICS.name] > frames
    assert _sim_scenario_names(out / 'bag') == {'short_dds'}
    # the folder records the scenario as run, overrides included
    assert (load_scenario(out / 'scenario.yaml').to_dict()
            == load_scenario('short', ['name=short_dds']).to_dict())
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['collision'] is False
    assert summary['missed_deadlines'] == {'estimates': 0, 'commands': 0}
    # the safe profile's filter solves from the first estimate: every tick is a solve
    assert summary['min_headway_m'] > 0 and summary['solve_time_us']['count'] == 8
    assert summary['controller_fallback_ticks'] == 0
    assert summary['lead_state']['count'] == frames
    # perception's WARN count of out-of-range estimates agrees with the estimates recorded
    assert summary['estimates_outside_trained_range'] == _outside_trained_range(out / 'bag')
    assert (out / 'run.png').stat().st_size > 20_000
    # the simulator logged its waits; the summary says what DDS added above inference
    waits = [json.loads(x) for x in (out / 'latency.jsonl').read_text().splitlines()]
    assert len(waits) == frames and sum(w['command_s'] is not None for w in waits) == 8
    dds = summary['dds_overhead']
    assert dds['frames_joined'] == frames - 1
    assert dds['command_above_inference_ms']['count'] == 7
    assert 0 < dds['estimate_above_inference_ms']['median'] \
        < dds['command_above_inference_ms']['median']
    # perception and the controller logged when they published each frame's estimate and
    # command: each publish() called after the frame's publication began and before the
    # message reached the simulator (the return can come later on a busy host)
    published = {k: read_publish_log(out / name, k, 'called') for k, name in (
        ('estimate', 'published_estimates.jsonl'), ('command', 'published_commands.jsonl'))}
    starts = {w['stamp_ns']: w['frame_mono_ns'] for w in waits}
    assert set(published['estimate']) == set(starts)
    assert set(published['command']) == {w['stamp_ns'] for w in waits if w['command_s']}
    for w in waits:
        for what in ('estimate', 'command'):
            if w[f'{what}_s'] is not None:
                sent = (published[what][w['stamp_ns']] - w['frame_mono_ns']) / 1e9
                assert 0 < sent < w[f'{what}_s'], (what, w, sent)
    assert dds['estimate_published_above_inference_ms']['count'] == frames - 1
    assert dds['command_published_above_inference_ms']['count'] == 7
    assert dds['estimate_published_above_inference_ms']['median'] \
        < dds['estimate_above_inference_ms']['median']
    # the latency budget's marks, in path order on every frame: the pair received after
    # the frame's publication began, then converted, taken, inferred and published; the
    # command's estimate received after its publish() was called, then its tick
    rows = {k: read_publish_rows(out / name, k) for k, name in (
        ('estimate', 'published_estimates.jsonl'), ('command', 'published_commands.jsonl'))}
    for w in waits:
        e = rows['estimate'][w['stamp_ns']]
        assert w['frame_mono_ns'] <= w['image_called_mono_ns'] < e['called'], (w, e)
        assert w['frame_mono_ns'] < e['received'] <= e['converted'] <= e['taken'] \
            <= e['inferred'] <= e['called'] <= e['returned'], (w, e)
        if w['command_s'] is not None:
            c = rows['command'][w['stamp_ns']]
            assert e['called'] < c['received'] <= c['solving'] <= c['called'] \
                <= c['returned'], (e, c)
    budget = dds['budget']
    assert [r['count'] for r in budget['stages']] == [frames - 1] * 7 + [7] * 4
    # the inference stage between the marks holds the node's own timing of it
    check = budget['inference_mark_minus_reported_ms']
    assert check['count'] == frames - 1 and -0.01 < check['median'] < 1.0, check
    assert not _domain_procs(dds_run['domain'])


def _lead_states(bag: Path) -> list[tuple[int, float, float]]:
    return [(s, float(m.pose.pose.position.x), float(m.twist.twist.linear.x))
            for _t, s, m in read_messages(bag, [contract.LEAD_STATE.name])]


def _trajectory(bag: Path) -> np.ndarray:
    """(stamp, true gap, ego speed) per frame."""
    gaps = {s: float(m.range) for _t, s, m in read_messages(bag, [contract.GT_HEADWAY.name])}
    speeds = {s: float(m.twist.twist.linear.x)
              for _t, s, m in read_messages(bag, [contract.EGO_ODOM.name])}
    assert set(gaps) == set(speeds)
    return np.array([(s, gaps[s], speeds[s]) for s in sorted(gaps)])


def test_lockstep_ticks_are_solved_before_their_clock(dds_run: dict[str, Any]) -> None:
    """The controller solves a lockstep tick once its estimate and odometry are in, not
    when the simulator's clock (sent after the estimate reached it) arrives: its
    diagnostics count such ticks, and no tick's wait ran out."""
    assert dds_run['proc'].returncode == 0, dds_run['proc'].stdout + dds_run['proc'].stderr
    counts = [{kv.key: kv.value for kv in st.values}
              for _t, _s, m in read_messages(dds_run['out'] / 'bag', [contract.DIAGNOSTICS.name])
              for st in m.status if st.name == contract.DIAG_CONTROLLER]
    last = [c for c in counts if 'lockstep_early_ticks' in c][-1]
    assert int(last['ticks']) == 8
    # on a loaded machine a tick's odometry can come after its clock: that tick is then
    # solved on the clock, so not every tick need be early
    assert 1 <= int(last['lockstep_early_ticks']) <= 8
    assert int(last['lockstep_wait_timeouts']) == 0


def test_in_process_gives_the_same_commands(dds_run: dict[str, Any], tmp_path: Path) -> None:
    """acc run --in-process reproduces the DDS run (shipped model): the same commands to
    1e-6 m/s^2, the same true gap and ego speed at every frame, and the controller node's
    /acc/lead over DDS equals the in-process engine's."""
    out = tmp_path / 'ip'
    proc = subprocess.run([*ACC, 'run', '--scenario', 'short', '--out', str(out), '--in-process',
                           '--checkpoint', str(dds_run['checkpoint'])], capture_output=True,
                          text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    dds, ip = _commands(dds_run['out'] / 'bag'), _commands(out / 'bag')
    assert [s for s, _ in dds] == [s for s, _ in ip]
    np.testing.assert_allclose([a for _, a in ip], [a for _, a in dds], atol=1e-6, rtol=0)
    traj_dds, traj_ip = _trajectory(dds_run['out'] / 'bag'), _trajectory(out / 'bag')
    assert traj_dds.shape == traj_ip.shape == (40, 3)
    np.testing.assert_allclose(traj_ip, traj_dds, atol=1e-6, rtol=0)
    lead_dds, lead_ip = _lead_states(dds_run['out'] / 'bag'), _lead_states(out / 'bag')
    assert len(lead_dds) == len(lead_ip) == 40
    np.testing.assert_allclose(np.array(lead_ip), np.array(lead_dds), atol=1e-6, rtol=0)
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['collision'] is False
    assert summary['estimates_outside_trained_range'] == _outside_trained_range(out / 'bag')
    assert 'dds_overhead' not in summary and not (out / 'latency.jsonl').exists()


def test_every_input_topic_remapped(dds_run: dict[str, Any], tmp_path: Path) -> None:
    """The graph with every input topic renamed (as a vehicle stack would name them),
    through acc run --remap, and every node on rclpy's EventsExecutor (acc run
    --executor events): the same commands as the plain run (default executor), and the
    bag keeps the contract names."""
    out = tmp_path / 'remapped'
    remaps = [f'{t.name}:=/stack{t.name}' for t in (
        contract.LEFT_IMAGE, contract.RIGHT_IMAGE, contract.EGO_ODOM, contract.SET_SPEED,
        contract.HEADWAY, contract.ACCEL_CMD)]
    proc = subprocess.run([*ACC, 'run', '--scenario', 'short', '--set', 'name=short_dds',
                           '--out', str(out), '--checkpoint', str(dds_run['checkpoint']),
                           '--executor', 'events', *[x for r in remaps for x in ('--remap', r)]],
                          env=_env(212), capture_output=True, text=True, timeout=600,
                          check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    dds, remapped = _commands(dds_run['out'] / 'bag'), _commands(out / 'bag')
    assert len(remapped) == 8
    np.testing.assert_allclose([a for _, a in remapped], [a for _, a in dds], atol=1e-6, rtol=0)
    assert '/stack/vehicle/odom' not in BagReader(out / 'bag').topics
    assert not _domain_procs(212)


def test_replay_reproduces_estimates(dds_run: dict[str, Any], tmp_path: Path) -> None:
    """Replaying the run's bag through perception gives the recorded estimates to 1e-5 m."""
    out = tmp_path / 'replay'
    proc = subprocess.run([*ACC, 'replay', str(dds_run['out'] / 'bag'), '--out', str(out),
                           '--checkpoint', str(dds_run['checkpoint'])], env=_env(212),
                          capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    def est(bag: Path) -> dict[int, float]:
        return {s: float(m.pose.pose.position.x)
                for _t, s, m in read_messages(bag, [contract.HEADWAY.name])}
    a, b = est(dds_run['out'] / 'bag'), est(out / 'bag')
    assert a.keys() == b.keys() and len(a) == 40
    assert max(abs(a[k] - b[k]) for k in a) <= 1e-5
    assert json.loads((out / 'summary.json').read_text())['estimation']['count'] == 40
    assert not _domain_procs(212)


def test_replay_of_a_foreign_bag(tiny_checkpoint: Path, tmp_path: Path) -> None:
    """A bag written directly with rosbags (not our writer) replays as long as it carries
    the contract topics."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    Image = ts.types['sensor_msgs/msg/Image']
    Header = ts.types['std_msgs/msg/Header']
    Time = ts.types['builtin_interfaces/msg/Time']
    path = tmp_path / 'foreign'
    rng = np.random.default_rng(0)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {t: w.add_connection(t, 'sensor_msgs/msg/Image', typestore=ts)
                 for t in (contract.LEFT_IMAGE.name, contract.RIGHT_IMAGE.name)}
        for k in range(5):
            stamp = 1_000_000_000 + k * 100_000_000
            data = rng.integers(0, 255, 224 * 224 * 3, dtype=np.uint8)
            for _topic, conn in conns.items():
                msg = Image(header=Header(stamp=Time(sec=stamp // 10 ** 9,
                                                     nanosec=stamp % 10 ** 9), frame_id='cam'),
                            height=224, width=224, encoding='rgb8', is_bigendian=0, step=672,
                            data=data)
                # log times are receive times here, not header stamps
                w.write(conn, stamp + 3_000_000 + k, ts.serialize_cdr(msg, msg.__msgtype__))
    out = tmp_path / 'out'
    proc = subprocess.run([*ACC, 'replay', str(path), '--out', str(out), '--checkpoint',
                           str(tiny_checkpoint)], env=_env(213), capture_output=True, text=True,
                          timeout=600, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    stamps = [s for _t, s, _m in read_messages(out / 'bag', [contract.HEADWAY.name])]
    assert stamps == [1_000_000_000 + k * 100_000_000 for k in range(5)]


def _wait_for(pred: Any, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.2)
    return False


def _start_run(tiny_checkpoint: Path, out: Path, domain: int) -> subprocess.Popen[str]:
    return subprocess.Popen([*ACC, 'run', '--scenario', 'step', '--out', str(out),
                             '--checkpoint', str(tiny_checkpoint)], env=_env(domain),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def test_node_death_stops_the_run(tiny_checkpoint: Path, tmp_path: Path) -> None:
    """Killing perception mid-run stops every node and reports the dead node."""
    domain, out = 214, tmp_path / 'death'
    run = _start_run(tiny_checkpoint, out, domain)
    try:
        assert _wait_for(lambda: (out / 'logs' / 'sim_node.log').exists()
                         and 'progress' in (out / 'logs' / 'sim_node.log').read_text(), 180)
        victims = [p for p in _domain_procs(domain)
                   if b'perception_node' in Path(f'/proc/{p}/cmdline').read_bytes()]
        assert victims
        os.kill(victims[0], signal.SIGKILL)
        stdout, _ = run.communicate(timeout=120)
    finally:
        if run.poll() is None:
            run.kill()
    assert run.returncode == 1
    assert 'perception_node died with exit status -9' in stdout
    assert not _domain_procs(domain)


def test_ctrl_c_leaves_a_complete_bag(tiny_checkpoint: Path, tmp_path: Path) -> None:
    """SIGINT to acc run stops the graph and leaves a closed, readable bag."""
    domain, out = 215, tmp_path / 'sigint'
    run = _start_run(tiny_checkpoint, out, domain)
    try:
        assert _wait_for(lambda: (out / 'logs' / 'sim_node.log').exists()
                         and 'progress' in (out / 'logs' / 'sim_node.log').read_text(), 180)
        time.sleep(1.0)
        run.send_signal(signal.SIGINT)
        stdout, _ = run.communicate(timeout=120)
    finally:
        if run.poll() is None:
            run.kill()
    assert run.returncode == 130, stdout
    reader = BagReader(out / 'bag')
    assert not reader.truncated
    counts = {t: s.count for t, s in reader.topics.items()}
    assert counts[contract.LEFT_IMAGE.name] >= 1
    assert not _domain_procs(domain)


def _statuses(bag: Path, name: str) -> list[tuple[int, dict[str, str]]]:
    return [(s, {kv.key: kv.value for kv in st.values})
            for _t, s, m in read_messages(bag, [contract.DIAGNOSTICS.name])
            for st in m.status if st.name == name]


def test_outage_and_restart_over_dds(tmp_path: Path) -> None:
    """acc run --fault: the step scenario's approach (ego 20 m/s, lead 15 m/s, 25 m
    apart) in real time with the shipped ensemble: perception frozen for 3 s (4-7 s),
    then killed and started again (9 s), then the controller killed (30 s). The run goes
    on; the controller's stale-estimate fallback engages within one control period of
    the estimate timeout, holds through the outage, and control resumes only on
    estimates younger than the timeout; the restarted perception node publishes again
    and the controller solves on it; once the controller is dead, the simulated vehicle
    interface brakes on its command timeout; no collision; faults.json says when each
    fault was applied; lockstep refuses faults."""
    out = tmp_path / 'outage'
    proc = subprocess.run([*ACC, 'run', '--scenario', 'step', '--set', 'duration_s=33',
                           '--mode', 'realtime', '--out', str(out),
                           '--fault', 'perception_node:stop@4', '--fault',
                           'perception_node:cont@7', '--fault', 'perception_node:restart@9',
                           '--fault', 'controller_node:kill@30'],
                          env=_env(216), capture_output=True, text=True, timeout=600,
                          check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    applied = json.loads((out / 'faults.json').read_text())['applied']
    assert [(a['node'], a['outcome']) for a in applied] == [
        ('perception_node', 'stopped'), ('perception_node', 'continued'),
        ('perception_node', 'restarted'), ('controller_node', 'killed')]
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['collision'] is False
    bag = out / 'bag'
    estimates = sorted(s / 1e9 for _t, s, _m in read_messages(bag, [contract.HEADWAY.name]))
    ticks = [(s / 1e9, v) for s, v in _statuses(bag, contract.DIAG_CONTROLLER)]
    timeout_s, period_s = 1.0, contract.CONTROL_PERIOD_S
    # the outage as the controller saw it: the last estimate before the freeze and the
    # first after it (wall-clock fault times, simulated stamps: read them from the bag)
    pairs = list(zip(estimates, estimates[1:], strict=False))
    gaps = [(a, b) for a, b in pairs if b - a > 2.0]
    assert gaps, pairs[:5]                   # the freeze
    last, resumed = gaps[0]
    assert 2.5 <= resumed - last <= 4.5      # about 3 s without an estimate
    late = [(t, v) for t, v in ticks if last + timeout_s < t < resumed]
    assert late and late[0][0] <= last + timeout_s + period_s + 1e-6
    assert all(v['status'] == 'stale_estimate' for _t, v in late), late
    # every solved tick used an estimate younger than the timeout
    solved = [(t, v) for t, v in ticks if v['status'] == 'solved']
    assert all(float(v['estimate_age_s']) <= timeout_s for _t, v in solved)
    assert any(t > resumed for t, _v in solved)
    # the restart: the killed node starts again and loads its model while the graph runs
    # on the same 2 cores, a pause of several seconds (importing torch and preparing the
    # model: up to about 8 s on the developers' machine, 14 s on a CI machine under the
    # suite's load; the controller is killed at 30 s, well after the node is back)
    restarts = [(a, b) for a, b in pairs if a >= resumed and b - a > 0.5]
    assert restarts, [(a, b) for a, b in pairs if a >= resumed and b - a > 0.2]
    restart_last, restart_resumed = restarts[-1]
    assert any(t > restart_resumed for t, _v in solved), (restarts, ticks[-5:])
    # the controller's death (at most 30.2 s of simulated time: the fault clock starts at
    # the simulator's first frame and the simulation never runs ahead of the wall clock):
    # no command timeout before it, through the restart too, and one after it
    sim = [(s / 1e9, v) for s, v in _statuses(bag, contract.DIAG_SIM)]
    assert all(v['command_timeouts'] == '0' for t, v in sim if t < 29.5), sim
    assert sim[-1][1]['command_timeouts'] == '1', sim[-3:]
    assert not _domain_procs(216)
    refused = subprocess.run([*ACC, 'run', '--scenario', 'short', '--out', str(tmp_path / 'x'),
                              '--fault', 'perception_node:kill@1'], env=_env(216),
                             capture_output=True, text=True, timeout=120, check=False)
    assert refused.returncode == 1 and '--fault needs --mode realtime' in refused.stdout


def test_lead_state_over_dds_meets_the_step_target(tmp_path: Path) -> None:
    """Issue #14's target, over DDS: the step scenario in lockstep with the defaults (the
    shipped default model, the ``safe`` profile). The summary reports ``/acc/lead``'s
    relative-speed RMSE over the in-range part (the controller calls the lead in range
    and the true gap is within the trained 25 m) below 0.5 m/s, with its 2-sigma
    coverage at least 0.9; the same figure follows from the bag alone, the truth taken
    from the simulator's topics at each lead state's stamp."""
    out = tmp_path / 'step'
    proc = subprocess.run([*ACC, 'run', '--scenario', 'step', '--out', str(out)],
                          env=_env(217), capture_output=True, text=True, timeout=600,
                          check=False)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    lead = json.loads((out / 'summary.json').read_text())['lead_state']
    assert lead['in_range_count'] > 300, lead
    assert lead['rel_speed_rmse_in_range_mps'] < 0.5, lead
    assert lead['rel_speed_coverage_2sigma_in_range'] >= 0.9, lead

    def by_stamp(topic: str) -> dict[int, Any]:
        return {m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec: m
                for _t, _s, m in read_messages(out / 'bag', [topic])}

    ego, truth = by_stamp(contract.EGO_ODOM.name), by_stamp(contract.GT_LEAD_ODOM.name)
    gap = by_stamp(contract.GT_HEADWAY.name)
    errors = [m.twist.twist.linear.x - (truth[s].twist.twist.linear.x
                                        - ego[s].twist.twist.linear.x)
              for s, m in by_stamp(contract.LEAD_STATE.name).items()
              if m.child_frame_id == contract.LEAD_IN_RANGE and gap[s].range <= 25.0]
    assert len(errors) == lead['in_range_count']
    assert float(np.sqrt(np.mean(np.square(errors)))) == pytest.approx(
        lead['rel_speed_rmse_in_range_mps'], abs=1e-6)
    assert not _domain_procs(217)
