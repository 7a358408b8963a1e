#!/usr/bin/env python3
"""Closed-loop moves to random reachable targets, judged by the simulated truth.

Each target is the solver's forward prediction for random inflation times
under the paper's rules (at most two bladders a segment), so the arm can
reach it; the motion service moves there closed loop through the cameras
(or `--pose-source truth`), and the simulated rig's truth, read after the
move, says where the tip really is. Prints one JSON line per move, then a
summary line `{"summary": ...}`. Only the `eclipse-zenoh` client is used.

    python3 examples/python/random_moves.py --config deploy/sim.toml --targets 10
"""
import argparse
import json
import math
import random
import sys
import time
import tomllib

import zenoh

from move import ask, open_rig


def random_times(rig, rng, share):
    """Times under the paper's rules: per segment, two of its bladders inflated."""
    segments = rig["arm"].get("segments", 3)
    t_max = rig["rig"].get("t_max_ms", 1000.0) * share
    times = []
    for _ in range(segments):
        seg = [0.0, 0.0, 0.0]
        for b in rng.sample(range(3), 2):
            seg[b] = math.floor(rng.uniform(0.15, 1.0) * t_max)
        times += seg
    return times


def ask_model(session, key, request, wait_s=120.0):
    """`ask`, waiting while the solver still fits its model (`unavailable`)."""
    deadline = time.time() + wait_s
    while True:
        try:
            return ask(session, key, request)
        except RuntimeError as e:
            if e.args[0].get("error") != "unavailable" or time.time() > deadline:
                raise
            time.sleep(0.5)


def truth_now(session, ns, after_ns, timeout_s=10.0):
    """The first simulated truth stamped after `after_ns`."""
    sub = session.declare_subscriber(f"{ns}/sim/truth")
    deadline = time.time() + timeout_s
    try:
        while time.time() < deadline:
            s = sub.try_recv()
            if s is None:
                time.sleep(0.01)
                continue
            t = json.loads(s.payload.to_string())
            if t["stamp_ns"] >= after_ns:
                return t
    finally:
        sub.undeclare()
    raise TimeoutError("no simulated truth: is paul-sim running?")


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default="deploy/sim.toml", help="the rig file")
    p.add_argument("--targets", type=int, default=10)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--pose-source", default="beacon", choices=["beacon", "truth"])
    p.add_argument("--jacobian", default="analytic", choices=["analytic", "finite_difference"])
    p.add_argument("--tol-mm", type=float, default=1.0, help="closed loop: stop within this, mm")
    p.add_argument("--max-steps", type=int, default=4, help="closed loop: most corrections")
    p.add_argument("--time-share", type=float, default=0.7,
                   help="largest time, as a share of t_max_ms (room for corrections)")
    a = p.parse_args()
    with open(a.config, "rb") as f:
        rig = tomllib.load(f)
    rng = random.Random(a.seed)
    session, ns = open_rig(a.config)
    errors, cams, steps, seconds = [], [], [], []
    with session:
        for i in range(a.targets):
            fk = ask_model(session, f"{ns}/solver/fk", {"times_ms": random_times(rig, rng, a.time_share)})
            target = fk["position_mm"]
            started = time.time()
            report = ask(session, f"{ns}/motion/move", {
                "target": {"position_mm": target},
                "closed_loop": True,
                "tol_mm": a.tol_mm,
                "max_steps": a.max_steps,
                "pose_source": a.pose_source,
                "jacobian": a.jacobian,
            })
            took = time.time() - started
            if not report["steps"]:
                print(json.dumps({"target": target, "end": report["end"]}))
                continue
            truth = truth_now(session, ns, time.time_ns())
            err = math.dist(truth["position_mm"], target)
            last = report["steps"][-1]
            errors.append(err)
            cams.append(last["error_mm"])
            steps.append(len(report["steps"]))
            seconds.append(took)
            print(json.dumps({
                "target": target, "truth_error_mm": round(err, 3),
                "measured_error_mm": round(last["error_mm"], 3),
                "open_loop_error_mm": round(report["steps"][0]["error_mm"], 3),
                "steps": len(report["steps"]), "seconds": round(took, 2),
                "end": report["end"]["kind"],
            }), flush=True)
    n = max(len(errors), 1)
    print(json.dumps({"summary": {
        "moves": len(errors), "of": a.targets,
        "truth_mean_mm": round(sum(errors) / n, 3),
        "truth_max_mm": round(max(errors, default=float("nan")), 3),
        "measured_mean_mm": round(sum(cams) / n, 3),
        "steps_mean": round(sum(steps) / n, 2),
        "seconds_mean": round(sum(seconds) / n, 2),
        "jacobian": a.jacobian, "pose_source": a.pose_source,
        "tol_mm": a.tol_mm, "max_steps": a.max_steps,
    }}))
    return 0 if len(errors) == a.targets else 1


if __name__ == "__main__":
    sys.exit(main())
