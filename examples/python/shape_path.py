#!/usr/bin/env python3
"""A shape drawn by the PAUL arm, each point judged by the simulated truth.

Asks the motion service for a path along a shape (square, triangle or
circle) and, while it runs, keeps the simulated rig's truth; each point's
error is the truth's distance to its target at the stamp of the point's last
step (the settled pose the move ended on). Prints one JSON line per point,
then `{"summary": ...}` with the truth's and the measurement's figures.
Only the `eclipse-zenoh` client is used.

    python3 examples/python/shape_path.py --config deploy/sim.toml --shape square --size 60
"""
import argparse
import bisect
import json
import math
import sys
import threading

from move import ask, open_rig


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default="deploy/sim.toml", help="the rig file")
    p.add_argument("--shape", default="square", choices=["square", "triangle", "circle"])
    p.add_argument("--size", type=float, default=60.0, help="side (or diameter), mm")
    p.add_argument("--center", default="0,0,-385", help="the shape's centre x,y,z, mm")
    p.add_argument("--points", type=int, default=20, help="targets along the outline")
    p.add_argument("--open-loop", action="store_true", help="no corrections")
    p.add_argument("--pose-source", default="beacon", choices=["beacon", "truth"])
    a = p.parse_args()

    session, ns = open_rig(a.config)
    stamps, positions, lock = [], [], threading.Lock()

    def on_truth(sample):
        t = json.loads(sample.payload.to_string())
        with lock:
            stamps.append(t["stamp_ns"])
            positions.append(t["position_mm"])

    with session:
        sub = session.declare_subscriber(f"{ns}/sim/truth", on_truth)
        report = ask(session, f"{ns}/motion/path", {
            "shape": {"kind": a.shape, "size_mm": a.size,
                      "center_mm": [float(v) for v in a.center.split(",")],
                      "points": a.points},
            "closed_loop": not a.open_loop,
            "pose_source": a.pose_source,
        }, timeout_s=7200.0)
        sub.undeclare()
    truth_errors, measured, steps = [], [], []
    for i, move in enumerate(report["moves"]):
        if not move["steps"]:
            print(json.dumps({"point": i, "end": move["end"]}))
            continue
        last = move["steps"][-1]
        with lock:
            k = bisect.bisect_left(stamps, last["stamp_ns"])
            k = min(k, len(stamps) - 1)
            truth = positions[k]
        err = math.dist(truth, move["target"]["position_mm"])
        truth_errors.append(err)
        measured.append(last["error_mm"])
        steps.append(len(move["steps"]))
        print(json.dumps({"point": i, "truth_error_mm": round(err, 3),
                          "measured_error_mm": round(last["error_mm"], 3),
                          "steps": len(move["steps"]), "end": move["end"]["kind"]}),
              flush=True)
    n = max(len(truth_errors), 1)
    print(json.dumps({"summary": {
        "shape": a.shape, "size_mm": a.size, "points": a.points,
        "closed_loop": not a.open_loop, "pose_source": a.pose_source,
        "moved": len(truth_errors),
        "truth_mean_mm": round(sum(truth_errors) / n, 3),
        "truth_max_mm": round(max(truth_errors, default=float("nan")), 3),
        "measured_mean_mm": round(sum(measured) / n, 3),
        "outline_mean_mm": report.get("outline_mm", {}).get("mean"),
        "steps_mean": round(sum(steps) / n, 2),
    }}))
    return 0 if len(truth_errors) == a.points else 1


if __name__ == "__main__":
    sys.exit(main())
