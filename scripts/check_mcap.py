#!/usr/bin/env python3
"""infeat's MCAP files against independent tools.

  check_mcap.py bag LOG.csv OUT_DIR [--start-ns NS] [--stamped]
      Writes the log (a CSV of `infeat-sim generate`) as a rosbag2 with
      `rosbags`, the independent pure-Python writer: OUT_DIR/bag/ (MCAP
      storage, zstd chunks; odometry on /odom, commands on /cmd_vel as
      Twist, or TwistStamped with --stamped), and OUT_DIR/log.csv, the same
      rows with their times at the bag's 1 ns resolution (what training on
      either must agree on).

  check EXPECT.json
      For each run in EXPECT.json ({"runs": [{"mcap", "csv", "course"?,
      "plans"?}]}), reads the MCAP with `mcap` + `mcap-ros2-support` and
      with `rosbags`: both decode every message of every channel, to the
      same values, and those are the values of the run's CSV log (to its
      printed precision), its course ([[x, y], ...], exactly) and its plans:
      a list of {"t_ns", "poses": [[x, y, theta], ...]} (exactly), "optimal"
      (one plan of 30 poses per sample the CSV logs as optimal), or none
      when "plans" is left out.

Exits non-zero with the first difference named.
"""

import csv
import json
import math
import sys
from pathlib import Path

TOPICS = {
    "/ground_truth/odom": "nav_msgs/msg/Odometry",
    "/odom": "nav_msgs/msg/Odometry",
    "/cmd_vel": "geometry_msgs/msg/TwistStamped",
    "/course": "nav_msgs/msg/Path",
    "/plan": "nav_msgs/msg/Path",
    "/infeat/status": "infeat_msgs/msg/ControllerStatus",
}


def fail(message):
    print(f"check_mcap: {message}", file=sys.stderr)
    sys.exit(1)


def yaw(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def quaternion(theta):
    return math.sin(0.5 * theta), math.cos(0.5 * theta)


# ---------------------------------------------------------------- bag

def write_bag(log_csv, out_dir, start_ns, stamped):
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    with open(log_csv, newline="") as f:
        rows = list(csv.DictReader(row for row in f if not row.startswith("#")))
    if not rows:
        fail(f"{log_csv}: no rows")
    t0 = float(rows[0]["t"])
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    bag = out_dir / "bag"
    cmd_type = "geometry_msgs/msg/TwistStamped" if stamped else "geometry_msgs/msg/Twist"
    columns = ["t", "x", "y", "theta", "v", "omega", "v_cmd", "omega_cmd"]
    with open(out_dir / "log.csv", "w", newline="") as out_csv:
        w_csv = csv.writer(out_csv, lineterminator="\n")
        w_csv.writerow(columns)
        writer = Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP)
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        with writer:
            odom_c = writer.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
            cmd_c = writer.add_connection("/cmd_vel", cmd_type, typestore=ts)
            zero36 = __import__("numpy").zeros(36)
            for r in rows:
                rel_ns = round((float(r["t"]) - t0) * 1e9)
                ns = start_ns + rel_ns
                stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
                header = T["std_msgs/msg/Header"](stamp=stamp, frame_id="odom")
                x, y, theta = float(r["x"]), float(r["y"]), float(r["theta"])
                v, omega = float(r["v"]), float(r["omega"])
                s, c = quaternion(theta)
                vec = T["geometry_msgs/msg/Vector3"]
                odom = T["nav_msgs/msg/Odometry"](
                    header=header,
                    child_frame_id="base_link",
                    pose=T["geometry_msgs/msg/PoseWithCovariance"](
                        pose=T["geometry_msgs/msg/Pose"](
                            position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=s, w=c),
                        ),
                        covariance=zero36,
                    ),
                    twist=T["geometry_msgs/msg/TwistWithCovariance"](
                        twist=T["geometry_msgs/msg/Twist"](
                            linear=vec(x=v, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=omega)
                        ),
                        covariance=zero36,
                    ),
                )
                writer.write(odom_c, ns, ts.serialize_cdr(odom, "nav_msgs/msg/Odometry"))
                twist = T["geometry_msgs/msg/Twist"](
                    linear=vec(x=float(r["v_cmd"]), y=0.0, z=0.0),
                    angular=vec(x=0.0, y=0.0, z=float(r["omega_cmd"])),
                )
                cmd = (
                    T["geometry_msgs/msg/TwistStamped"](header=header, twist=twist)
                    if stamped
                    else twist
                )
                writer.write(cmd_c, ns, ts.serialize_cdr(cmd, cmd_type))
                # The bag's time, back as the reader computes it: integer
                # nanoseconds from the first message, divided once.
                row = [repr(rel_ns / 1e9)] + [r[k] for k in columns[1:]]
                w_csv.writerow(row)
    print(f"check_mcap: wrote {len(rows)} samples to {bag} and {out_dir / 'log.csv'}")


# ---------------------------------------------------------------- check

def plain(v):
    """A decoded message as nested dicts and lists, whichever reader made it."""
    if hasattr(v, "tolist"):
        return v.tolist()
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if v is None or isinstance(v, (bool, int, float, str, bytes)):
        return v
    names = getattr(v, "__dataclass_fields__", None) or getattr(v, "__slots__", None)
    if names is None:
        fail(f"cannot take apart a decoded {type(v).__name__}")
    return {k: plain(getattr(v, k)) for k in names if not k.startswith("_")}


def read_mcap_ros2(path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        if header.profile != "ros2":
            fail(f"{path}: profile {header.profile!r}, not 'ros2'")
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            if schema.encoding != "ros2msg" or channel.message_encoding != "cdr":
                fail(f"{path}: {channel.topic} is {schema.encoding}/{channel.message_encoding}")
            if TOPICS.get(channel.topic) != schema.name:
                fail(f"{path}: {channel.topic} has type {schema.name}")
            out.setdefault(channel.topic, []).append((message.log_time, decoded))
    return out


def read_rosbags(path):
    from rosbags.highlevel import AnyReader

    out = {}
    with AnyReader([Path(path)]) as reader:
        for conn, ns, raw in reader.messages():
            if TOPICS.get(conn.topic) != conn.msgtype:
                fail(f"{path}: rosbags sees {conn.topic} as {conn.msgtype}")
            out.setdefault(conn.topic, []).append((ns, reader.deserialize(raw, conn.msgtype)))
    for topic in out:
        out[topic].sort(key=lambda m: m[0])
    return out


def near(a, b, tol, what):
    if math.isnan(a) and math.isnan(b):
        return
    if not (abs(a - b) <= tol):
        fail(f"{what}: {a!r} against {b!r} (tolerance {tol})")


def angle_near(a, b, tol, what):
    d = math.remainder(a - b, 2.0 * math.pi)
    if not (abs(d) <= tol):
        fail(f"{what}: {a!r} against {b!r} (tolerance {tol}, modulo 2π)")


def stamp_ns(header):
    return header.stamp.sec * 10**9 + header.stamp.nanosec


def check_run(run):
    path = run["mcap"]
    a = read_mcap_ros2(path)
    b = read_rosbags(path)
    # /plan has no messages when the node's telemetry carries no plans.
    for got in (a, b):
        if not set(TOPICS) - {"/plan"} <= set(got) <= set(TOPICS):
            fail(f"{path}: topics {sorted(got)}, want {sorted(TOPICS)}")
        got.setdefault("/plan", [])
    for topic in TOPICS:
        if len(a[topic]) != len(b[topic]):
            fail(f"{path}: {topic}: {len(a[topic])} messages (mcap), {len(b[topic])} (rosbags)")
        for i, ((ta, ma), (tb, mb)) in enumerate(zip(a[topic], b[topic])):
            # As JSON text, so that a NaN (a lost sample's figure) equals NaN.
            if ta != tb or json.dumps(plain(ma)) != json.dumps(plain(mb)):
                fail(f"{path}: {topic} message {i}: the readers differ:\n{plain(ma)}\n{plain(mb)}")
    with open(run["csv"], newline="") as f:
        rows = list(csv.DictReader(f))
    n = len(rows)
    # A sample the localisation lost (NaN in the CSV) has no /odom message.
    measured = [i for i, r in enumerate(rows) if math.isfinite(float(r["v_meas"]))]
    per_row = {topic: a[topic] for topic in ["/ground_truth/odom", "/cmd_vel", "/infeat/status"]}
    per_row["/odom"] = [None] * n
    if len(a["/odom"]) != len(measured):
        fail(f"{path}: /odom: {len(a['/odom'])} messages for {len(measured)} measured rows")
    for i, message in zip(measured, a["/odom"]):
        per_row["/odom"][i] = message
    for topic in ["/ground_truth/odom", "/cmd_vel", "/infeat/status"]:
        if len(a[topic]) != n:
            fail(f"{path}: {topic}: {len(a[topic])} messages for {n} CSV rows")
    tol = 2e-6  # the CSV's 6 decimals, and an ulp
    for i, r in enumerate(rows):
        where = f"{path} row {i}"
        t = float(r["t"])
        for topic in per_row:
            if per_row[topic][i] is None:
                continue
            ns, m = per_row[topic][i]
            if ns != stamp_ns(m.header):
                fail(f"{where}: {topic} log time {ns} against header stamp {stamp_ns(m.header)}")
            near(ns * 1e-9, t, 6e-4, f"{where}: {topic} time")
        for topic, suffix in [("/ground_truth/odom", ""), ("/odom", "_meas")]:
            if per_row[topic][i] is None:
                continue
            m = per_row[topic][i][1]
            p, tw = m.pose.pose, m.twist.twist
            near(p.position.x, float(r["x" + suffix]), tol, f"{where}: {topic} x")
            near(p.position.y, float(r["y" + suffix]), tol, f"{where}: {topic} y")
            angle_near(yaw(p.orientation), float(r["theta" + suffix]), tol, f"{where}: {topic} yaw")
            near(tw.linear.x, float(r["v" + suffix]), tol, f"{where}: {topic} v")
            near(tw.angular.z, float(r["omega" + suffix]), tol, f"{where}: {topic} omega")
        c = per_row["/cmd_vel"][i][1].twist
        near(c.linear.x, float(r["v_cmd"]), tol, f"{where}: /cmd_vel v")
        near(c.angular.z, float(r["omega_cmd"]), tol, f"{where}: /cmd_vel omega")
        s = per_row["/infeat/status"][i][1]
        near(s.lateral_error, float(r["lateral_error"]), tol, f"{where}: lateral error")
        near(s.lateral_error_measured, float(r["lateral_error_meas"]), tol, f"{where}: measured")
        near(s.heading_error, float(r["heading_error"]), tol, f"{where}: heading error")
        near(s.progress, float(r["progress"]), 1e-4, f"{where}: progress")
        if s.mode != r["mode"] or str(s.active) != r["active"] or s.active_model != r["active_model"]:
            fail(f"{where}: status {s.mode}/{s.active}/{s.active_model}, CSV {r['mode']}/{r['active']}/{r['active_model']}")
        names = [k[len("posterior_"):] for k in r if k.startswith("posterior_")]
        if list(s.candidates) != names or len(s.posterior) != len(names):
            fail(f"{where}: candidates {list(s.candidates)}, CSV {names}")
        for name, p in zip(names, s.posterior):
            near(float(p), float(r["posterior_" + name]), tol, f"{where}: posterior {name}")
    course = a["/course"]
    if len(course) != 1 or len(course[0][1].poses) < 2:
        fail(f"{path}: {len(course)} course messages")
    got = [[q.pose.position.x, q.pose.position.y] for q in course[0][1].poses]
    if "course" in run and got != run["course"]:
        fail(f"{path}: course {got[:3]}… against {run['course'][:3]}…")
    plans = a["/plan"]
    want = run.get("plans", [])
    if want == "optimal":
        # One plan per sample the SMPC planned at, stamped at its time.
        times = [float(r["t"]) for r in rows if r["mode"] == "optimal"]
        if len(plans) != len(times):
            fail(f"{path}: {len(plans)} plans for {len(times)} optimal samples")
        for k, ((ns, m), t) in enumerate(zip(plans, times)):
            near(ns * 1e-9, t, 6e-4, f"{path}: plan {k} time")
            if len(m.poses) != run.get("horizon", 30):
                fail(f"{path}: plan {k} has {len(m.poses)} poses")
            stamps = [stamp_ns(q.header) for q in m.poses]
            if not all(ns < a_ < b_ for a_, b_ in zip(stamps, stamps[1:])):
                fail(f"{path}: plan {k}: stamps do not increase after the sample")
    else:
        if len(plans) != len(want):
            fail(f"{path}: {len(plans)} plans, {len(want)} logged")
        for k, ((ns, m), w) in enumerate(zip(plans, want)):
            if ns != w["t_ns"]:
                fail(f"{path}: plan {k} at {ns} ns, logged at {w['t_ns']}")
            poses = [[q.pose.position.x, q.pose.position.y, yaw(q.pose.orientation)] for q in m.poses]
            if len(poses) != len(w["poses"]):
                fail(f"{path}: plan {k}: {len(poses)} poses, {len(w['poses'])} logged")
            for j, (g, e) in enumerate(zip(poses, w["poses"])):
                if g[:2] != e[:2]:
                    fail(f"{path}: plan {k} pose {j}: {g} against {e}")
                angle_near(g[2], e[2], 1e-12, f"{path}: plan {k} pose {j} yaw")
    counts = ", ".join(f"{t} {len(a[t])}" for t in TOPICS)
    print(f"check_mcap: {path}: mcap-ros2-support and rosbags agree; matches its log ({counts})")


def main(argv):
    if len(argv) >= 3 and argv[0] == "bag":
        start_ns, stamped = 0, False
        rest = argv[3:]
        while rest:
            if rest[0] == "--start-ns" and len(rest) > 1:
                start_ns, rest = int(rest[1]), rest[2:]
            elif rest[0] == "--stamped":
                stamped, rest = True, rest[1:]
            else:
                fail(f"unknown option {rest[0]!r}")
        write_bag(argv[1], argv[2], start_ns, stamped)
    elif len(argv) == 2 and argv[0] == "check":
        with open(argv[1]) as f:
            runs = json.load(f)["runs"]
        if not runs:
            fail("no runs to check")
        for run in runs:
            check_run(run)
    else:
        print(__doc__, file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main(sys.argv[1:])
