#!/usr/bin/env python3
"""The job of `formlog cat FILE --format ndjson`, done with the public `mcap` package.

Prints one JSON object per message, {"topic", "log_time_ns", "message"}, copying the JSON
payload as formlog does (no re-encoding), so both tools do the same work. Used by
bench/record_replay.sh to compare the two; install with `pip install mcap`.
"""
import json
import sys

from mcap.reader import make_reader


def main(path: str) -> None:
    out = sys.stdout
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            out.write('{"topic":')
            out.write(json.dumps(channel.topic))
            out.write(',"log_time_ns":')
            out.write(str(message.log_time))
            out.write(',"message":')
            out.write(message.data.decode())
            out.write("}\n")


if __name__ == "__main__":
    main(sys.argv[1])
