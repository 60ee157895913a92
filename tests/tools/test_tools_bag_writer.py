"""SplitBagWriter: what survives when the writing process is killed with SIGKILL."""

import sqlite3
import subprocess
import sys
import textwrap

import pytest

CRASH = textwrap.dedent("""
    import os, signal, sys, time
    from usv_tools.bag_types import BagTypestore
    from usv_tools.bag_writer import SplitBagWriter
    store = BagTypestore()
    msgdef, rihs01 = store.definition('std_msgs/msg/String')
    String = store.typestore.types['std_msgs/msg/String']
    writer = SplitBagWriter(sys.argv[1], sys.argv[2], split_duration=60.0)
    writer.add_topic('/chatter', 'std_msgs/msg/String', msgdef, rihs01, [])
    for i in range(100):
        writer.write('/chatter', i, bytes(store.typestore.serialize_cdr(
            String(data=str(i)), 'std_msgs/msg/String')))
    time.sleep(1.0)  # several commit intervals
    os.kill(os.getpid(), signal.SIGKILL)
""")


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_sigkill_of_the_writer(tmp_path, storage):
    from rosbags.rosbag2.errors import ReaderError
    from rosbags.rosbag2.storage_mcap import McapReader

    bag = tmp_path / 'bag'
    result = subprocess.run([sys.executable, '-c', CRASH, str(bag), storage],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == -9, result.stderr
    assert not (bag / 'metadata.yaml').exists()  # no file was closed yet
    (partial,) = (bag / 'bag_0').iterdir()
    if storage == 'mcap':
        # rosbags keeps the open chunk (up to 1 MiB) in memory and writes the summary and
        # footer on close only: the open MCAP file is lost.
        reader = McapReader(partial)
        with pytest.raises(ReaderError):
            reader.open()
    else:
        # Committed every 0.2 s: the rows survive, `ros2 bag reindex` can rebuild metadata.
        with sqlite3.connect(partial) as db:
            rows = db.execute('SELECT timestamp FROM messages ORDER BY id').fetchall()
        assert [t for (t,) in rows] == list(range(100))


def test_empty_bag_is_valid(tmp_path):
    from rosbags.highlevel import AnyReader
    from usv_tools.bag_types import BagTypestore
    from usv_tools.bag_writer import SplitBagWriter

    store = BagTypestore()
    writer = SplitBagWriter(tmp_path / 'bag', 'mcap')
    writer.add_topic('/x', 'usv_formation_msgs/msg/VesselState',
                     *store.definition('usv_formation_msgs/msg/VesselState'), [])
    assert writer.close() == {'/x': 0}
    with AnyReader([tmp_path / 'bag']) as reader:
        assert {name: info.msgcount for name, info in reader.topics.items()} == {'/x': 0}
