#!/usr/bin/env python3
"""Paired comparison of two simulated-picking runs on the same seeded scenes.

    python3 eval/tools/compare_picking.py reports/pick-a cnnb-cl reports/pick-b cnnb-cl

Each argument pair is a benchmark folder (`suction-eval picking --out DIR`) and one of its
planners. Episodes are paired by (level, episode): the benchmark seeds every scene from them,
so both runs start each episode on the same scene. Prints, per level and overall, the success
per attempt and the clearance (objects picked over objects in the scenes) of each, their
differences with 95 % paired bootstrap intervals over episodes (resampled within each level),
and the failures by cause.

It then isolates the planners' own choices from what follows them. Two runs execute the same
grasps, with the same outcomes, until the first attempt at which their planners choose
differently; after it the scenes differ and so does everything else. The success of the two
choices at that first divergent attempt is a paired comparison of the planners on identical
scenes, free of the noise a diverged episode adds.

Standard library only: it reads the episode files (`DIR/episodes/level-L/PLANNER/episode-*.json`).
"""

import argparse
import collections
import glob
import json
import random
import sys


def load(folder, planner):
    episodes = {}
    for path in glob.glob(f"{folder}/episodes/level-*/{planner}/episode-*.json"):
        with open(path) as f:
            e = json.load(f)
        episodes[(e["level"], e["episode"])] = e
    if not episodes:
        sys.exit(f"error: no episodes of planner {planner!r} under {folder}/episodes")
    return episodes


def rate(keys, runs):
    attempts = [a for k in keys for a in runs[k]["attempts"]]
    return sum(a["success"] for a in attempts) / max(len(attempts), 1)


def clearance(keys, runs):
    return sum(runs[k]["picked"] for k in keys) / max(sum(runs[k]["objects"] for k in keys), 1)


def paired(stat, groups, A, B, rng, resamples):
    """`stat(A) − stat(B)` over the episodes of `groups` (lists of keys), with a 95 % paired
    bootstrap interval that resamples episodes within each group."""
    keys = [k for g in groups for k in g]
    boots = []
    for _ in range(resamples):
        ks = [g[rng.randrange(len(g))] for g in groups for _ in g]
        boots.append(stat(ks, A) - stat(ks, B))
    boots.sort()
    lo, hi = boots[int(0.025 * len(boots))], boots[int(0.975 * len(boots)) - 1]
    return f"{100 * (stat(keys, A) - stat(keys, B)):+.1f} [{100 * lo:+.1f}, {100 * hi:+.1f}]"


def cause(attempt):
    f = attempt.get("failure")
    if f is None:
        return "unknown"
    kind = f.get("failure", "unknown")
    return f"{kind} ({f['limit']})" if kind == "dropped" and "limit" in f else kind


def choice(attempt):
    """What the planner chose: where, which object, by which strategy."""
    return (tuple(attempt["position"]), attempt["object"], attempt["strategy"])


def first_divergence(a, b):
    """Index of the first attempt at which the two episodes' choices differ, or None."""
    for i, (x, y) in enumerate(zip(a["attempts"], b["attempts"])):
        if choice(x) != choice(y):
            return i
    return None


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("dir_a")
    p.add_argument("planner_a")
    p.add_argument("dir_b")
    p.add_argument("planner_b")
    p.add_argument("--resamples", type=int, default=2000)
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args()
    A, B = load(args.dir_a, args.planner_a), load(args.dir_b, args.planner_b)
    keys = sorted(set(A) & set(B))
    if not keys:
        sys.exit("error: the two runs share no (level, episode): not the same scenes")
    levels = sorted({k[0] for k in keys})
    by_level = {l: [k for k in keys if k[0] == l] for l in levels}
    name_a, name_b = f"A ({args.dir_a} {args.planner_a})", f"B ({args.dir_b} {args.planner_b})"
    print(f"{len(keys)} paired episodes; A = {args.dir_a} {args.planner_a}, B = {args.dir_b} {args.planner_b}\n")
    print("| level | episodes | success A / B (%) | A − B (points) | clearance A / B (%) | A − B (points) | first divergent choice: episodes, A / B succeed |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    rng = random.Random(args.seed)
    div_total = [0, 0, 0]
    for l in levels + ["**all**"]:
        groups = [by_level[l]] if l != "**all**" else [by_level[m] for m in levels]
        ks = [k for g in groups for k in g]
        div = [0, 0, 0]
        for k in ks:
            i = first_divergence(A[k], B[k])
            if i is not None:
                div[0] += 1
                div[1] += A[k]["attempts"][i]["success"]
                div[2] += B[k]["attempts"][i]["success"]
        if l != "**all**":
            div_total = [t + d for t, d in zip(div_total, div)]
        else:
            div = div_total
        succ = f"{100 * rate(ks, A):.1f} / {100 * rate(ks, B):.1f}"
        clear = f"{100 * clearance(ks, A):.1f} / {100 * clearance(ks, B):.1f}"
        d_succ = paired(rate, groups, A, B, rng, args.resamples)
        d_clear = paired(clearance, groups, A, B, rng, args.resamples)
        print(f"| {l} | {len(ks)} | {succ} | {d_succ} | {clear} | {d_clear} | {div[0]}: {div[1]} / {div[2]} |")
    print("\n(A − B: 95 % paired bootstrap over episodes within each level. First divergent choice: "
          "the episodes in which the two planners ever choose differently, and how often each "
          "one's choice at the first such attempt succeeds — the same scene for both.)\n")
    for name, runs in ((name_a, A), (name_b, B)):
        c = collections.Counter(cause(a) for k in keys for a in runs[k]["attempts"] if not a["success"])
        print(f"failures, {name}: " + ", ".join(f"{n} {v}" for v, n in c.most_common()))


if __name__ == "__main__":
    main()
