"""The shared guards against hostile input: type names (msgtypes), YAML (safe_yaml) and output
paths (outputs). Each test is a failure someone could provoke from a file or the network."""

from __future__ import annotations

import math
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


# -- YAML values as ROS 2 reads them (rcl's params parser: bool words, then an int64 as
# strtol reads it, then a double as strtod reads it, else a string) ---------------------------

BIG = '1' * 5000
"""An integer of 5,000 digits: more than Python converts (4,300) and than a double holds."""


@pytest.mark.parametrize('text, expected', [
    ('1e1', 10.0), ('1.0e9', 1.0e9), ('1e-6', 1e-6), ('1E+3', 1000.0), ('-2.5', -2.5),
    ('1.', 1.0), ('.5', 0.5), ('+1', 1), ('-0', 0), ('2', 2), ('0x10', 16), ('-0x10', -16),
    ('010', 8), ('08', 8.0), ('0x1p3', 8.0),
    ('9223372036854775807', 9223372036854775807),
    ('-9223372036854775808', -9223372036854775808),
    ('9223372036854775808', 9223372036854775808.0),      # past int64: strtod's double
    ('1' * 300, float('1' * 300)),
    (BIG, BIG), ('1e999', '1e999'), ('1e-999', '1e-999'),  # out of range: a string, as rcl
    ('1_0', '1_0'), ('1:30', '1:30'), ('0o10', '0o10'), ('0b1', '0b1'), ('0x', '0x'),
    ('2001-12-14', '2001-12-14'), ('.', '.'), ('1e', '1e'),
    ('y', True), ('Yes', True), ('ON', True), ('true', True), ('n', False), ('off', False),
    ('FALSE', False), ('tRUE', 'tRUE'), ('null', 'null'), ('~', '~'),
    ("'1e1'", '1e1'), ('"true"', 'true'), ('[1e1, 2, y]', [10.0, 2, True]),
    ('{a: 1e1}', {'a': 10.0}),
])
def test_ros_scalars_are_read_as_ros2_reads_them(text, expected):
    from hybrid_robot_dynamics import params
    name, value = params.parse_override('x:=' + text)
    assert name == 'x'
    assert value == expected and type(value) is type(expected), (value, expected)


@pytest.mark.parametrize('text, check', [
    ('.nan', math.isnan), ('nan', math.isnan), ('NaN', math.isnan), ('nan(1)', math.isnan),
    ('.inf', lambda x: x == math.inf), ('-.Inf', lambda x: x == -math.inf),
    ('Infinity', lambda x: x == math.inf), ('-inf', lambda x: x == -math.inf)])
def test_ros_special_floats(text, check):
    from hybrid_robot_dynamics import params
    value = params.parse_override('x:=' + text)[1]
    assert isinstance(value, float) and check(value), value


def test_ros_keys_stay_names():
    doc = safe_yaml.loads('on: 1\ny: 2\n1e1: 3\n', 'k.yaml', scalars='ros')
    assert doc == {'on': 1, 'y': 2, '1e1': 3}


def test_a_huge_integer_is_one_yaml_error_everywhere(tmp_path):
    for scalars in ('ros', 'yaml'):
        value = safe_yaml.loads(f'a: {BIG}\n', 'big.yaml', scalars=scalars)['a'] \
            if scalars == 'ros' else None
        if scalars == 'ros':
            assert value == BIG      # strtod overflows: a string, as rcl reads it
        else:
            with pytest.raises(safe_yaml.YamlError, match='5000 digits'):
                safe_yaml.loads(f'a: {BIG}\n', 'big.yaml', scalars=scalars)
    with pytest.raises(safe_yaml.YamlError, match='digits'):
        safe_yaml.loads(f'a: 0x{"f" * 5000}\n', 'big.yaml')


def test_the_pure_python_scanner_is_not_used(monkeypatch):
    """A 1 MB document of 60,000 keys cost 4 s of CPU (40 s on a slower machine) in PyYAML's
    pure-Python scanner; libyaml's parser reads it in a fraction of that. The scanner must
    not be reached at all (every document, params and metadata alike)."""
    import yaml
    if not getattr(yaml, '__with_libyaml__', False):
        pytest.skip('PyYAML was built without libyaml: the pure-Python parser is all there is')

    def refuse(*args, **kwargs):
        raise AssertionError('the pure-Python YAML scanner was used')

    monkeypatch.setattr(yaml.scanner.Scanner, 'fetch_more_tokens', refuse)
    text = ''.join(f'k{i}: {i}\n' for i in range(60_000))
    for scalars in ('ros', 'yaml'):
        doc = safe_yaml.loads(text, 'keys.yaml', scalars=scalars)
        assert len(doc) == 60_000 and doc['k59999'] == 59_999


@pytest.mark.parametrize('text, what', [
    ('a: &x 1\nb: 2\n', 'anchor'), ('[' * 2000 + ']' * 2000, 'not valid YAML'),
    ('a: !!python/name:os.system 1', 'constructor'),
    ('a: 1\n---\nb: 2\n', 'document')])
def test_yaml_refusals_under_libyaml(text, what):
    for scalars in ('ros', 'yaml'):
        with pytest.raises(safe_yaml.YamlError, match=what):
            safe_yaml.loads(text, 'x.yaml', scalars=scalars)


# -- input files: regular files only, read with a bound ----------------------------------------

def test_inputs_refuse_what_is_not_a_regular_file(tmp_path):
    from hybrid_robot_dynamics import inputs
    fifo = tmp_path / 'fifo'
    os.mkfifo(fifo)
    link = tmp_path / 'link'
    link.symlink_to(fifo)
    for path, what in ((fifo, 'FIFO'), (link, 'FIFO'), ('/dev/zero', 'character device'),
                       (tmp_path, 'directory'), ('/proc/self/status', '/proc'),
                       (tmp_path / 'missing', 'No such file')):
        with pytest.raises(inputs.InputError, match=what) as err:
            inputs.read_input(path, 1000)
        assert str(err.value).startswith(os.fspath(path) + ': ')


def test_inputs_are_read_with_a_byte_bound(tmp_path):
    from hybrid_robot_dynamics import inputs
    p = tmp_path / 'f'
    p.write_bytes(b'x' * 1000)
    assert inputs.read_input(p, 1000) == b'x' * 1000
    with pytest.raises(inputs.InputError, match='more than the 999'):
        inputs.read_input(p, 999)
    # a file that grows after the open is cut at the bound, too
    with inputs.open_input(p, 1500) as fh:
        p.write_bytes(b'y' * 5000)
        with pytest.raises(inputs.InputError, match='more than the 1500'):
            fh.read()
