"""Rewrites an MCAP without its Statistics record (no per-channel message counts), for
bench/diff_memory.sh: `formlog diff` then has no counts to plan with and keeps every message
until its partner arrives, spilling past its memory budget, as for a file without a summary.

    python3 bench/mcap_without_counts.py IN.mcap OUT.mcap      (needs `pip install mcap`)
"""
import sys
from mcap.reader import make_reader
from mcap.writer import Writer, CompressionType
src, dst = sys.argv[1], sys.argv[2]
with open(src, "rb") as f, open(dst, "wb") as o:
    r = make_reader(f)
    w = Writer(o, compression=CompressionType.ZSTD, use_statistics=False)
    w.start(profile="", library="bench/mcap_without_counts.py")
    schemas, channels = {}, {}
    for schema, channel, message in r.iter_messages(log_time_order=False):
        if schema is not None and schema.id not in schemas:
            schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
        if channel.id not in channels:
            channels[channel.id] = w.register_channel(channel.topic, channel.message_encoding, schemas.get(channel.schema_id, 0), channel.metadata)
        w.add_message(channels[channel.id], message.log_time, message.data, message.publish_time, message.sequence)
    w.finish()
