#!/usr/bin/env python3
"""`bench lockstep` and `bench loop` of two builds of the project, in alternating rounds on
the same machine, and their ratios side by side.

    scripts/compare_builds.py --old TREE --new TREE [--pairs 3] [--only loop] [--out FILE]
    scripts/compare_builds.py --reanalyse FILE

TREE is a checkout with its release build (TREE/target/release/bench and its siblings);
each build runs in its own tree, on its own scenario files. The rounds alternate old, new,
old, new, ... so that a drift of the machine's load falls on both. Each round's figures come
from the summary the benchmark wrote (lockstep.json, loop.json); FILE gets them with the
machine, both commits and the date, and the medians:

- lockstep: the executive's wall time per tick against the raw chain's
  (`ours_wall_over_raw_chain`, 1 is the chain's speed, higher is slower) and its speed
  (`ours.sim_to_wall`);
- loop: the torque round trip's p50 and p99 against the raw chain's (`round_trip.ratio`),
  the misses, and cyclictest's p99 and max from the same round.
"""

import argparse
import datetime
import json
import os
import platform
import random
import statistics
import subprocess
import sys


def commit(tree):
    r = subprocess.run(["git", "-C", tree, "rev-parse", "--short", "HEAD"],
                       capture_output=True, text=True)
    dirty = subprocess.run(["git", "-C", tree, "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True).stdout.strip()
    return r.stdout.strip() + ("+changes" if dirty else "")


def bench(tree, args, out):
    exe = os.path.join(tree, "target", "release", "bench")
    cmd = [exe] + args + ["--out", out]
    r = subprocess.run(cmd, cwd=tree, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"{' '.join(cmd)} (in {tree}) failed with {r.returncode}: {r.stderr[-2000:]}")


def lockstep_round(tree, out):
    bench(tree, ["lockstep", "scenarios/puma-eye-in-hand.toml", "--rounds", "1"], out)
    with open(os.path.join(out, "lockstep.json")) as f:
        j = json.load(f)
    return {
        "ours_wall_over_raw_chain": j["ours_wall_over_raw_chain"],
        "ours_sim_to_wall": j["ours"]["sim_to_wall"],
        "raw_chain_sim_to_wall": j["raw_chain"]["sim_to_wall"],
    }


def loop_round(tree, out):
    bench(tree, ["loop", "scenarios/puma-eye-in-hand.toml", "--rounds", "2"], out)
    with open(os.path.join(out, "loop.json")) as f:
        j = json.load(f)
    rt = j["round_trip"]
    return {
        "round_trip_p50_ratio": rt["ratio"]["p50"],
        "round_trip_p99_ratio": rt["ratio"]["p99"],
        "round_trip_p99_ns": rt["ours"]["p99_ns"],
        "misses": j["misses"]["ours"],
        "raw_chain_misses": j["misses"]["raw_chain"],
        "cyclictest_p99_ns": (j.get("cyclictest") or {}).get("p99_ns"),
        "cyclictest_max_ns": (j.get("cyclictest") or {}).get("max_ns"),
    }


def medians(rounds):
    if not rounds:
        return {}
    keys = rounds[0].keys()
    out = {}
    for k in keys:
        v = [r[k] for r in rounds if isinstance(r.get(k), (int, float))]
        out[k] = statistics.median(v) if v else None
    return out


def paired(rounds):
    """Per pair, new over old, for every figure of both builds' rounds: the median of those
    ratios and a 95 % bootstrap interval of it (5000 resamples, fixed seed). Pairs ran back to
    back, so a drift of the machine falls on both halves of a ratio."""
    out = {}
    for kind in ("lockstep", "loop"):
        old, new = rounds["old"][kind], rounds["new"][kind]
        if not old:
            continue
        out[kind] = {}
        for k in (k for k in old[0] if "misses" not in k):
            r = [b[k] / a[k] for a, b in zip(old, new)
                 if isinstance(a.get(k), (int, float)) and isinstance(b.get(k), (int, float)) and a[k]]
            if len(r) < 2:
                continue
            rng = random.Random(1)
            boots = sorted(statistics.median(rng.choices(r, k=len(r))) for _ in range(5000))
            out[kind][k] = {"median": statistics.median(r), "ci95": [boots[124], boots[4874]],
                            "pairs": len(r)}
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--old")
    ap.add_argument("--new")
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--out", default="runs/compare-builds.json")
    ap.add_argument("--work", default="runs/compare-builds")
    ap.add_argument("--only", choices=["lockstep", "loop"], help="one of the two benchmarks")
    ap.add_argument("--reanalyse", metavar="FILE",
                    help="add the paired ratios to an earlier result file and print them")
    a = ap.parse_args()
    if a.reanalyse:
        with open(a.reanalyse) as f:
            result = json.load(f)
        result["paired_new_over_old"] = paired(result["rounds"])
        with open(a.reanalyse, "w") as f:
            json.dump(result, f, indent=1)
        print(json.dumps(result["paired_new_over_old"], indent=1))
        return
    if not (a.old and a.new):
        ap.error("--old and --new are required (or --reanalyse FILE)")
    trees = {"old": os.path.abspath(a.old), "new": os.path.abspath(a.new)}
    work = os.path.abspath(a.work)
    rounds = {b: {"lockstep": [], "loop": []} for b in trees}
    for i in range(a.pairs):
        for b, tree in trees.items():
            for kind, fn in (("lockstep", lockstep_round), ("loop", loop_round)):
                if a.only and kind != a.only:
                    continue
                r = fn(tree, os.path.join(work, f"{b}-{kind}-{i}"))
                rounds[b][kind].append(r)
                print(f"pair {i + 1}, {b}, {kind}: {r}", flush=True)
    result = {
        "benchmark": "compare_builds",
        "command": " ".join(sys.argv),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "machine": {"host": platform.node(), "kernel": platform.release(),
                    "cpus": os.cpu_count()},
        "builds": {b: {"tree": t, "commit": commit(t)} for b, t in trees.items()},
        "pairs": a.pairs,
        "rounds": rounds,
        "median": {b: {k: medians(v) for k, v in r.items()} for b, r in rounds.items()},
        "paired_new_over_old": paired(rounds),
    }
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(result, f, indent=1)
    m = result["median"]
    print(f"\nmedians over {a.pairs} alternated pairs (old {result['builds']['old']['commit']}, "
          f"new {result['builds']['new']['commit']}):")
    for kind in ("lockstep", "loop"):
        if not rounds["old"][kind]:
            continue
        for k in m["old"][kind]:
            print(f"  {kind} {k}: old {m['old'][kind][k]}, new {m['new'][kind][k]}")
    for kind, figures in result["paired_new_over_old"].items():
        for k, v in figures.items():
            print(f"  {kind} {k}, new/old per pair: median {v['median']:.3f}, "
                  f"95 % interval {v['ci95'][0]:.3f} to {v['ci95'][1]:.3f}")
    print(f"written to {a.out}")


if __name__ == "__main__":
    main()
