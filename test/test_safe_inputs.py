"""The shared guards against hostile input: type names (msgtypes), YAML (safe_yaml) and output
paths (outputs). Each test is a failure someone could provoke from a file or the network."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from hybrid_robot_dynamics import msgtypes, outputs, safe_yaml

BOMB = textwrap.dedent('''\
    a: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]
    b: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]
    c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b]
    d: &d [*c, *c, *c, *c, *c, *c, *c, *c, *c]
    e: &e [*d, *d, *d, *d, *d, *d, *d, *d, *d]
    f: &f [*e, *e, *e, *e, *e, *e, *e, *e, *e]
    g: &g [*f, *f, *f, *f, *f, *f, *f, *f, *f]
    h: &h [*g, *g, *g, *g, *g, *g, *g, *g, *g]
    i: &i [*h, *h, *h, *h, *h, *h, *h, *h, *h]
    ''')


# -- message types ------------------------------------------------------------------------------

@pytest.mark.parametrize('name', [
    'this/msg/Zen', 'os/msg/Path', 'std_msgs/msg/float64', 'Std_msgs/msg/String',
    'std__msgs/msg/String', 'std_msgs_/msg/String', '../std_msgs/msg/String',
    'std_msgs/msg/String/x', 'std_msgs/action/String', 'std_msgs/msg/Str-ing', '',
    'x' * 300, 'std_msgs/msg/NoSuchType'])
def test_refused_type_names(name):
    with pytest.raises(msgtypes.MessageTypeError) as err:
        msgtypes.message_class(name)
    assert len(str(err.value)) < 600


def test_installed_types_resolve():
    cls = msgtypes.message_class('std_msgs/msg/Float64MultiArray')
    assert cls.__module__.startswith('std_msgs.msg')
    assert msgtypes.message_class('std_msgs/Float64MultiArray') is cls
    text = msgtypes.message_definition('geometry_msgs/msg/WrenchStamped')
    assert '\nMSG: std_msgs/Header\n' in text and '\nMSG: geometry_msgs/Wrench\n' in text


def test_planted_package_in_cwd_is_never_imported(tmp_path):
    """A package directory next to a bag, named like a message package that is not loaded
    yet, must not be imported from the current directory (nor one that shadows nothing)."""
    for pkg in ('evil_msgs', 'shape_msgs'):
        d = tmp_path / pkg / 'msg'
        d.mkdir(parents=True)
        (tmp_path / pkg / '__init__.py').write_text(
            "open('PWNED', 'w').write('x')\n")
        (d / '__init__.py').write_text("open('PWNED', 'w').write('x')\nclass Zen: pass\n")
    code = textwrap.dedent('''
        import sys
        sys.path.insert(0, '')
        from hybrid_robot_dynamics import msgtypes
        for t in ('evil_msgs/msg/Zen', 'shape_msgs/msg/Mesh'):
            try:
                cls = msgtypes.message_class(t)
                print('LOADED', t, cls.__module__)
            except msgtypes.MessageTypeError as err:
                print('REFUSED', t, err)
        ''')
    out = subprocess.run([sys.executable, '-c', code], cwd=tmp_path, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert not (tmp_path / 'PWNED').exists(), out.stdout
    assert 'REFUSED evil_msgs/msg/Zen' in out.stdout
    # shape_msgs is installed (with the ROS wheels): it loads, but from the install prefix
    assert 'LOADED shape_msgs/msg/Mesh' in out.stdout, out.stdout


def test_relative_ament_prefix_ignored(tmp_path, monkeypatch):
    share = tmp_path / 'share'
    (share / 'ament_index' / 'resource_index' / 'packages').mkdir(parents=True)
    (share / 'ament_index' / 'resource_index' / 'packages' / 'evil_msgs').write_text('')
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv('AMENT_PREFIX_PATH', os.pathsep.join(['', '.', 'share/..']))
    with pytest.raises(msgtypes.MessageTypeError, match='not an installed ROS 2 package'):
        msgtypes.package_prefix('evil_msgs')


# -- YAML ---------------------------------------------------------------------------------------

def test_billion_laughs_refused_at_once():
    assert len(BOMB) < 1024
    with pytest.raises(safe_yaml.YamlError, match='anchor'):
        safe_yaml.loads(BOMB, 'bomb.yaml')


@pytest.mark.parametrize('text, what', [
    ('a: *x', 'alias'), ('a: !!python/object/apply:os.system ["true"]', 'constructor'),
    ('a: [', 'not valid YAML'), ('{' * 5000, 'not valid YAML')])
def test_yaml_refusals(text, what):
    with pytest.raises(safe_yaml.YamlError, match=what):
        safe_yaml.loads(text, 'x.yaml')


def test_yaml_size_bound(tmp_path):
    p = tmp_path / 'big.yaml'
    p.write_text('a: "' + 'x' * 2000 + '"\n')
    with pytest.raises(safe_yaml.YamlError, match='more than the 1000'):
        safe_yaml.load_file(p, max_bytes=1000)
    assert safe_yaml.load_file(p)['a'] == 'x' * 2000


# -- output paths -------------------------------------------------------------------------------

def test_atomic_file_never_writes_through_a_symlink(tmp_path):
    victim = tmp_path / 'victim'
    victim.write_text('keep')
    (tmp_path / 'out.csv').symlink_to(victim)
    with pytest.raises(outputs.OutputError, match='symbolic link'):
        with outputs.atomic_file(tmp_path / 'out.csv') as fh:
            fh.write('x')
    assert victim.read_text() == 'keep'


def test_atomic_file_ignores_planted_temporaries(tmp_path):
    victim = tmp_path / 'victim'
    victim.write_text('keep')
    for name in ('out.csv.tmp', '.out.csv.tmp', '.out.csv.partial'):
        (tmp_path / name).symlink_to(victim)
    with outputs.atomic_file(tmp_path / 'out.csv') as fh:
        fh.write('new')
    assert victim.read_text() == 'keep'
    assert (tmp_path / 'out.csv').read_text() == 'new'
    assert not (tmp_path / 'out.csv').is_symlink()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ['victim', 'out.csv', 'out.csv.tmp', '.out.csv.tmp', '.out.csv.partial'])


def test_atomic_file_and_dir_removed_on_failure(tmp_path):
    with pytest.raises(RuntimeError):
        with outputs.atomic_file(tmp_path / 'a.csv') as fh:
            fh.write('half')
            raise RuntimeError('boom')
    with pytest.raises(RuntimeError):
        with outputs.atomic_dir(tmp_path / 'bag') as d:
            (d / 'x').write_text('half')
            raise RuntimeError('boom')
    assert list(tmp_path.iterdir()) == []


def test_full_disk_leaves_nothing(tmp_path):
    """RLIMIT_FSIZE stands in for a full disk: the write fails, the temporary goes, one line
    names the path."""
    code = textwrap.dedent(f'''
        import resource, signal, sys
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
        from hybrid_robot_dynamics import outputs
        try:
            with outputs.atomic_file({str(tmp_path / 'big.csv')!r}) as fh:
                for _ in range(1000):
                    fh.write('x' * 100)
        except outputs.OutputError as err:
            print(err)
            sys.exit(3)
        ''')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 3, out.stderr
    assert str(tmp_path / 'big.csv') in out.stdout
    assert list(tmp_path.iterdir()) == []


def test_sigterm_removes_temporary(tmp_path):
    code = textwrap.dedent(f'''
        import sys, time
        from hybrid_robot_dynamics import outputs
        with outputs.exit_on_signals():
            with outputs.atomic_file({str(tmp_path / 'slow.csv')!r}) as fh:
                fh.write('partial')
                fh.flush()
                print('writing', flush=True)
                time.sleep(30)
        ''')
    proc = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == 'writing'
    assert len(list(tmp_path.iterdir())) == 1
    proc.terminate()
    rc = proc.wait(timeout=30)
    assert rc == 128 + 15, proc.stderr.read()
    assert 'Traceback' not in proc.stderr.read()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize('rel', ['bag', 'bag/bag_0.mcap', 'bag/sub/x.csv', 'link', 'link/x'])
def test_outputs_over_inputs_refused(tmp_path, rel):
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'bag_0.mcap').write_bytes(b'data')
    (tmp_path / 'link').symlink_to(bag)
    with pytest.raises(outputs.OutputError, match='input'):
        outputs.check_outputs([tmp_path / 'out', tmp_path / rel], [bag])
    assert (bag / 'bag_0.mcap').read_bytes() == b'data'


def test_outputs_distinct(tmp_path):
    outputs.check_outputs([tmp_path / 'a', tmp_path / 'b', None], [tmp_path / 'in'])
    with pytest.raises(outputs.OutputError, match='twice'):
        outputs.check_outputs([tmp_path / 'a', tmp_path / 'x' / '..' / 'a'], [])
