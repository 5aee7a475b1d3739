#!/usr/bin/env python3
"""Scans starts from rest for barrier breaches of the BLF loop (the README's count).

Every q(0) = q_d(0) + e(0) on a grid of e(0) (step 0.05 rad over [-0.55, 0.55]^2) with qdot(0) = 0 that
satisfies Assumption 3 and Lemma 1 (||e(0)|| < kappa, ||edot(0)|| < delta2, ||r(0)|| < kappa) is run for
30 s with the BLF controller on the analytic arm (the Simbody plant's qddot agrees with it to 7e-15; the
breach checked on both for q(0) = [0.05, 2.25] is at the same time), and the
run's report says whether the barrier was breached and when.

    examples/paper_comparison/breach_scan.py [build/examples/paper_comparison]
"""
import itertools
import json
import math
import subprocess
import sys
import tempfile

ALPHA, KAPPA, DELTA2 = 0.6, 0.5625, 1.5           # the paper's design (paper_comparison --print-scenario)
QD0, QDOTD0 = (0.0, 2.0), (0.5, 0.0)             # q_d(0) and qdot_d(0) of the paper's reference
STEP, HALF_WIDTH = 0.05, 0.55


def main():
    binary = sys.argv[1] if len(sys.argv) > 1 else "build/examples/paper_comparison"
    count = int(round(2 * HALF_WIDTH / STEP)) + 1
    grid = [round(-HALF_WIDTH + STEP * k, 10) for k in range(count)]
    runs = []
    with tempfile.TemporaryDirectory() as out:
        for e in itertools.product(grid, grid):
            r0 = math.hypot(-QDOTD0[0] + ALPHA * e[0], -QDOTD0[1] + ALPHA * e[1])
            if not (math.hypot(*e) < KAPPA and math.hypot(*QDOTD0) < DELTA2 and r0 < KAPPA):
                continue
            q0 = (QD0[0] + e[0], QD0[1] + e[1])
            done = subprocess.run([binary, "--controller", "blf", "--plant", "analytic", "--no-plots", "--t-final", "30",
                                   f"--q0={q0[0]:.10g},{q0[1]:.10g}", "--qdot0", "0,0", "--out", out],
                                  capture_output=True, text=True)
            if done.returncode not in (0, 1):
                sys.exit(f"breach_scan: paper_comparison exited {done.returncode}:\n{done.stderr}")
            with open(f"{out}/report.json") as f:
                breach = json.load(f)["controllers"]["blf"]["barrier_breach"]
            runs.append((q0, r0, breach["t"] if breach else None))
            print(f"q(0) = [{q0[0]:+.2f}, {q0[1]:.2f}]  ||r(0)|| = {r0:.4f}  "
                  + (f"breach at t = {breach['t']:.4f} s" if breach else "no breach"), flush=True)
    breached = [r for r in runs if r[2] is not None]
    print(f"{len(runs)} admissible starts, {len(breached)} breach the barrier", end="")
    if breached:
        print(f", all with ||r(0)|| >= {min(r[1] for r in breached):.3f}, at t = {min(r[2] for r in breached):.2f}"
              f" to {max(r[2] for r in breached):.2f} s", end="")
    print()


if __name__ == "__main__":
    main()
