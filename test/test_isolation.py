"""The ROS domain allocator: two processes never share an id; one process keeps its id."""

import subprocess
import sys

from hybrid_robot_dynamics.ros import isolation

CHILD = ('import sys, time; from hybrid_robot_dynamics.ros.isolation import private_domain_id;'
         'print(private_domain_id(), flush=True); sys.stdin.read()')


def test_processes_hold_distinct_domains_while_alive():
    mine = isolation.private_domain_id()
    assert mine == isolation.private_domain_id()
    assert mine in isolation.DOMAIN_IDS
    kids = [subprocess.Popen([sys.executable, '-c', CHILD], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True) for _ in range(3)]
    try:
        ids = [int(k.stdout.readline()) for k in kids]
    finally:
        for k in kids:
            k.communicate('', timeout=30)
    assert len(set(ids + [mine])) == 4, (mine, ids)


def test_isolate_keeps_a_user_domain_only_when_asked():
    env = {'ROS_DOMAIN_ID': '42'}
    assert isolation.isolate(dict(env), keep_user_domain=True)['ROS_DOMAIN_ID'] == '42'
    got = isolation.isolate(dict(env))
    assert got['ROS_DOMAIN_ID'] == str(isolation.private_domain_id())
    assert got['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
