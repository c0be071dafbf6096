"""Two "machines" on one host: network namespaces joined by a veth pair, SUBNET discovery.

Namespace A holds two hand-started ``sim`` instances (the remote machine); namespace B holds
``flap optimize --backend ros --instances 1 --instances-namespaces /hostA_0,/hostA_1``, which
starts one sim of its own beside them (one run mixing managed and running instances). Once
generation 1 is archived, ``/hostA_0`` is SIGKILLed: the optimizer notices through discovery
alone (the process is not its child), re-dispatches its chunk, and the run completes with every
individual exactly once, equal to the local backend's. The namespaces carry a SUBNET range,
never the host's own namespace; every process in them is SIGKILLed and both namespaces (and
with them the veth pair) are deleted whatever happens.

Needs root (``ip netns add``); skipped, with the reason, where that is refused.
"""

import os
import random
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

from flap_optimizer.core.archive import read_csv_columns
from flap_optimizer.core.backend import LocalBackend
from flap_optimizer.core.config import config_from_mapping
from flap_optimizer.core.experiment import run_all

ROOT = Path(__file__).resolve().parents[1]
PROFILE = ROOT / 'src' / 'flap_sim' / 'config' / 'fastdds_fast_discovery.xml'
POP = 12
SPEC = {'algorithm': {'population': POP, 'generations': 3, 'initial_population': 'seeded'},
        'protocol': {'duration_s': 3.0, 'window_s': 1.0},
        'runs': {'experiments': ['max_speed'], 'runs': 1, 'master_seed': 5},
        'evaluation': {'backend': 'ros', 'chunk_size': 2, 'goal_timeout_s': 120.0}}
#: Namespaces of this test are named PREFIX + 'a'/'b' + the pytest process's PID.
PREFIX = 'flapnt'
REMOTE = ('/hostA_0', '/hostA_1')


def _ip(*args, check=True):
    out = subprocess.run(['ip', *args], capture_output=True, text=True, timeout=30)
    if check and out.returncode != 0:
        raise RuntimeError(f'ip {" ".join(args)}: {out.stderr.strip()}')
    return out


def _pids_in(netns):
    return [int(p) for p in _ip('netns', 'pids', netns, check=False).stdout.split()]


def _kill_all_in(netns):
    """SIGKILL every process in ``netns`` (by PID), until none is left or 10 s passed."""
    deadline = time.monotonic() + 10
    while (pids := _pids_in(netns)) and time.monotonic() < deadline:
        for pid in pids:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        time.sleep(0.1)


def _delete(netns):
    _kill_all_in(netns)
    _ip('netns', 'del', netns, check=False)


def _remove_stale():
    """Namespaces of this test left by a pytest process that no longer exists (it was killed
    before its cleanup ran)."""
    for line in _ip('netns', 'list', check=False).stdout.splitlines():
        name = line.split()[0] if line.split() else ''
        match = re.fullmatch(PREFIX + r'[ab](\d+)', name)
        if match and not Path(f'/proc/{match.group(1)}').exists():
            _delete(name)


class TwoHosts:
    """Namespaces ``a`` and ``b``, a veth pair between them (10.213.7.1/30 and .2), ``lo`` up.

    The veth is created inside the namespaces, so it never appears in the host's namespace;
    deleting a namespace deletes its end of the pair, and with it the other end."""

    def __init__(self, tag):
        self.a, self.b = f'{PREFIX}a{tag}', f'{PREFIX}b{tag}'
        self.veth = (f'fva{tag}'[:15], f'fvb{tag}'[:15])
        self.procs: list[subprocess.Popen] = []

    def create(self):
        _ip('netns', 'add', self.a)
        _ip('netns', 'add', self.b)
        _ip('link', 'add', self.veth[0], 'netns', self.a, 'type', 'veth',
            'peer', 'name', self.veth[1], 'netns', self.b)
        for ns, dev, addr in ((self.a, self.veth[0], '10.213.7.1/30'),
                              (self.b, self.veth[1], '10.213.7.2/30')):
            _ip('-n', ns, 'addr', 'add', addr, 'dev', dev)
            _ip('-n', ns, 'link', 'set', 'lo', 'up')
            _ip('-n', ns, 'link', 'set', dev, 'up')

    def spawn(self, netns, argv, env, **kwargs):
        """``argv`` in ``netns`` (``ip netns exec`` execs it: the PID is the command's)."""
        proc = subprocess.Popen(['ip', 'netns', 'exec', netns, *argv], env=env,
                                stdin=subprocess.DEVNULL, **kwargs)
        self.procs.append(proc)
        return proc

    def destroy(self):
        for proc in self.procs:
            if proc.poll() is None:
                proc.kill()
        for ns in (self.a, self.b):
            _delete(ns)
        for proc in self.procs:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass


@pytest.fixture
def two_hosts():
    if shutil.which('ip') is None:
        pytest.skip('iproute2 (ip) is not installed')
    if os.geteuid() != 0:
        pytest.skip('ip netns needs root')
    _remove_stale()
    hosts = TwoHosts(os.getpid())
    try:
        try:
            hosts.create()
        except RuntimeError as err:
            pytest.skip(f'network namespaces not permitted here: {err}')
        yield hosts
    finally:
        hosts.destroy()
        names = _ip('netns', 'list', check=False).stdout
        links = _ip('-o', 'link', 'show', check=False).stdout
        assert hosts.a not in names and hosts.b not in names, names
        assert not any(v in links for v in hosts.veth), links


def _environment(tmp_path):
    """The namespaces' ROS settings: SUBNET discovery, a domain of this test, the profile."""
    env = dict(os.environ)
    here = int(env.get('ROS_DOMAIN_ID') or 0)
    env['ROS_DOMAIN_ID'] = str(random.choice([d for d in range(1, 102) if d != here]))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(PROFILE)
    env['ROS_LOG_DIR'] = str(tmp_path / 'ros_log')
    env['PYTHONUNBUFFERED'] = '1'
    return env


def _local_reference(tmp_path):
    cfg = config_from_mapping(dict(SPEC, evaluation={'backend': 'local'}))
    run_all(cfg, tmp_path / 'local', LocalBackend(1))
    run = tmp_path / 'local' / 'max_speed' / 'run0'
    cols = read_csv_columns(run / 'archive.csv')
    cols.pop('instance')
    return run, cols


@pytest.mark.ros
@pytest.mark.slow  # about 25 s on an idle 2-core machine, most of it the 5 s lease plus 3 s
def test_remote_instance_killed_on_another_network_namespace_is_redispatched(tmp_path,
                                                                             two_hosts):
    from flap_sim.orchestrator import executable

    env = _environment(tmp_path)
    spec = tmp_path / 'spec.yaml'
    spec.write_text(yaml.safe_dump(SPEC))
    out = tmp_path / 'ros'
    archive = out / 'max_speed' / 'run0' / 'archive.csv'
    t0 = time.monotonic()
    sims = {}
    for ns in REMOTE:
        with (tmp_path / f'{ns.strip("/")}.log').open('wb') as log:
            sims[ns] = two_hosts.spawn(two_hosts.a, [executable('sim'), '--ros-args', '-r',
                                                     f'__ns:={ns}', '-p', 'publish_state:=false',
                                                     '-p', 'evaluation_threads:=1'],
                                       env, stdout=log, stderr=subprocess.STDOUT)
    # the remote sims start with it: --server-wait covers their start-up
    opt = two_hosts.spawn(two_hosts.b, [sys.executable, '-m', 'flap_pipeline.cli', 'optimize',
                                        '--config', str(spec), '--out', str(out),
                                        '--instances', '1',
                                        '--instances-namespaces', ','.join(REMOTE),
                                        '--server-wait', '120'],
                          env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[tuple[float, str]] = []

    def read():
        assert opt.stdout is not None
        for line in opt.stdout:
            lines.append((time.monotonic(), line.rstrip('\n')))

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    killed_at = None
    deadline = time.monotonic() + 240
    while opt.poll() is None and time.monotonic() < deadline:
        if (killed_at is None and archive.exists()
                and len(archive.read_text().splitlines()) > POP):
            sims[REMOTE[0]].send_signal(signal.SIGKILL)
            killed_at = time.monotonic()
        time.sleep(0.005)
    if opt.poll() is None:
        opt.kill()
    opt.wait(timeout=10)
    reader.join(timeout=10)
    elapsed = time.monotonic() - t0
    text = '\n'.join(line for _, line in lines)
    assert opt.returncode == 0, text
    assert killed_at is not None, 'hostA_0 was never killed'
    assert sims[REMOTE[0]].wait(timeout=5) == -signal.SIGKILL
    assert sims[REMOTE[1]].poll() is None, 'the other remote instance died'
    # the managed instance beside them was stopped with the run: only the remote sims remain
    left = set(_pids_in(two_hosts.b))
    assert left == set(), left
    failed = [(t, line) for t, line in lines if f'sim instance {REMOTE[0]} failed (' in line]
    assert len(failed) == 1, text
    assert 'its chunk goes to another instance' in failed[0][1]
    assert not [line for line in text.splitlines() if 'failed (' in line and REMOTE[0] not in line]
    noticed_s = failed[0][0] - killed_at
    print(f'\nkill of {REMOTE[0]} noticed after {noticed_s:.1f} s ({failed[0][1]}); '
          f'run {elapsed:.1f} s from the start of the remote sims')
    assert noticed_s < 30.0

    cols = read_csv_columns(archive)
    instances = cols.pop('instance')
    managed = f'flap_{opt.pid}/sim0'
    assert len(instances) == 3 * POP  # each individual exactly once
    # generation 0: every instance, remote and managed, evaluated a chunk
    assert set(instances[:POP]) == {REMOTE[0].strip('/'), REMOTE[1].strip('/'), managed}
    assert set(instances) <= {REMOTE[0].strip('/'), REMOTE[1].strip('/'), managed}
    ref, ref_cols = _local_reference(tmp_path)
    assert cols == ref_cols
    assert (archive.parent / 'front.csv').read_text() == (ref / 'front.csv').read_text()
