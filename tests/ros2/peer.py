"""A ROS 2 peer that is not Strata: it reads a Strata robot the way rmw_zenoh does, with Python's
Zenoh (eclipse-zenoh, the same Zenoh version as Strata's) and decodes every sample with rosbags'
own CDR codec and Jazzy message definitions, never with Strata's code. It prints one JSON report
on stdout for the test to judge.

    peer.py --connect tcp/127.0.0.1:7447 --domain 0 --namespace /robot1 --seconds 6

With --goal X,Y,YAW it then publishes, as RViz2 would, a goal (PoseStamped on goal_pose) and a
pose estimate (PoseWithCovarianceStamped on initialpose, at the last amcl_pose it read), and
five messages the robot must refuse: a truncated CDR body, a wrong type hash, an oversized
payload, a NaN goal and a goal in the odom frame.
"""

import argparse
import json
import math
import sys
import time

import zenoh
import zenoh.ext
from rosbags.typesys import Stores, get_typestore


def ros_name(dds_name):
    """`sensor_msgs::msg::dds_::LaserScan_` as `sensor_msgs/msg/LaserScan`."""
    parts = dds_name.split("::")
    if len(parts) != 4 or parts[2] != "dds_" or not parts[3].endswith("_"):
        raise ValueError(f"not a DDS type name: {dds_name}")
    return f"{parts[0]}/{parts[1]}/{parts[3][:-1]}"


def parse_token(key):
    """A liveliness key as rmw_zenoh writes it, into its fields."""
    chunks = key.split("/")
    if chunks[0] != "@ros2_lv" or len(chunks) < 9:
        raise ValueError(f"not an rmw_zenoh liveliness token: {key}")
    entry = {
        "domain_id": int(chunks[1]),
        "zid": chunks[2],
        "node_id": int(chunks[3]),
        "entity_id": int(chunks[4]),
        "kind": {"NN": "node", "MP": "publisher", "MS": "subscription"}.get(chunks[5], chunks[5]),
        "namespace": "/" if chunks[7] == "%" else chunks[7].replace("%", "/"),
        "node": chunks[8].replace("%", "/"),
    }
    if entry["kind"] != "node":
        if len(chunks) != 13:
            raise ValueError(f"an endpoint token has 13 chunks: {key}")
        entry["topic"] = chunks[9].replace("%", "/")
        entry["type"] = ros_name(chunks[10])
        entry["hash"] = chunks[11]
        qos = chunks[12].split(":")
        entry["qos"] = {
            "reliability": {"": "reliable", "1": "reliable", "2": "best_effort"}[qos[0]],
            "durability": {"": "volatile", "2": "volatile", "1": "transient_local"}[qos[1]],
            "depth": int(qos[2].split(",")[1]),
        }
    return entry


def finite_or_none(x):
    return x if math.isfinite(x) else None


def summary(type_name, msg):
    """The fields the test checks, per type."""
    if type_name == "sensor_msgs/msg/LaserScan":
        return {
            "frame_id": msg.header.frame_id,
            "stamp_ns": msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
            "angle_min": float(msg.angle_min),
            "angle_max": float(msg.angle_max),
            "angle_increment": float(msg.angle_increment),
            "range_max": float(msg.range_max),
            # +inf (no return) as the string "inf", so the report stays JSON.
            "ranges": ["inf" if math.isinf(r) and r > 0 else finite_or_none(float(r)) for r in msg.ranges],
        }
    if type_name == "nav_msgs/msg/Odometry":
        p = msg.pose.pose.position
        return {
            "frame_id": msg.header.frame_id,
            "child_frame_id": msg.child_frame_id,
            "x": p.x,
            "y": p.y,
            "pose_covariance_diagonal": [float(msg.pose.covariance[i * 7]) for i in range(6)],
        }
    if type_name == "geometry_msgs/msg/PoseWithCovarianceStamped":
        c = msg.pose.covariance
        o = msg.pose.pose.orientation
        return {
            "frame_id": msg.header.frame_id,
            "x": msg.pose.pose.position.x,
            "y": msg.pose.pose.position.y,
            "yaw": math.atan2(2 * (o.w * o.z + o.x * o.y), 1 - 2 * (o.y * o.y + o.z * o.z)),
            "covariance_diagonal": [float(c[i * 7]) for i in range(6)],
            "symmetric": all(c[i * 6 + j] == c[j * 6 + i] for i in range(6) for j in range(6)),
        }
    if type_name == "nav_msgs/msg/OccupancyGrid":
        import base64

        o = msg.info.origin.position
        return {
            "frame_id": msg.header.frame_id,
            "width": int(msg.info.width),
            "height": int(msg.info.height),
            "resolution": float(msg.info.resolution),
            "origin": [o.x, o.y],
            # The int8 cells as unsigned bytes (-1 as 255), base64: Strata's own cell encoding.
            "data_base64": base64.b64encode(msg.data.astype("int8").tobytes()).decode(),
        }
    if type_name == "nav_msgs/msg/Path":
        return {
            "frame_id": msg.header.frame_id,
            "points": [[p.pose.position.x, p.pose.position.y] for p in msg.poses],
        }
    if type_name == "tf2_msgs/msg/TFMessage":
        return {
            "chain": [[t.header.frame_id, t.child_frame_id] for t in msg.transforms],
            "translations": [[t.transform.translation.x, t.transform.translation.y] for t in msg.transforms],
        }
    return {}


def header(store, frame):
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    now = time.time_ns()
    return Header(stamp=Time(sec=now // 1_000_000_000, nanosec=now % 1_000_000_000), frame_id=frame)


def pose(store, x, y, yaw):
    t = store.types
    return t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
        orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
    )


def publish(session, store, args, prefix, topics):
    """RViz2's goal and pose estimate, then five messages to refuse; returns what was sent."""
    import numpy as np

    t = store.types
    gid = bytes(range(16))

    def put(topic, type_name, payload, hash_=None, seq=[0]):
        seq[0] += 1
        dds = type_name.replace("/msg/", "::msg::dds_::") + "_"
        dds = dds.replace("/", "::")
        key = f"{prefix}{topic}/{dds}/{hash_ or store.hash_rihs01(type_name)}"
        attachment = zenoh.ext.z_serialize((zenoh.ext.Int64(seq[0]), zenoh.ext.Int64(time.time_ns()), gid))
        session.put(key, payload, attachment=attachment)
        return key

    x, y, yaw = (float(v) for v in args.goal.split(","))
    sent = []
    ps = "geometry_msgs/msg/PoseStamped"
    goal = t[ps](header=header(store, "map"), pose=pose(store, x, y, yaw))
    sent.append({"what": "goal", "key": put("goal_pose", ps, bytes(store.serialize_cdr(goal, ps)))})

    amcl = topics.get("/" + args.namespace.strip("/") + "/amcl_pose", {}).get("summaries", [])
    if amcl:
        last = amcl[-1]
        pwc = "geometry_msgs/msg/PoseWithCovarianceStamped"
        cov = np.zeros(36)
        cov[0], cov[7], cov[35] = 0.25, 0.25, 0.06853891945200942
        est = t[pwc](
            header=header(store, "map"),
            pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose(store, last["x"], last["y"], last["yaw"]), covariance=cov),
        )
        sent.append({"what": "initialpose", "x": last["x"], "y": last["y"],
                     "key": put("initialpose", pwc, bytes(store.serialize_cdr(est, pwc)))})

    good = bytes(store.serialize_cdr(goal, ps))
    sent.append({"what": "truncated", "key": put("goal_pose", ps, good[: len(good) - 9])})
    sent.append({"what": "wrong_hash", "key": put("goal_pose", ps, good, hash_="RIHS01_" + "0" * 64)})
    sent.append({"what": "oversized", "key": put("goal_pose", ps, good + bytes(70_000))})
    nan_goal = t[ps](header=header(store, "map"), pose=pose(store, float("nan"), y, yaw))
    sent.append({"what": "nan", "key": put("goal_pose", ps, bytes(store.serialize_cdr(nan_goal, ps)))})
    odom_goal = t[ps](header=header(store, "odom"), pose=pose(store, x, y, yaw))
    sent.append({"what": "odom_frame", "key": put("goal_pose", ps, bytes(store.serialize_cdr(odom_goal, ps)))})
    time.sleep(1.0)
    return sent


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    ap.add_argument("--domain", type=int, default=0)
    ap.add_argument("--namespace", default="/robot1")
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--min-samples", type=int, default=3)
    ap.add_argument("--robot-id", default="robot1")
    ap.add_argument("--goal", default=None, help="X,Y,YAW: publish a goal, a pose estimate and bad messages")
    args = ap.parse_args()

    store = get_typestore(Stores.ROS2_JAZZY)
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("client"))
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)

    topics = {}
    errors = []
    ns = args.namespace.strip("/")
    prefix = f"{args.domain}/{ns}/" if ns else f"{args.domain}/"

    def on_sample(sample):
        key = str(sample.key_expr)
        rest = key[len(prefix):].split("/")
        if len(rest) < 3:
            errors.append(f"{key}: not <topic>/<type>/<hash>")
            return
        topic = "/" + "/".join([ns] + rest[:-2]) if ns else "/" + "/".join(rest[:-2])
        entry = topics.setdefault(topic, {"samples": 0, "keys": set(), "summaries": [], "attachments": []})
        entry["keys"].add(key)
        entry["samples"] += 1
        try:
            type_name = ros_name(rest[-2])
            entry["type"] = type_name
            entry["hash_on_key"] = rest[-1]
            entry["hash_rosbags"] = store.hash_rihs01(type_name)
            msg = store.deserialize_cdr(bytes(sample.payload.to_bytes()), type_name)
            s = summary(type_name, msg)
            if len(entry["summaries"]) < 5:
                entry["summaries"].append(s)
            entry["last"] = s
            # Every distinct frame chain seen (map -> odom joins once the localizer has spoken).
            if "chain" in s and s["chain"] not in entry.setdefault("chains", []):
                entry["chains"].append(s["chain"])
            if sample.attachment is not None and len(entry["attachments"]) < 5:
                seq, stamp, gid = zenoh.ext.z_deserialize(
                    tuple[zenoh.ext.Int64, zenoh.ext.Int64, bytes], sample.attachment
                )
                entry["attachments"].append({"sequence": seq, "source_timestamp_ns": stamp, "gid_len": len(gid)})
        except Exception as e:  # the report says what failed; the test fails on it
            errors.append(f"{key}: {type(e).__name__}: {e}")

    sub = session.declare_subscriber(f"{prefix}**", on_sample)
    # The same robot's map on the Strata wire (JSON, cells in base64), for the test to find the
    # very grid each ROS 2 costmap was made from.
    strata_maps = []

    def on_strata_map(sample):
        try:
            cells = json.loads(bytes(sample.payload.to_bytes()))["cells_base64"]
        except Exception as e:
            errors.append(f"strata map: {e}")
            return
        if cells not in strata_maps:
            strata_maps.append(cells)

    strata_sub = session.declare_subscriber(f"strata/{args.robot_id}/map", on_strata_map)
    deadline = time.monotonic() + args.seconds
    while time.monotonic() < deadline:
        time.sleep(0.1)
    sub.undeclare()
    strata_sub.undeclare()

    published = publish(session, store, args, prefix, topics) if args.goal else []

    tokens = []
    for reply in session.liveliness().get(f"@ros2_lv/{args.domain}/**", timeout=2.0):
        if reply.ok is None:
            continue
        key = str(reply.ok.key_expr)
        try:
            tokens.append(parse_token(key))
        except Exception as e:
            errors.append(f"token {key}: {e}")
    session.close()

    report = {
        "topics": {
            t: {k: (sorted(v) if isinstance(v, set) else v) for k, v in e.items()} for t, e in topics.items()
        },
        "tokens": tokens,
        "errors": errors,
        "published": published,
        "strata_maps": strata_maps[-50:],
        "wall_unix_ns": time.time_ns(),
    }
    json.dump(report, sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
