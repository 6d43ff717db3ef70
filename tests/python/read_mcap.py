"""Reads a coop-teleop recording back with the `mcap` package (an MCAP reader that is not
the project's) and reports, as one JSON object on stdout, what tests/recording.rs checks:

- per topic: its schema's name and encoding, the message encoding, how many messages, how
  many fail to validate against their channel's schema (every channel is JSON with a JSON
  Schema: coop.State, and Foxglove's well-known FrameTransforms, SceneUpdate and Log), and
  the first failure;
- every /coop/state message's tick, time and log time;
- for every /tf message, the chain world -> base -> mount -> EE composed per arm, compared
  with the state of the same log time (its bases' and EEs' world poses): the largest
  position and angle differences, and the chained EE positions by tick;
- the attachments' names.

Usage: python read_mcap.py FILE
"""

import json
import math
import sys

import jsonschema
from mcap.reader import make_reader


def qmul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def rotate(q, v):
    x, y, z, _ = qmul(qmul(q, (v[0], v[1], v[2], 0.0)), (-q[0], -q[1], -q[2], q[3]))
    return (x, y, z)


def compose(a, b):
    """a * b for poses (p, q)."""
    pa, qa = a
    pb, qb = b
    r = rotate(qa, pb)
    return ((pa[0] + r[0], pa[1] + r[1], pa[2] + r[2]), qmul(qa, qb))


def angle_between(qa, qb):
    dot = abs(sum(x * y for x, y in zip(qa, qb)))
    return 2.0 * math.acos(min(1.0, dot))


def chain(frames, child):
    """The world pose of `child` and the frames walked, from the child up to the world."""
    pose = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    walked = [child]
    while child != "world":
        if child not in frames or len(walked) > 16:
            return None, walked
        parent, local = frames[child]
        pose = compose(local, pose)
        child = parent
        walked.append(child)
    return pose, walked


def main(path):
    topics = {}
    validators = {}
    states = {}
    tfs = {}
    report_states = []
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            t = topics.setdefault(
                channel.topic,
                {
                    "schema": schema.name,
                    "schema_encoding": schema.encoding,
                    "message_encoding": channel.message_encoding,
                    "count": 0,
                    "invalid": 0,
                    "first_error": None,
                },
            )
            t["count"] += 1
            if channel.id not in validators:
                s = json.loads(schema.data)
                cls = jsonschema.validators.validator_for(s)
                cls.check_schema(s)
                validators[channel.id] = cls(s)
            data = json.loads(message.data)
            errors = list(validators[channel.id].iter_errors(data))
            if errors:
                t["invalid"] += 1
                if t["first_error"] is None:
                    t["first_error"] = str(errors[0])[:500]
            if channel.topic == "/coop/state":
                states[message.log_time] = data
                report_states.append([data["tick"], data["time"], message.log_time])
            elif channel.topic == "/tf":
                tfs[message.log_time] = data
        f.seek(0)
        attachments = [a.name for a in make_reader(f).iter_attachments()]

    checked = 0
    unmatched = 0
    max_dp = 0.0
    max_angle = 0.0
    ee_by_tick = {}
    paths = set()
    for log_time, tf in tfs.items():
        state = states.get(log_time)
        if state is None:
            unmatched += 1
            continue
        frames = {
            t["child_frame_id"]: (
                t["parent_frame_id"],
                (
                    (t["translation"]["x"], t["translation"]["y"], t["translation"]["z"]),
                    (t["rotation"]["x"], t["rotation"]["y"], t["rotation"]["z"], t["rotation"]["w"]),
                ),
            )
            for t in tf["transforms"]
        }
        ees = {}
        for robot in state["robots"]:
            pairs = []
            if robot.get("base") and robot["base"].get("pose"):
                pairs.append((robot["id"] + ".base", robot["base"]["pose"]))
            if robot.get("arm") and robot["arm"].get("ee"):
                pairs.append((robot["id"] + ".arm", robot["arm"]["ee"]))
            for frame, streamed in pairs:
                pose, walked = chain(frames, frame)
                if pose is None:
                    unmatched += 1
                    continue
                paths.add(" <- ".join(walked))
                p, q = pose
                max_dp = max(max_dp, math.dist(p, streamed["p"]))
                max_angle = max(max_angle, angle_between(q, streamed["q"]))
                checked += 1
                if frame.endswith(".arm"):
                    ees[frame] = list(p)
        ee_by_tick[str(state["tick"])] = ees

    json.dump(
        {
            "topics": topics,
            "states": report_states,
            "chain": {
                "checked": checked,
                "unmatched": unmatched,
                "max_position_error_m": max_dp,
                "max_angle_error_rad": max_angle,
                "paths": sorted(paths),
                "ee_by_tick": ee_by_tick,
            },
            "attachments": attachments,
        },
        sys.stdout,
    )


if __name__ == "__main__":
    main(sys.argv[1])
