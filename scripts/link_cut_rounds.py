#!/usr/bin/env python3
"""Runs the two-host link-cut test (bench/tests/two_hosts.rs: two network namespaces joined by
a veth pair, puma-eye-in-hand in realtime, the network cut for 1 s 3 s in) N times and writes
the pass rate, with each round's outcome, to a result file with the machine, commit and date.

    python3 scripts/link_cut_rounds.py --rounds 20 --out docs/results/link-cut-rounds.json

As root (network namespaces). A round passes when the test does: the loop converged after the
cut, no safe stop, nothing lost from the run log, no tick at a joint limit.
"""

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys

TEST = "across_a_veth_pair_a_network_cut_of_a_second_is_held_through_and_the_loop_converges"


def machine():
    model = ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"host": platform.node(), "kernel": platform.release(), "cpus": os.cpu_count(), "cpu": model}


def commit(root):
    def git(*args):
        return subprocess.run(["git", "-C", root, *args], capture_output=True, text=True).stdout.strip()

    return {"commit": git("rev-parse", "HEAD"), "dirty": bool(git("status", "--porcelain", "--untracked-files=no"))}


def one_round(root, i):
    p = subprocess.run(
        ["cargo", "test", "--release", "-q", "-p", "bench", "--test", "two_hosts", TEST, "--", "--exact", "--nocapture"],
        cwd=root,
        capture_output=True,
        text=True,
    )
    out = p.stdout + p.stderr
    r = {"round": i, "passed": p.returncode == 0}
    for line in out.splitlines():
        if line.startswith("veth cut 1 s: vision "):
            try:
                v = json.loads(line[len("veth cut 1 s: vision "):])
                r["losses"] = v.get("losses")
                r["reinitialisations"] = v.get("reinitialisations")
                r["joint_limit_ticks"] = v.get("joint_limits", {}).get("joint_limit_ticks")
                r["episodes"] = v.get("episodes")
            except json.JSONDecodeError:
                pass
        elif line.startswith("veth cut 1 s: controller held"):
            r["summary"] = line
        elif "panicked at" in line and "failure" not in r:
            at = out.splitlines().index(line)
            r["failure"] = " ".join(out.splitlines()[at : at + 2])[:2000]
    return r


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=20)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    rounds = []
    for i in range(a.rounds):
        r = one_round(root, i)
        rounds.append(r)
        print(f"round {i + 1}/{a.rounds}: {'passed' if r['passed'] else 'FAILED'} {r.get('summary', r.get('failure', ''))[:200]}", flush=True)
    passed = sum(r["passed"] for r in rounds)
    result = {
        "what": "two-host link cut (veth pair down 1 s, 3 s into a 10 s realtime puma-eye-in-hand run)",
        "command": f"python3 scripts/link_cut_rounds.py --rounds {a.rounds} --out {a.out}",
        "date": started,
        "machine": machine(),
        **commit(root),
        "rounds": a.rounds,
        "passed": passed,
        "at_a_joint_limit": sum(1 for r in rounds if (r.get("joint_limit_ticks") or 0) > 0),
        "runs": rounds,
    }
    with open(os.path.join(root, a.out) if not os.path.isabs(a.out) else a.out, "w", encoding="utf-8") as f:
        json.dump(result, f, indent=1)
        f.write("\n")
    print(f"passed {passed} of {a.rounds}; written to {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
