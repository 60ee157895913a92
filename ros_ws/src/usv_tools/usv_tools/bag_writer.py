"""
A rosbag2 bag split into files of bounded duration, written by a thread of its own.

Layout, as ``ros2 bag record`` writes it::

    BAG/metadata.yaml        every closed file, rewritten (atomically) after each split
    BAG/BAG_0.mcap           closed files (or BAG_0.db3 for sqlite3)
    BAG/BAG_1/BAG_1.mcap     the file being written (moved up beside the others on close)

Each file is one rosbags ``Writer`` (rosbag2 version 9) holding every connection of the bag,
so each file is a complete bag by itself. The file being written lives in a subdirectory
until it is closed, so ``metadata.yaml`` only ever names closed, readable files.

What a SIGKILL of the writing process loses: MCAP (rosbags buffers a chunk of up to 1 MiB
in memory and writes the summary and footer only on close; a file without footer is refused
by rosbags' reader) loses the file being written, i.e. at most ``split_duration`` seconds;
sqlite3 (committed every ``commit_interval`` seconds here) keeps the committed rows of the
open file in ``BAG/BAG_k/BAG_k.db3``, which ``ros2 bag reindex`` can add to the bag.
"""

from pathlib import Path
import queue
import shutil
import threading
import time

from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer
import yaml

STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
SUFFIX = {'mcap': '.mcap', 'sqlite3': '.db3'}
_STOP = object()
# libyaml's C parser and emitter where PyYAML has them: the pure-Python YAML of rosbags'
# ruamel took 0.6 s of the recorder's close on a shared 2-core host to read a file's
# metadata.yaml back and write the merged one (27 topics).
_YAML_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
_YAML_DUMPER = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)


def _load_yaml(stream):
    return yaml.load(stream, Loader=_YAML_LOADER)


def _dump_yaml(data, stream):
    yaml.dump(data, stream, Dumper=_YAML_DUMPER, default_flow_style=False, sort_keys=False)


class SplitBagWriter:
    """
    Write messages to a rosbag2 bag from any thread; the I/O happens on a writer thread.

    ``add_topic`` and ``write`` only enqueue and return at once; ``close`` drains the queue,
    closes the last file and writes the final metadata.yaml. An error on the writer thread
    is re-raised by the next ``write`` or by ``close``.
    """

    def __init__(self, path, storage='mcap', split_duration=60.0, commit_interval=0.2,
                 custom_data=None):
        if storage not in STORAGES:
            raise ValueError(f"storage must be one of {sorted(STORAGES)}, got '{storage}'")
        if split_duration <= 0 or commit_interval <= 0:
            raise ValueError('split_duration and commit_interval must be > 0')
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f'{self.path} exists already; rosbag2 bags are not appended to')
        self.path.mkdir(parents=True)
        self.storage = storage
        self.split_duration = float(split_duration)
        self.commit_interval = float(commit_interval)
        self.custom_data = dict(custom_data or {})
        self.counts = {}
        self.files = []
        self._file_metadata = []
        self._topics = {}
        self._queue = queue.SimpleQueue()
        self._error = None
        self._writer = None
        self._connections = {}
        self._opened_at = 0.0
        self._committed_at = 0.0
        self._thread = threading.Thread(target=self._run, name='bag-writer', daemon=True)
        self._thread.start()

    def add_topic(self, topic, msgtype, msgdef, rihs01, offered_qos_profiles):
        """Declare a topic (once) before its first message; offered QoS as rosbags Qos."""
        self._raise_error()
        self._queue.put(('topic', topic, (msgtype, msgdef, rihs01, list(offered_qos_profiles))))

    def write(self, topic, timestamp_ns, data):
        """Queue one serialized (CDR) message received at timestamp_ns."""
        self._raise_error()
        self._queue.put(('message', topic, (timestamp_ns, data)))

    def close(self):
        """Write everything queued, close the bag; return the per-topic message counts."""
        self._queue.put(_STOP)
        self._thread.join()
        self._raise_error()
        return dict(self.counts)

    def _raise_error(self):
        if self._error is not None:
            raise RuntimeError(f'bag writer failed: {self._error!r}') from self._error

    def _run(self):
        try:
            while True:
                try:
                    item = self._queue.get(timeout=min(self.commit_interval, 0.2))
                except queue.Empty:
                    item = None
                if item is _STOP:
                    break
                if item is not None:
                    self._handle(*item)
                self._maintain()
        except Exception as e:  # reported to the producer by write() and close()
            self._error = e
        finally:
            self._close_file()

    def _handle(self, kind, topic, payload):
        if kind == 'topic':
            if topic in self._topics:
                return
            self._topics[topic] = payload
            self.counts[topic] = 0
            if self._writer is not None:
                self._add_connection(topic)
            return
        if self._writer is None:
            self._open_file()
        timestamp_ns, data = payload
        self._writer.write(self._connections[topic], timestamp_ns, data)
        self.counts[topic] += 1

    def _maintain(self):
        if self._writer is None:
            return
        now = time.monotonic()
        if now - self._opened_at >= self.split_duration:
            self._close_file()
        elif self.storage == 'sqlite3' and now - self._committed_at >= self.commit_interval:
            # rosbags commits only on close; committing here bounds what a SIGKILL loses.
            self._writer.storage.conn.commit()
            self._committed_at = now

    def _open_file(self):
        name = f'{self.path.name}_{len(self.files)}'
        self._writer = Writer(self.path / name, version=Writer.VERSION_LATEST,
                              storage_plugin=STORAGES[self.storage])
        for key, value in self.custom_data.items():
            self._writer.set_custom_data(key, value)
        self._writer.open()
        self._connections = {}
        for topic in self._topics:
            self._add_connection(topic)
        self._opened_at = self._committed_at = time.monotonic()

    def _add_connection(self, topic):
        msgtype, msgdef, rihs01, qos = self._topics[topic]
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, msgdef=msgdef, rihs01=rihs01, serialization_format='cdr',
            offered_qos_profiles=qos)

    def _close_file(self):
        writer, self._writer = self._writer, None
        if writer is None:
            if not self.files:
                self._write_empty_bag()
            return
        writer.close()
        directory = writer.path
        name = directory.name + SUFFIX[self.storage]
        (directory / name).replace(self.path / name)
        with open(directory / 'metadata.yaml', encoding='utf-8') as stream:
            self._file_metadata.append(_load_yaml(stream)['rosbag2_bagfile_information'])
        shutil.rmtree(directory)
        self.files.append(name)
        self._write_metadata()

    def _write_empty_bag(self):
        """Leave a valid, empty bag (one file, every declared topic) when nothing arrived."""
        self._open_file()
        self._close_file()

    def _write_metadata(self):
        """Merge the closed files' metadata into BAG/metadata.yaml (rosbag2 version 9)."""
        first = self._file_metadata[0]
        starts = [m['starting_time']['nanoseconds_since_epoch'] for m in self._file_metadata
                  if m['message_count']]
        ends = [m['starting_time']['nanoseconds_since_epoch'] + m['duration']['nanoseconds']
                for m in self._file_metadata if m['message_count']]
        topics = {}
        for meta in self._file_metadata:
            for entry in meta['topics_with_message_count']:
                name = entry['topic_metadata']['name']
                if name in topics:
                    topics[name]['message_count'] += entry['message_count']
                else:
                    topics[name] = {'topic_metadata': entry['topic_metadata'],
                                    'message_count': entry['message_count']}
        information = dict(first)
        information.update({
            'relative_file_paths': list(self.files),
            'starting_time': {'nanoseconds_since_epoch': min(starts, default=0)},
            'duration': {'nanoseconds': max(ends, default=0) - min(starts, default=0)},
            'message_count': sum(m['message_count'] for m in self._file_metadata),
            'topics_with_message_count': list(topics.values()),
            'files': [entry for meta in self._file_metadata for entry in meta['files']],
        })
        target = self.path / 'metadata.yaml'
        temporary = target.with_suffix('.yaml.tmp')
        with open(temporary, 'w', encoding='utf-8') as stream:
            _dump_yaml({'rosbag2_bagfile_information': information}, stream)
        temporary.replace(target)
