"""The peer side of bench/ros2_export.sh: the `rosbags` package writing the same messages.

Usage: python3 bench/rosbags_write.py BAG_DIR FORMLOG_MSGS_DIR OUT_DIR REPS

Every message of BAG_DIR (a bag `formlog export` wrote) is first decoded into rosbags'
message objects, in memory, untimed. Then, REPS times, rosbags writes them all as a new bag
(version 9, MCAP storage, the connections' definitions and hashes from its Jazzy type store
with formlog_msgs registered from our .msg files): each message serialized to CDR and
written at its receive time. Prints the median wall time and the median CPU time of a
write, in seconds, and the message count.
"""

import shutil
import statistics
import sys
import time
from pathlib import Path

from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore


def main():
    bag, msg_dir, out, reps = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3]), int(sys.argv[4])
    ts = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(msg_dir.glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(), f'formlog_msgs/msg/{path.stem}'))
    ts.register(types)
    with Reader(bag) as reader:
        topics = [(c.topic, c.msgtype, c.ext.offered_qos_profiles) for c in reader.connections]
        index = {c.id: i for i, c in enumerate(reader.connections)}
        messages = [(index[c.id], t, ts.deserialize_cdr(raw, c.msgtype)) for c, t, raw in reader.messages()]
    times, cpu = [], []
    for _ in range(reps):
        if out.exists():
            shutil.rmtree(out)
        start, start_cpu = time.perf_counter(), time.process_time()
        with Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
            conns = [
                writer.add_connection(topic, msgtype, typestore=ts, offered_qos_profiles=qos)
                for topic, msgtype, qos in topics
            ]
            for i, t, msg in messages:
                writer.write(conns[i], t, ts.serialize_cdr(msg, topics[i][1]))
        times.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    print(statistics.median(times), statistics.median(cpu), len(messages))


if __name__ == '__main__':
    main()
