"""Shared pieces of the bag tools: type store, QoS conversion, opening and repairing bags.

No rclpy here: record.py and play.py convert between these rosbags types and rclpy's.
"""
import os
import pathlib
import shutil
import sqlite3

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, \
    QosReliability, QosTime
from rosbags.rosbag2 import CompressionFormat, CompressionMode, Reader, StoragePlugin, \
    Writer
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
import yaml

SIDECAR = 'recording.yaml'  # written by bag_record while recording; used by --repair


class BagError(Exception):
    """A bag that cannot be opened, read or written; the message names file and problem."""


def _share_dirs():
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            yield pathlib.Path(prefix) / 'share'


def find_msg_file(msgtype):
    """Path of the .msg file of 'pkg/msg/Name' in the ament prefixes, or None."""
    pkg, kind, name = msgtype.split('/')
    for share in _share_dirs():
        path = share / pkg / kind / f'{name}.msg'
        if path.is_file():
            return path
    return None


def make_typestore():
    """Jazzy's standard types; others are registered on demand by ensure_type()."""
    return get_typestore(Stores.ROS2_JAZZY)


def ensure_type(store, msgtype, _depth=0):
    """Register `msgtype` (and its dependencies) from its installed .msg file if unknown.

    Returns True when the type is known afterwards.
    """
    if msgtype in store.types:
        return True
    if _depth > 20:
        return False
    path = find_msg_file(msgtype)
    if path is None:
        return False
    types = get_types_from_msg(path.read_text(), msgtype)
    # Register dependencies first (field types that are themselves messages).
    for _, (_, fields) in types.items():
        for _, ftype in fields:
            for name in _nested_names(ftype):
                if name not in store.types and name not in types:
                    ensure_type(store, name, _depth + 1)
    store.register(types)
    return msgtype in store.types


def _nested_names(ftype):
    """Message type names referenced by a rosbags field description."""
    kind, detail = ftype
    if getattr(kind, 'name', '') == 'NAME':
        yield detail
    elif isinstance(detail, tuple) and len(detail) == 2 and isinstance(detail[0], tuple):
        yield from _nested_names(detail[0])


# -- QoS -----------------------------------------------------------------------------------
_INFINITE = QosTime(9223372036, 854775807)


def qos_time(ns):
    if ns is None or ns <= 0 or ns >= 9223372036854775807:
        return _INFINITE if ns else QosTime(0, 0)
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def make_qos(reliability, durability, depth=10, history='keep_last'):
    """rosbags Qos from plain names ('reliable'/'best_effort', 'volatile'/'transient_local')."""
    return Qos(
        history=QosHistory.KEEP_ALL if history == 'keep_all' else QosHistory.KEEP_LAST,
        depth=int(depth),
        reliability=QosReliability[reliability.upper()],
        durability=QosDurability[durability.upper()],
        deadline=_INFINITE,
        lifespan=_INFINITE,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=_INFINITE,
        avoid_ros_namespace_conventions=False,
    )


def qos_names(qos):
    """(reliability, durability, depth) of a rosbags Qos as plain names."""
    rel = 'best_effort' if qos.reliability == QosReliability.BEST_EFFORT else 'reliable'
    dur = 'transient_local' if qos.durability == QosDurability.TRANSIENT_LOCAL else 'volatile'
    return rel, dur, qos.depth


# -- reading -------------------------------------------------------------------------------
def open_reader(path):
    """Open a bag for reading; BagError with a one-line reason on any problem."""
    path = pathlib.Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such bag (directory does not exist)')
    if not (path / 'metadata.yaml').is_file():
        hint = ''
        if (path / SIDECAR).is_file():
            hint = f'; the recording was interrupted: run "bag_info --repair {path}"'
        raise BagError(f'{path}: not a rosbag2 bag (no metadata.yaml){hint}')
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:  # rosbags raises several types; all mean "unreadable"
        raise BagError(f'{path}: cannot open bag: {_one_line(exc)}') from None
    return reader


def iter_messages(reader, connections=None, start_ns=None):
    """Yield (connection, timestamp_ns, rawdata); BagError if the storage is corrupt."""
    try:
        for conn, ts, data in reader.messages(connections=connections, start=start_ns):
            yield conn, ts, data
    except BagError:
        raise
    except Exception as exc:
        raise BagError(f'{reader.path}: corrupt bag data: {_one_line(exc)}') from None


def _one_line(exc):
    text = str(exc).strip().splitlines()
    return f'{type(exc).__name__}: {text[0] if text else ""}'.rstrip(': ')


def storage_name(path):
    """'mcap' or 'sqlite3', from the storage files in the bag directory."""
    path = pathlib.Path(path)
    if any(path.glob('*.mcap')):
        return 'mcap'
    if any(path.glob('*.db3')):
        return 'sqlite3'
    return 'unknown'


# -- writing helpers -----------------------------------------------------------------------
def storage_plugin(name):
    try:
        return {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}[name]
    except KeyError:
        raise BagError(f'unknown storage {name!r} (use mcap or sqlite3)') from None


def open_writer(path, storage='mcap', compress=False):
    """An open rosbags Writer of a new rosbag2 bag (version 8) at `path`.

    `compress`: zstd-compressed MCAP chunks (readable by rosbags, mcap, ros2 bag).
    """
    writer = Writer(pathlib.Path(path), version=8, storage_plugin=storage_plugin(storage))
    if compress:
        if storage != 'mcap':
            raise BagError('zstd compression needs mcap storage')
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.open()
    return writer


def flush_writer(writer):
    """Make everything written so far durable (crash safety of bag_record).

    MCAP: close the pending chunk and flush the file; sqlite3: commit the transaction.
    """
    storage = writer.storage
    if storage is None:
        return
    if hasattr(storage, 'close_chunk'):
        if storage.chunk.msgs:
            storage.close_chunk()
        storage.bio.flush()
        os.fsync(storage.bio.fileno())
    elif hasattr(storage, 'conn'):
        storage.conn.commit()


# -- repair --------------------------------------------------------------------------------
def repair(path):
    """Rebuild a bag whose recorder was killed (no metadata.yaml, truncated storage).

    Reads the connection list from the recorder's sidecar file and every complete message
    from the storage file, then writes a new, properly closed bag in its place.
    Topics whose message type is not installed are left out (listed in the third item).
    Returns (number of messages recovered, storage name, skipped topics).
    """
    path = pathlib.Path(path)
    side = path / SIDECAR
    if not side.is_file():
        if (path / 'metadata.yaml').is_file():
            raise BagError(f'{path}: bag is complete, nothing to repair')
        raise BagError(f'{path}: no {SIDECAR}; not a bag written by bag_record')
    try:
        info = yaml.safe_load(side.read_text())
        conns = info['connections']
        storage = info['storage']
    except Exception as exc:
        raise BagError(f'{side}: unreadable recorder sidecar: {_one_line(exc)}') from None
    if storage == 'mcap':
        messages = _salvage_mcap(path / f'{path.name}.mcap')
    else:
        messages = _salvage_sqlite(path / f'{path.name}.db3')

    store = make_typestore()
    tmp = path.with_name(path.name + '.repairing')
    if tmp.exists():
        shutil.rmtree(tmp)
    writer = Writer(tmp, version=8, storage_plugin=storage_plugin(storage))
    writer.open()
    by_id = {}
    skipped = []
    for c in conns:
        if not ensure_type(store, c['type']):
            # keep every other topic: a missing definition must not cost the whole flight
            skipped.append(f'{c["topic"]} ({c["type"]})')
            continue
        qos = [make_qos(*q) for q in c.get('qos', [])]
        by_id[int(c['id'])] = writer.add_connection(c['topic'], c['type'], typestore=store,
                                                    offered_qos_profiles=qos)
    count = 0
    for cid, ts, data in sorted(messages, key=lambda m: m[1]):
        conn = by_id.get(cid)
        if conn is not None:
            writer.write(conn, ts, data)
            count += 1
    writer.close()
    # Replace the broken bag by the repaired one, keeping the directory name.
    broken = path.with_name(path.name + '.broken')
    if broken.exists():
        shutil.rmtree(broken)
    path.rename(broken)
    tmp.rename(path)
    for f in path.iterdir():
        if f.name.startswith(tmp.name):
            f.rename(path / f.name.replace(tmp.name, path.name))
    _fix_metadata_paths(path, tmp.name)
    shutil.rmtree(broken)
    return count, storage, skipped


def _fix_metadata_paths(path, old_name):
    meta = path / 'metadata.yaml'
    meta.write_text(meta.read_text().replace(old_name, path.name))


def _salvage_mcap(file):
    """(channel id, log time, data) of every message in complete chunks of a cut MCAP file."""
    from mcap.records import Message
    from mcap.stream_reader import StreamReader
    if not file.is_file():
        raise BagError(f'{file}: storage file missing')
    out = []
    with open(file, 'rb') as f:
        reader = StreamReader(f, skip_magic=False)
        try:
            for rec in reader.records:
                if isinstance(rec, Message):
                    out.append((rec.channel_id, rec.log_time, bytes(rec.data)))
        except Exception:
            pass  # the file ends inside a record: everything before it is kept
    return out


def _salvage_sqlite(file):
    if not file.is_file():
        raise BagError(f'{file}: storage file missing')
    try:
        con = sqlite3.connect(f'file:{file}?mode=ro', uri=True)
        rows = con.execute('SELECT topic_id, timestamp, data FROM messages').fetchall()
        con.close()
    except sqlite3.Error as exc:
        raise BagError(f'{file}: unreadable sqlite3 storage: {exc}') from None
    return [(int(a), int(b), bytes(c)) for a, b, c in rows]
