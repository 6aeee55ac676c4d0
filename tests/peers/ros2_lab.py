"""A third-party ROS 2 lab on zenoh, for formlog's live-capture tests.

Nobody at formlog wrote the parts that matter here: the router is an eclipse-zenoh
session in router mode (standing in for rmw_zenohd), the cameras and robots are
zenoh-ros2-sdk publishers and subscribers, the CDR and type hashes are rosbags'.
The robots are unicycles integrating the Twists they receive; the cameras publish
their poses as geometry_msgs/PoseStamped at 30 Hz, stamped with the Unix time.

It also checks formlog's side of the graph: every liveliness token of formlog's
node is parsed by a line-by-line port of rmw_zenoh's own parser
(liveliness_utils.cpp: Entity::make from a keyexpr, keyexpr_to_qos), and the
SDK's graph queries (ros2 topic info) must list formlog's node, publishers and
subscriptions with rosbags' type hashes.

Usage: ros2_lab.py PORT SECONDS. Prints "ready" once the lab is up, then one JSON
line when it ends (after SECONDS, or 2 s after formlog's node left the graph).
"""

import json
import os
import math
import sys
import threading
import time

import zenoh
from rosbags.typesys import Stores, get_typestore
from zenoh_ros2_sdk import ROS2Publisher, ROS2Subscriber, get_topic_info

PORT = int(sys.argv[1])
SECONDS = float(sys.argv[2])
ROBOTS = 3
STORE = get_typestore(Stores.ROS2_JAZZY)
START = [(-2.70, -0.21, 0.0), (-1.84, 0.34, 0.0), (-1.71, -0.78, 0.0)]


def definition(name):
    return STORE.generate_msgdef(name, ros_version=2)[0]


def hash_of(name):
    return STORE.hash_rihs01(name)


# --- a port of rmw_zenoh's token parser (liveliness_utils.cpp) ---------------------------
ENTITY = {"NN": "node", "MP": "publisher", "MS": "subscription", "SS": "service", "SC": "client"}


def demangle(s):
    return s.replace("%", "/")


def keyexpr_to_qos(keyexpr):
    parts = keyexpr.split(":")
    if len(parts) < 6:
        return None
    history = parts[2].split(",")
    deadline = parts[3].split(",")
    lifespan = parts[4].split(",")
    liveliness = parts[5].split(",")
    if len(history) < 2 or len(deadline) < 2 or len(lifespan) < 2 or len(liveliness) < 3:
        return None
    for value in [history[1], deadline[0], deadline[1], lifespan[0], lifespan[1], liveliness[1], liveliness[2]]:
        if value and not value.isdigit():
            return None
    if parts[0] not in ("", "1", "2", "3") or parts[1] not in ("", "1", "2", "3"):
        return None
    return {"reliability": parts[0], "durability": parts[1], "history": history[0], "depth": history[1]}


def parse_token(keyexpr):
    parts = keyexpr.split("/")
    if len(parts) < 9 or parts[0] != "@ros2_lv":
        return None
    kind = ENTITY.get(parts[5])
    if kind is None:
        return None
    entity = {
        "domain": int(parts[1]),
        "zid": parts[2],
        "nid": parts[3],
        "id": parts[4],
        "kind": kind,
        "enclave": demangle(parts[6]),
        "namespace": demangle(parts[7]),
        "node": demangle(parts[8]),
    }
    if kind != "node":
        if len(parts) < 13:
            return None
        qos = keyexpr_to_qos(parts[12])
        if qos is None:
            return None
        entity.update(topic=demangle(parts[9]), type=demangle(parts[10]), hash=demangle(parts[11]), qos=qos)
    return entity


# --- the lab ----------------------------------------------------------------------------
conf = zenoh.Config()
conf.insert_json5("mode", '"router"')
conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{PORT}"]))
conf.insert_json5("scouting/multicast/enabled", "false")
conf.insert_json5("scouting/gossip/enabled", "false")
router = zenoh.open(conf)

lock = threading.Lock()
poses = [list(p) for p in START]
twist = [(0.0, 0.0)] * ROBOTS
received = [[] for _ in range(ROBOTS)]
sent = [[] for _ in range(ROBOTS)]
tokens = {}
centre_left = []


def on_token(sample):
    key = str(sample.key_expr)
    with lock:
        if sample.kind == zenoh.SampleKind.PUT:
            tokens[key] = True
        elif key in tokens:
            tokens[key] = False
            parsed = parse_token(key)
            if parsed and parsed["kind"] == "node" and parsed["node"] == "formlog_centre":
                centre_left.append(time.time())


watch = router.liveliness().declare_subscriber("@ros2_lv/0/**", on_token, history=True)

raw_twists = [[] for _ in range(ROBOTS)]


def raw_listener(i):
    def on_sample(sample):
        payload = bytes(sample.payload.to_bytes())
        attachment = bytes(sample.attachment.to_bytes()) if sample.attachment is not None else b""
        decoded = STORE.deserialize_cdr(payload, "geometry_msgs/msg/Twist")
        with lock:
            raw_twists[i].append({"key": str(sample.key_expr), "attachment_len": len(attachment), "v": decoded.linear.x})
    return on_sample


raw = [
    router.declare_subscriber(f"0/robot{i + 1}/cmd_vel/**", raw_listener(i)) for i in range(ROBOTS)
]


def on_twist(i):
    def callback(msg):
        with lock:
            twist[i] = (msg.linear.x, msg.angular.z)
            received[i].append({"t": time.time_ns(), "v": msg.linear.x, "omega": msg.angular.z})
    return callback


subscribers = [
    ROS2Subscriber(
        topic=f"/robot{i + 1}/cmd_vel",
        msg_type="geometry_msgs/msg/Twist",
        callback=on_twist(i),
        msg_definition=definition("geometry_msgs/msg/Twist"),
        type_hash=hash_of("geometry_msgs/msg/Twist"),
        node_name=f"robot{i + 1}_driver",
        router_port=PORT,
    )
    for i in range(ROBOTS)
]
publishers = [
    ROS2Publisher(
        topic=f"/robot{i + 1}/pose",
        msg_type="geometry_msgs/msg/PoseStamped",
        msg_definition=definition("geometry_msgs/msg/PoseStamped"),
        type_hash=hash_of("geometry_msgs/msg/PoseStamped"),
        node_name=f"camera{i + 1}",
        router_port=PORT,
    )
    for i in range(ROBOTS)
]
Msg = STORE.types

print("ready", flush=True)
period = 1.0 / 30.0
last = time.time()
end = last + SECONDS
graph = None
while time.time() < end and not (centre_left and time.time() > centre_left[0] + 2.0):
    time.sleep(period)
    now = time.time()
    dt = now - last
    last = now
    stamp = time.time_ns()
    for i in range(ROBOTS):
        with lock:
            v, w = twist[i]
            x, y, th = poses[i]
            poses[i] = [x + v * math.cos(th) * dt, y + v * math.sin(th) * dt, th + w * dt]
            x, y, th = poses[i]
        header = Msg["std_msgs/msg/Header"](
            stamp=Msg["builtin_interfaces/msg/Time"](sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000),
            frame_id="arena",
        )
        pose = Msg["geometry_msgs/msg/Pose"](
            position=Msg["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
            orientation=Msg["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(th / 2), w=math.cos(th / 2)),
        )
        publishers[i].publish(header=header, pose=pose)
        sent[i].append({"stamp": stamp, "x": x, "y": y})
    if graph is None and any(k for k in tokens if "formlog_centre" in k):
        time.sleep(0.5)
        graph = {}
        for i in range(ROBOTS):
            for topic in (f"/robot{i + 1}/cmd_vel", f"/robot{i + 1}/pose"):
                info = get_topic_info(topic, router_port=PORT, verbose=True)
                if info is None:
                    graph[topic] = None
                    continue
                graph[topic] = {
                    "types": info.topic_types,
                    "publishers": [(p.node_name, p.topic_type, p.type_hash) for p in info.publishers],
                    "subscribers": [(s.node_name, s.topic_type, s.type_hash) for s in info.subscribers],
                }

with lock:
    formlog_tokens = [k for k in tokens if "/formlog_centre" in k]
    parsed = {k: parse_token(k) for k in formlog_tokens}
    report = {
        "sent": sent,
        "received": received,
        "raw_twists": raw_twists,
        "tokens": parsed,
        "graph": graph,
        "hashes": {t: hash_of(t) for t in ["geometry_msgs/msg/Twist", "geometry_msgs/msg/PoseStamped"]},
        "centre_left": bool(centre_left),
    }
print(json.dumps(report), flush=True)
# zenoh's threads outlive the interpreter's shutdown: leave at once, everything said.
os._exit(0)
