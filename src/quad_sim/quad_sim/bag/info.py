"""bag_info: show a bag's topics, types, counts and duration, like `ros2 bag info`.

    bag_info DIR            summary
    bag_info --repair DIR   rebuild a bag whose recorder was killed (kill -9, power loss)
    bag_info --json DIR     the summary as JSON
"""
import argparse
import json
import sys

from .common import BagError, ensure_type, iter_messages, make_typestore, open_reader, \
    qos_names, repair, storage_name


def summary(path, verify=True):
    reader = open_reader(path)
    try:
        topics = []
        for c in reader.connections:
            rel, dur, depth = (qos_names(c.ext.offered_qos_profiles[0])
                               if c.ext.offered_qos_profiles else ('unknown', 'unknown', 0))
            topics.append({'topic': c.topic, 'type': c.msgtype, 'count': c.msgcount,
                           'reliability': rel, 'durability': dur})
        info = {
            'path': str(path),
            'storage': storage_name(path),
            'duration_s': reader.duration / 1e9 if reader.message_count else 0.0,
            'start_ns': reader.start_time if reader.message_count else 0,
            'end_ns': reader.end_time if reader.message_count else 0,
            'messages': reader.message_count,
            'topics': topics,
        }
        if verify:
            # Read and decode every message once: a corrupt storage file fails here, not
            # in the middle of a replay.
            store = make_typestore()
            n = 0
            for conn, _, data in iter_messages(reader):
                n += 1
                if ensure_type(store, conn.msgtype):
                    try:
                        store.deserialize_cdr(data, conn.msgtype)
                    except Exception as exc:
                        raise BagError(f'{path}: message {n} on {conn.topic} does not decode '
                                       f'as {conn.msgtype}: {type(exc).__name__}') from None
            if n != reader.message_count:
                raise BagError(f'{path}: metadata says {reader.message_count} messages, '
                               f'storage holds {n}')
        return info
    finally:
        reader.close()


def format_summary(info):
    lines = [
        f'Bag:         {info["path"]}',
        f'Storage:     {info["storage"]}',
        f'Duration:    {info["duration_s"]:.3f} s',
        f'Start:       {info["start_ns"] / 1e9:.9f}',
        f'End:         {info["end_ns"] / 1e9:.9f}',
        f'Messages:    {info["messages"]}',
        'Topics:',
    ]
    width = max((len(t['topic']) for t in info['topics']), default=0)
    for t in info['topics']:
        lines.append(f'  {t["topic"]:<{width}}  {t["type"]:<36} {t["count"]:>8} msgs  '
                     f'{t["reliability"]}/{t["durability"]}')
    return '\n'.join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(prog='bag_info', description=__doc__.split('\n')[0])
    p.add_argument('bag', help='bag directory')
    p.add_argument('--repair', action='store_true',
                   help='rebuild a bag left without metadata by a killed recorder')
    p.add_argument('--json', action='store_true', help='print the summary as JSON')
    p.add_argument('--no-verify', action='store_true', help='do not read every message')
    args = p.parse_args(argv)
    try:
        if args.repair:
            n, storage, skipped = repair(args.bag)
            print(f'bag_info: repaired {args.bag}: {n} messages recovered ({storage})')
            if skipped:
                print(f'bag_info: left out (message type not installed): {", ".join(skipped)}',
                      file=sys.stderr)
        info = summary(args.bag, verify=not args.no_verify)
    except BagError as exc:
        print(f'bag_info: {exc}', file=sys.stderr)
        return 1
    print(json.dumps(info, indent=2) if args.json else format_summary(info))
    return 0


if __name__ == '__main__':
    sys.exit(main())
