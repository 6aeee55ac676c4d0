"""The peer side of bench/ros2_export.sh: the `rosbags` package writing the same messages.

Usage: python3 bench/rosbags_write.py BAG_DIR FORMLOG_MSGS_DIR OUT_DIR REPS [-- COMMAND...]

Every message of BAG_DIR (a bag `formlog export` wrote) is first decoded into rosbags'
message objects, in memory, untimed. Then, REPS times, rosbags writes them all as a new bag
(version 9, MCAP storage, the connections' definitions and hashes from its Jazzy type store
with formlog_msgs registered from our .msg files): each message serialized to CDR and
written at its receive time. Prints the median wall time and the median CPU time of a
write, in seconds, and the message count.

With a COMMAND (formlog's export writing BAG_DIR again), each rosbags write is paired with
one run of it just before, BAG_DIR removed first (untimed): both sides of a pair see the
same machine, which on a shared VM drifts by a third within a minute. The line then starts
with the command's median wall and CPU (user + system) times, and ends with the median of
the pairs' wall ratios.
"""

import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore


def run_timed(command, bag):
    """Runs `command` once into a fresh BAG_DIR; its wall and CPU seconds."""
    shutil.rmtree(bag)
    start = time.perf_counter()
    child = subprocess.Popen(command, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(child.pid, 0)
    wall = time.perf_counter() - start
    if os.waitstatus_to_exitcode(status) != 0:
        sys.exit(f'{command[0]} failed')
    return wall, usage.ru_utime + usage.ru_stime


def main():
    bag, msg_dir, out, reps = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3]), int(sys.argv[4])
    command = sys.argv[6:] if len(sys.argv) > 5 and sys.argv[5] == '--' else None
    ts = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(msg_dir.glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(), f'formlog_msgs/msg/{path.stem}'))
    ts.register(types)
    with Reader(bag) as reader:
        topics = [(c.topic, c.msgtype, c.ext.offered_qos_profiles) for c in reader.connections]
        index = {c.id: i for i, c in enumerate(reader.connections)}
        messages = [(index[c.id], t, ts.deserialize_cdr(raw, c.msgtype)) for c, t, raw in reader.messages()]
    times, cpu, ours = [], [], []
    for _ in range(reps):
        if command:
            ours.append(run_timed(command, bag))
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
    if not command:
        print(statistics.median(times), statistics.median(cpu), len(messages))
        return
    ratios = [theirs / wall for (wall, _), theirs in zip(ours, times)]
    print(statistics.median(w for w, _ in ours), statistics.median(c for _, c in ours),
          statistics.median(times), statistics.median(cpu), len(messages), statistics.median(ratios))


if __name__ == '__main__':
    main()
