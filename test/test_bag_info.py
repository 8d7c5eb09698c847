"""``info`` prints on stdout what Jazzy's ``ros2 bag info`` prints, and on stderr one warning
line where the messages in the files disagree with what it printed.

The expected texts come from rosbag2's Jazzy sources, field by field: ``rosbag2_cpp::Info``
(``metadata.yaml`` when the bag directory has one, else the storage plugin's metadata of the
one file), ``rosbag2_storage::MetadataIo`` (the YAML fields, the bag size of the directory),
the MCAP plugin's ``read_metadata`` (the Statistics record, the channels, ``ros_distro`` from
the ``rosbag2`` metadata records) and ``rosbag2_py::format_bag_meta_data`` (the layout;
Python's ``print`` adds the last newline). The bags in ``test/data/rosbag2`` are rosbag2's own
test bags.
"""

from __future__ import annotations

import shutil
import struct
import subprocess

import pytest
from bag_helpers import DATA, assert_one_line_error, general_setpoints, run_cli, write_setpoint_bag
from mcap.writer import IndexType, Writer

from hybrid_robot_dynamics.bag import info as info_mod
from hybrid_robot_dynamics.bag import layout

UTC = {'TZ': 'UTC'}
ROSBAG2 = DATA / 'rosbag2'
PAD = ' ' * 19

WBAG_TOPICS = [('HHH', 726), ('GGG', 731), ('FFF', 772), ('EEE', 804), ('CCC', 742),
               ('DDD', 753), ('BBB', 742), ('AAA', 804)]


def _info(path):
    p = run_cli('info', path, env=UTC)
    assert p.returncode == 0, p.stderr
    return p


def _topic(name, type_name, count):
    return f'Topic: {name} | Type: {type_name} | Count: {count} | Serialization Format: cdr'


def test_wbag_prints_its_metadata_yaml_and_warns_about_the_times():
    """rosbag2_py's ``wbag``: metadata.yaml says start 2623 ns, duration 411 ns; its messages
    span 1000 .. 2998 ns. Jazzy prints the YAML's figures."""
    p = _info(ROSBAG2 / 'wbag')
    files = ('\n' + PAD).join(f'wbag_{i}.mcap' for i in range(5))
    topics = ('\n' + PAD).join(_topic(n, 'std_msgs/msg/String', c) for n, c in WBAG_TOPICS)
    assert p.stdout == (
        '\n'
        f'Files:             {files}\n'
        'Bag size:          153.3 KiB\n'
        'Storage id:        mcap\n'
        'ROS Distro:        unknown\n'
        'Duration:          0.000000411s\n'
        'Start:             Jan  1 1970 00:00:00.000002623 (0.000002623)\n'
        'End:               Jan  1 1970 00:00:00.000003034 (0.000003034)\n'
        'Messages:          6074\n'
        f'Topic information: {topics}\n'
        'Service:           0\n'
        'Service information: \n')
    (line,) = p.stderr.splitlines()
    assert line.startswith('warning: ') and 'metadata.yaml' in line
    assert 'starting_time 2623 ns (the messages: 1000 ns)' in line, line
    assert 'duration 411 ns (the messages: 1998 ns)' in line, line
    assert 'message_count' not in line and 'AAA' not in line, line


SERVICES_TEXT = (
    'Storage id:        mcap\n'
    'ROS Distro:        unknown\n'
    'Duration:          0.070653944s\n'
    'Start:             Nov  7 2023 08:30:36.270074454 (1699345836.270074454)\n'
    'End:               Nov  7 2023 08:30:36.340728398 (1699345836.340728398)\n'
    'Messages:          2\n'
    'Topic information: '
    + _topic('/events/write_split', 'rosbag2_interfaces/msg/WriteSplitEvent', 0) + '\n'
    + PAD + _topic('/test_topic1', 'test_msgs/msg/Strings', 1) + '\n'
    + PAD + _topic('/test_topic2', 'test_msgs/msg/Strings', 1) + '\n'
    'Service:           2\n'
    'Service information: Service: /test_service1 | Type: test_msgs/srv/BasicTypes | '
    'Event Count: 4 | Serialization Format: cdr\n'
    + ' ' * 21 + 'Service: /test_service2 | Type: test_msgs/srv/BasicTypes | '
    'Event Count: 4 | Serialization Format: cdr\n'
    '\n')


def test_services_end_with_the_blank_line_jazzy_prints():
    bag = ROSBAG2 / 'bag_with_topics_and_service_events'
    p = _info(bag)
    assert p.stdout == ('\n'
                        'Files:             bag_with_topics_and_service_events.mcap\n'
                        'Bag size:          16.4 KiB\n' + SERVICES_TEXT)
    assert p.stderr == ''


def test_one_file_is_the_mcap_plugins_metadata():
    """The single file: its Statistics record, its channels in the order rosbag2's MCAP
    plugin iterates them (a libstdc++ std::unordered_map of channel ids 1..5: 5, 4, 3, 2, 1),
    the file's size, the path as given."""
    f = ROSBAG2 / 'bag_with_topics_and_service_events' / 'bag_with_topics_and_service_events.mcap'
    p = _info(f)
    assert p.stdout == ('\n'
                        f'Files:             {f}\n'
                        'Bag size:          13.0 KiB\n' + SERVICES_TEXT)
    assert p.stderr == ''
    f = ROSBAG2 / 'talker' / 'talker.mcap'
    p = _info(f)
    lines = p.stdout.splitlines()
    assert lines[2] == 'Bag size:          12.6 KiB'
    assert lines[9:12] == [
        'Topic information: ' + _topic('/topic', 'std_msgs/msg/String', 10),
        PAD + _topic('/parameter_events', 'rcl_interfaces/msg/ParameterEvent', 0),
        PAD + _topic('/rosout', 'rcl_interfaces/msg/Log', 10)]
    p = _info(ROSBAG2 / 'talker')    # the directory: metadata.yaml's order
    assert p.stdout.splitlines()[9:12] == [
        'Topic information: ' + _topic('/topic', 'std_msgs/msg/String', 10),
        PAD + _topic('/rosout', 'rcl_interfaces/msg/Log', 10),
        PAD + _topic('/parameter_events', 'rcl_interfaces/msg/ParameterEvent', 0)]
    assert p.stdout.splitlines()[2] == 'Bag size:          14.2 KiB'


def _serialized(version: int, distro: str | None) -> str:
    info = layout.BagMetadata(topics=[], files=[], ros_distro=distro or '').to_dict()[
        'rosbag2_bagfile_information']
    info['version'] = version
    if distro is None:
        del info['ros_distro']
    return layout.dump_yaml(info)


def _file_with_metadata(path, records, *, summary=True):
    with open(path, 'wb') as fh:
        w = Writer(fh, index_types=IndexType.ALL if summary else IndexType.NONE,
                   repeat_channels=summary, repeat_schemas=summary, use_statistics=summary,
                   use_summary_offsets=summary)
        w.start(profile='ros2', library='test')
        sid = w.register_schema('std_msgs/msg/String', 'ros2msg', b'string data')
        cid = w.register_channel('/a', 'cdr', sid)
        for i in range(3):
            w.add_message(cid, 10 + i, b'\x00\x01\x00\x00\x01\x00\x00\x00\x00', 10 + i, i)
        for rec in records:
            w.add_metadata('rosbag2', rec)
        w.add_metadata('other', {'ROS_DISTRO': 'rolling'})
        w.finish()
    return path


@pytest.mark.parametrize('summary', [True, False])
@pytest.mark.parametrize('records,distro', [
    ([{'serialized_metadata': _serialized(9, 'jazzy')}], 'jazzy'),
    ([{'serialized_metadata': _serialized(9, 'iron')},
      {'serialized_metadata': _serialized(9, 'jazzy')}], 'jazzy'),
    ([{'serialized_metadata': _serialized(9, 'jazzy')}, {'ROS_DISTRO': 'humble'}], 'humble'),
    ([{'serialized_metadata': _serialized(9, 'jazzy')},
      {'serialized_metadata': _serialized(5, None)}], 'jazzy'),
    ([{'ROS_DISTRO': 'humble', 'serialized_metadata': _serialized(9, 'jazzy')}], 'humble'),
    ([{'serialized_metadata': ''}], 'unknown'),
    ([], 'unknown'),
])
def test_ros_distro_of_one_file(tmp_path, records, distro, summary):
    """As the MCAP plugin's read_metadata: every ``rosbag2`` record in turn, its
    ``serialized_metadata`` decoded (``ros_distro`` from version 8 on), then its
    ``ROS_DISTRO`` key; the last record that sets it wins."""
    f = _file_with_metadata(tmp_path / 'd.mcap', records, summary=summary)
    p = _info(f)
    assert f'ROS Distro:        {distro}\n' in p.stdout
    assert p.stderr == ''


def test_jazzy_distro_in_our_own_single_file(tmp_path):
    stamps, state = general_setpoints(5)
    bag = write_setpoint_bag(tmp_path / 'b', stamps, state)
    p = _info(bag / 'b_0.mcap')
    assert 'ROS Distro:        jazzy\n' in p.stdout


def test_stale_metadata_yaml_is_printed_and_the_difference_warned(tmp_path):
    """A recorder killed between two metadata.yaml rewrites: the YAML lists 20 of the 30
    messages. Jazzy prints 20; the warning names both figures."""
    stamps, state = general_setpoints(30)
    bag = write_setpoint_bag(tmp_path / 'stale', stamps, state)
    meta = layout.read_metadata(bag)
    meta.message_count = 20
    meta.topics[0].message_count = 20
    meta.duration_ns = int(stamps[19] - stamps[0])
    layout.write_metadata(bag, meta)
    p = _info(bag)
    assert 'Messages:          20\n' in p.stdout and 'Count: 20 |' in p.stdout
    assert 'Duration:          0.190000000s\n' in p.stdout
    (line,) = p.stderr.splitlines()
    assert 'message_count 20 (the messages: 30)' in line, line
    assert '/setpoint' in line and 'duration 190000000 ns (the messages: 290000000 ns)' in line


def test_times_beyond_int64_are_shown_as_jazzy_wraps_them(tmp_path):
    """A file whose messages reach log time 2^64 - 1: the Statistics record holds it; Jazzy's
    int64 nanoseconds show a negative duration and an end before 1970. The warning says
    so with the unsigned figures."""
    top = 2 ** 64 - 1
    t0 = 1_700_000_000 * 10 ** 9
    f = tmp_path / 'top.mcap'
    with open(f, 'wb') as fh:
        w = Writer(fh)
        w.start(profile='ros2', library='test')
        sid = w.register_schema('std_msgs/msg/String', 'ros2msg', b'string data')
        cid = w.register_channel('/a', 'cdr', sid)
        for i, t in enumerate((t0, top)):
            w.add_message(cid, t, b'\x00\x01\x00\x00\x01\x00\x00\x00\x00', t, i)
        w.finish()
    p = _info(f)
    assert 'Duration:          -1700000000.0000000-1s\n' in p.stdout
    assert 'Start:             Nov 14 2023 22:13:20.000000000 (1700000000.000000000)\n' in p.stdout
    assert 'End:               Jan  1 1970 00:00:00.0000000-1 (0.0000000-1)\n' in p.stdout
    (line,) = p.stderr.splitlines()
    assert f'{top}' in line and 'wrapped' in line, line


def test_a_directory_without_metadata_yaml_is_shown_from_its_files(tmp_path):
    """Jazzy refuses it ("Could not find metadata in bag directory"); info shows the
    messages of its files and says so."""
    stamps, state = general_setpoints(10)
    bag = write_setpoint_bag(tmp_path / 'nometa', stamps, state)
    (bag / 'metadata.yaml').unlink()
    p = _info(bag)
    assert 'Messages:          10\n' in p.stdout
    assert 'Files:             nometa_0.mcap\n' in p.stdout
    (line,) = p.stderr.splitlines()
    assert 'no metadata.yaml' in line and 'ros2 bag info' in line


def test_other_storage_is_printed_from_metadata_yaml_unchecked(tmp_path):
    bag = tmp_path / 'sq'
    bag.mkdir()
    (bag / 'sq_0.db3').write_bytes(b'SQLite format 3\x00' + bytes(100))
    meta = layout.BagMetadata(
        topics=[layout.TopicMetadata('/a', 'std_msgs/msg/String', 7)],
        files=[layout.FileInfo('sq_0.db3', 5, 6, 7)], starting_time_ns=5, duration_ns=6,
        message_count=7, storage_identifier='sqlite3')
    layout.write_metadata(bag, meta)
    p = _info(bag)
    assert 'Storage id:        sqlite3\n' in p.stdout and 'Messages:          7\n' in p.stdout
    (line,) = p.stderr.splitlines()
    assert "'sqlite3'" in line and 'not checked' in line


@pytest.mark.parametrize('field,value', [('message_count', -1),
                                         ('message_count', 2 ** 64),
                                         ('starting_time', -5)])
def test_yaml_figures_outside_uint64_are_refused(tmp_path, field, value):
    """Jazzy reads them as uint64 (yaml-cpp refuses a negative one): one line naming the
    field and the value."""
    stamps, state = general_setpoints(5)
    bag = write_setpoint_bag(tmp_path / 'neg', stamps, state)
    text = (bag / 'metadata.yaml').read_text()
    if field == 'message_count':
        text = text.replace('  message_count: 5\n', f'  message_count: {value}\n', 1)
    else:
        old = f'nanoseconds_since_epoch: {stamps[0] + 1_000_000}'
        text = text.replace(old, f'nanoseconds_since_epoch: {value}', 1)
    (bag / 'metadata.yaml').write_text(text)
    assert_one_line_error(run_cli('info', bag), field, str(value))


def test_negative_fraction_formatting():
    """rosbag2's format_duration: seconds truncated toward zero, the remainder printed with
    ``std::setw(9) << std::setfill('0')`` (a negative one padded before its sign). The texts
    are what that C++ code prints (g++ 12.2, libstdc++)."""
    cases = {0: '0.000000000', 1_500_000_000: '1.500000000', -1: '0.0000000-1',
             -(2 ** 63): '-9223372036.-854775808', 2 ** 63 - 1: '9223372036.854775807',
             -1_000_000_000: '-1.000000000'}
    for ns, text in cases.items():
        assert info_mod.format_seconds(ns) == text, ns


# The order in which libstdc++'s std::unordered_map<uint16_t, ...> iterates, for the
# insertion sequences below (g++ 12.2, -std=c++17; "c" is clear()).
STD_ORDER = {
    '5 3 9 1': '1 9 3 5',
    ' '.join(map(str, range(1, 6))): '5 4 3 2 1',
    ' '.join(map(str, range(1, 15))): '14 ' + ' '.join(map(str, range(1, 14))),
    ' '.join(map(str, range(1, 31))): '30 ' + ' '.join(map(str, range(13, 0, -1))) + ' '
                                      + ' '.join(map(str, range(14, 30))),
}

CPP = r'''
#include <unordered_map>
#include <cstdio>
#include <cstdint>
#include <cstdlib>
#include <cstring>
int main(int argc, char** argv) {
  std::unordered_map<uint16_t, int> m;
  for (int i = 1; i < argc; ++i) {
    if (!strcmp(argv[i], "c")) { m.clear(); continue; }
    m.try_emplace((uint16_t)atoi(argv[i]), i);
  }
  const std::unordered_map<uint16_t, int> copy = m;
  for (auto& kv : copy) printf("%d ", kv.first);
  printf("\n");
}
'''


def _order(seq: list) -> list[int]:
    m = info_mod.StdUnorderedMapOrder()
    for k in seq:
        if k == 'c':
            m.clear()
        else:
            m.insert(k)
    return m.order()


def test_channel_order_is_libstdcxx_unordered_map_order():
    for seq, want in STD_ORDER.items():
        assert _order([int(k) for k in seq.split()]) == [int(k) for k in want.split()], seq


def test_channel_order_against_a_compiled_unordered_map(tmp_path):
    cxx = shutil.which('g++')
    if not cxx:
        pytest.skip('no g++ to compile the reference std::unordered_map program')
    src = tmp_path / 'um.cpp'
    src.write_text(CPP)
    exe = tmp_path / 'um'
    subprocess.run([cxx, '-std=c++17', '-O1', str(src), '-o', str(exe)], check=True,
                   capture_output=True, timeout=120)
    import random
    rng = random.Random(7)
    for trial in range(60):
        n = rng.choice([1, 4, 13, 14, 29, 30, 59, 60, 200, 700])
        seq = [rng.randrange(0, 65536 if trial % 2 else 150) for _ in range(n)]
        if trial % 3 == 0:
            seq += ['c'] + [rng.randrange(0, 150) for _ in range(rng.choice([1, 9, 40]))]
        out = subprocess.run([str(exe), *map(str, seq)], capture_output=True, text=True,
                             check=True, timeout=30).stdout
        assert _order(seq) == [int(k) for k in out.split()], seq[:30]


def test_a_summary_without_channels_lists_no_topics(tmp_path):
    """A summary with a Statistics record but no Channel records: the MCAP plugin lists no
    topic (it takes the channels from the summary); the warning names what the messages
    hold."""
    f = tmp_path / 'nochan.mcap'
    with open(f, 'wb') as fh:
        w = Writer(fh, repeat_channels=False, repeat_schemas=False)
        w.start(profile='ros2', library='test')
        sid = w.register_schema('std_msgs/msg/String', 'ros2msg', b'string data')
        cid = w.register_channel('/a', 'cdr', sid)
        for i in range(4):
            w.add_message(cid, 10 + i, struct.pack('<I', 1) + bytes(5), 10 + i, i)
        w.finish()
    p = _info(f)
    assert 'Messages:          4\nTopic information: \nService:' in p.stdout
    (line,) = p.stderr.splitlines()
    assert '/a' in line and '(the messages: 4)' in line, line
