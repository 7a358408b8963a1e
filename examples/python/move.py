#!/usr/bin/env python3
"""A closed-loop move of the PAUL arm from Python, over zenoh.

Asks the motion service (`paul-motion`) for one move and prints its report.
Nothing here is PAUL code: only the `eclipse-zenoh` client (pip install
eclipse-zenoh==1.10.2) and the rig file, for where the services listen.

    python3 examples/python/move.py --config deploy/sim.toml --position 20,-30,-375

The request and the report are the JSON shapes in examples/python/README.md.
"""
import argparse
import json
import sys
import tomllib

import zenoh


def open_rig(config_path):
    """A zenoh session joined to the rig the rig file describes, and its namespace."""
    with open(config_path, "rb") as f:
        rig = tomllib.load(f)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    endpoints = list(rig["zenoh"].get("listen", {}).values()) + rig["zenoh"].get("connect", [])
    conf.insert_json5("connect/endpoints", json.dumps(endpoints))
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf), rig["rig"].get("namespace", "paul")


def ask(session, key, request, timeout_s=600.0):
    """One query: the reply's JSON, or an exception with the service's error."""
    for reply in session.get(key, payload=json.dumps(request), timeout=timeout_s):
        if reply.ok is not None:
            return json.loads(reply.ok.payload.to_string())
        raise RuntimeError(json.loads(reply.err.payload.to_string()))
    raise TimeoutError(f"no answer on {key}: is paul-motion running?")


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default="deploy/sim.toml", help="the rig file")
    p.add_argument("--position", required=True, help="target x,y,z in mm")
    p.add_argument("--open-loop", action="store_true", help="no corrections")
    p.add_argument("--pose-source", default="beacon", choices=["beacon", "truth"])
    a = p.parse_args()

    session, ns = open_rig(a.config)
    with session:
        report = ask(session, f"{ns}/motion/move", {
            "target": {"position_mm": [float(v) for v in a.position.split(",")]},
            "closed_loop": not a.open_loop,
            "pose_source": a.pose_source,
        })
    print(json.dumps(report))
    last = report["steps"][-1] if report["steps"] else None
    if last is None:
        print(f"nothing moved: {report['end']}", file=sys.stderr)
        return 1
    print(f"reached {last['reached']['position_mm']} mm, {last['error_mm']:.2f} mm "
          f"from the target after {len(report['steps'])} steps ({report['end']['kind']})",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
