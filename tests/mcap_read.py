"""Reads a formlog recording with the third-party `mcap` package and prints what it found as JSON.

Usage: python3 tests/mcap_read.py RECORDING.mcap

Every message is read through the summary's chunk indexes (`iter_messages`, which inflates
zstd chunks and checks their CRCs), its JSON payload parsed, and each schema's JSON Schema
parsed; tests/mcap_peer.rs compares the counts with `formlog info --json` and `formlog cat`.
"""

import json
import sys

from mcap.reader import make_reader


def main():
    path = sys.argv[1]
    with open(path, 'rb') as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        counts, encodings, schemas, first = {}, set(), {}, {}
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            encodings.add((channel.message_encoding, schema.encoding))
            schemas[schema.name] = json.loads(schema.data)['type']
            payload = json.loads(message.data)
            first.setdefault(channel.topic, {'log_time': message.log_time, 'message': payload})
        print(json.dumps({
            'profile': header.profile,
            'library': header.library,
            'counts': counts,
            'encodings': sorted(list(e) for e in encodings),
            'schema_types': schemas,
            'chunk_compression': sorted({c.compression for c in summary.chunk_indexes}),
            'summary_message_count': summary.statistics.message_count,
            'first': first,
        }))


if __name__ == '__main__':
    main()
