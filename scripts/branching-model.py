#!/usr/bin/env python3
"""A branching model of BELT's search progress under uniform node selection.

Each of N iterations picks a tree node uniformly at random and grows one edge from it; an
edge from a node whose path has done k of the chain's L tasks does task k + 1 with
probability q[k] (the "next task done" rates of `belt report`'s "Where the trees grow"
table), and otherwise its end has done k too. The model prints, over seeded trials, how often
some node reaches L tasks done within N iterations (a found plan) and the nodes' shares by
tasks done. It is a model, not the planner: docs/results.md compares it with measured trees.

    python3 scripts/branching-model.py --q 0.054,0.035,0.031,0.013
    python3 scripts/branching-model.py --q 0.08 --trials 1000
"""
import argparse
import random


def run(q, n, length, trials, seed):
    rng = random.Random(seed)
    found = 0
    shares = [0.0] * (length + 1)
    for _ in range(trials):
        levels = [0]
        counts = [1] + [0] * length
        for _ in range(n):
            p = levels[rng.randrange(len(levels))]
            c = p + 1 if p < length and rng.random() < q[p] else p
            levels.append(c)
            counts[c] += 1
        found += counts[length] > 0
        for k in range(length + 1):
            shares[k] += counts[k] / len(levels)
    return found / trials, [s / trials for s in shares]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--q", required=True,
                    help="next-task probability per edge, one value for every level or one per level (comma-separated)")
    ap.add_argument("--samples", type=int, default=2500, help="iterations (edges) per plan")
    ap.add_argument("--length", type=int, default=4, help="chain length")
    ap.add_argument("--trials", type=int, default=400, help="simulated plans")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    try:
        q = [float(x) for x in a.q.split(",")]
    except ValueError:
        ap.error(f"--q {a.q!r}: expected probabilities in [0, 1] separated by commas")
    if len(q) == 1:
        q = q * a.length
    if len(q) != a.length or not all(0.0 <= x <= 1.0 for x in q):
        ap.error(f"--q needs 1 or {a.length} probabilities in [0, 1], got {a.q!r}")
    f, s = run(q, a.samples, a.length, a.trials, a.seed)
    print(f"q per level {q}: found {100 * f:.1f}% of {a.trials} plans; nodes by tasks done "
          + " / ".join(f"{100 * x:.1f}%" for x in s))


if __name__ == "__main__":
    main()
