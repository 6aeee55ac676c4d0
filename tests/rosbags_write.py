"""Writes a lab-like ROS 2 bag with the third-party `rosbags` package, from a formlog run.

Usage: python3 tests/rosbags_write.py RUN.ndjson BAG_DIR START_UNIX_S

RUN.ndjson is `formlog cat RUN.mcap` of a simulated run. Each robot's true poses become
its pose topic, each of its commands its cmd_vel, stamped and received at START_UNIX_S +
the run time, with rosbags' own CDR and its Jazzy type store (version 9, MCAP storage):
robot 1 on /mocap/robot_1/pose (PoseStamped) and /robot_1/cmd_vel (TwistStamped), robot 2
on /robot_2/odom (Odometry) and /robot_2/cmd_vel (Twist), every further robot as a frame
robot_N of /tf (TFMessage) and /robot_N/cmd_vel (Twist). tests/ros2.rs imports the bag
and compares its metrics with `formlog info` of the run.
"""

import json
import math
import sys
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore


def main():
    run, bag, start = Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3]) * 1_000_000_000
    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    lines = [json.loads(l) for l in run.read_text().splitlines()]

    def stamp(ns):
        return T['builtin_interfaces/msg/Time'](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def header(ns, frame='map'):
        return T['std_msgs/msg/Header'](stamp=stamp(ns), frame_id=frame)

    def pose(p):
        h = p['theta'] / 2
        return T['geometry_msgs/msg/Pose'](
            position=T['geometry_msgs/msg/Point'](x=p['x'], y=p['y'], z=0.0),
            orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=math.sin(h), w=math.cos(h)))

    def vec(x, y, z):
        return T['geometry_msgs/msg/Vector3'](x=x, y=y, z=z)

    def covariance():
        return np.zeros(36, dtype=np.float64)

    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {}

        def write(topic, msgtype, msg, ns):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], ns, ts.serialize_cdr(msg, msgtype))

        for line in lines:
            topic, m = line['topic'], line['message']
            if topic.startswith('/robot_') and topic.endswith('/truth'):
                robot, ns = m['robot_id'], start + m['stamp_ns']
                if robot == 1:
                    msg = T['geometry_msgs/msg/PoseStamped'](header=header(ns), pose=pose(m['pose']))
                    write('/mocap/robot_1/pose', 'geometry_msgs/msg/PoseStamped', msg, ns)
                elif robot == 2:
                    msg = T['nav_msgs/msg/Odometry'](
                        header=header(ns, 'odom'), child_frame_id='robot_2',
                        pose=T['geometry_msgs/msg/PoseWithCovariance'](pose=pose(m['pose']), covariance=covariance()),
                        twist=T['geometry_msgs/msg/TwistWithCovariance'](
                            twist=T['geometry_msgs/msg/Twist'](linear=vec(m['v'], 0.0, 0.0), angular=vec(0.0, 0.0, m['omega'])),
                            covariance=covariance()))
                    write('/robot_2/odom', 'nav_msgs/msg/Odometry', msg, ns)
                else:
                    p = pose(m['pose'])
                    tf = T['geometry_msgs/msg/TransformStamped'](
                        header=header(ns), child_frame_id=f'robot_{robot}',
                        transform=T['geometry_msgs/msg/Transform'](
                            translation=vec(p.position.x, p.position.y, 0.0), rotation=p.orientation))
                    write('/tf', 'tf2_msgs/msg/TFMessage', T['tf2_msgs/msg/TFMessage'](transforms=[tf]), ns)
            elif topic.startswith('/robot_') and topic.endswith('/cmd_vel'):
                robot, ns = m['robot_id'], start + m['effective_at_ns']
                twist = T['geometry_msgs/msg/Twist'](linear=vec(m['v'], 0.0, 0.0), angular=vec(0.0, 0.0, m['omega']))
                if robot == 1:
                    msg = T['geometry_msgs/msg/TwistStamped'](header=header(ns, 'base_link'), twist=twist)
                    write('/robot_1/cmd_vel', 'geometry_msgs/msg/TwistStamped', msg, ns)
                else:
                    write(f'/robot_{robot}/cmd_vel', 'geometry_msgs/msg/Twist', twist, ns)


if __name__ == '__main__':
    main()
