"""Outputs of the bag verbs under failure: SIGINT and SIGTERM during ``process`` and a full file
system under ``process`` and ``record`` leave no temporaries, and ``record`` keeps every
complete chunk readable. Real files on a small tmpfs (mounted when the tests run as root and
may mount), otherwise a file-size limit (RLIMIT_FSIZE with SIGXFSZ ignored)."""

from __future__ import annotations

import contextlib
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import ros_helpers
from bag_helpers import FIXTURE, ROOT, general_setpoints, run_cli, write_setpoint_bag
from test_bag_replay import Verb

from hybrid_robot_dynamics.bag.reader import BagReader


@contextlib.contextmanager
def small_fs(path: Path, size_kib: int):
    """A directory on which writes fail after about ``size_kib`` KiB: a tmpfs of that size,
    or None when mounting is not possible (use :func:`fsize_limit` then)."""
    path.mkdir()
    mounted = False
    if os.geteuid() == 0:
        p = subprocess.run(['mount', '-t', 'tmpfs', '-o', f'size={size_kib}k', 'tmpfs',
                            str(path)], capture_output=True, text=True)
        mounted = p.returncode == 0
    try:
        yield mounted
    finally:
        if mounted:
            subprocess.run(['umount', '-l', str(path)], capture_output=True)


def fsize_limit(nbytes: int):
    def apply():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))
    return apply


def _big_bag(path: Path, n: int) -> Path:
    stamps, state = general_setpoints(n, dt_ns=1_000_000)
    return write_setpoint_bag(path, stamps, state)


@pytest.fixture(scope='module')
def big_bag(tmp_path_factory):
    return _big_bag(tmp_path_factory.mktemp('big') / 'big', 60_000)


def _leftovers(d: Path) -> list[str]:
    return sorted(x for x in os.listdir(d) if x != 'in')


@pytest.mark.parametrize('sig,rc', [(signal.SIGTERM, 128 + signal.SIGTERM),
                                    (signal.SIGINT, 130)])
def test_process_interrupted_leaves_nothing(big_bag, tmp_path, sig, rc):
    out = tmp_path / 'out'
    proc = subprocess.Popen([sys.executable, '-m', 'hybrid_robot_dynamics', 'process',
                             str(big_bag), '-o', str(out), '--csv', str(tmp_path / 'o.csv')],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        ros_helpers.wait_until(lambda: any('partial' in x for x in os.listdir(tmp_path))
                               or proc.poll() is not None, 60, 'process to start writing')
        time.sleep(0.2)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == rc, err
    assert 'Traceback' not in err
    assert os.listdir(tmp_path) == [], os.listdir(tmp_path)


def test_process_on_a_full_disk_leaves_nothing(tmp_path):
    stamps, state = general_setpoints(3000, dt_ns=1_000_000)
    bag = write_setpoint_bag(tmp_path / 'in', stamps, state)
    small = tmp_path / 'small'
    with small_fs(small, 64) as mounted:
        cmd = [sys.executable, '-m', 'hybrid_robot_dynamics', 'process', str(bag), '-o',
               str(small / 'out'), '--csv', str(small / 'out.csv')]
        p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120,
                           preexec_fn=None if mounted else fsize_limit(64 * 1024))
        assert p.returncode == 2, p.stderr
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and 'Traceback' not in p.stderr, p.stderr
        assert str(small) in lines[0] and ('No space left' in lines[0]
                                           or 'too large' in lines[0]), lines[0]
        assert os.listdir(small) == [], os.listdir(small)


def test_record_on_a_full_disk_keeps_the_complete_chunks(tmp_path):
    small = tmp_path / 'small'
    with small_fs(small, 96) as mounted:
        bag = small / 'rec'
        rec = _record(bag, mounted)
        play = Verb('play', FIXTURE, '--topics', '/setpoint', '--wait-for-subscribers', '20',
                    '--loop')
        try:
            rc = rec.wait(60)
        finally:
            play.stop()
        err = rec.stderr()
        lines = [ln for ln in err.strip().splitlines() if not ln.startswith('record: ')]
        assert rc == 2, err
        assert len(lines) == 1 and 'Traceback' not in err, err
        assert str(bag) in lines[0] and 'recording stopped' in lines[0], err
        assert 'No space left' in lines[0] or 'too large' in lines[0], err
        assert 'metadata.yaml' in lines[0]
        assert (bag / 'metadata.yaml').is_file()
        p = run_cli('info', bag)
        assert p.returncode == 0, p.stderr
        with BagReader(bag) as r:
            n = r.topic('/setpoint').message_count
        assert n > 20
        assert f'Messages:          {n}' in p.stdout
        p = run_cli('process', bag, '-o', tmp_path / 'out')
        assert p.returncode == 0, p.stderr
        assert f'processed {n} of {n} setpoints' in p.stdout


class _Rec(Verb):
    def __init__(self, bag: Path, limit: int | None):
        import tempfile
        self.err = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(
            [str(ros_helpers.executable('hybrid_robot_dynamics')), 'record', '-o', str(bag),
             '/setpoint', '--compression', 'none', '--flush-interval', '0.1'],
            env=ros_helpers.ros_env(), stdout=subprocess.DEVNULL, stderr=self.err,
            stdin=subprocess.DEVNULL, preexec_fn=None if limit is None else fsize_limit(limit))


def _record(bag: Path, mounted: bool) -> _Rec:
    return _Rec(bag, None if mounted else 96 * 1024)
