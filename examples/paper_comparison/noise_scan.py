#!/usr/bin/env python3
"""Scans sensor noise on q̇ for the BLF loop's limit (the README's noise limit).

For each standard deviation of noise on the measured q̇ (rad/s, with 1e-3 rad on q) and each of three seeds,
both controllers run the paper's scenario for 30 s on the analytic arm, and the run's report says whether
the BLF run breached its barrier, and when, how far its estimate of fd1 (the arm's: 5.3) drifted, and how
the classical run, which has no barrier, did. The paper's laws have no robust modification: the scan finds
where the drift noise drives takes the BLF run through its barrier.

    examples/paper_comparison/noise_scan.py [build/examples/paper_comparison] [--sigma S]

--sigma gives both controllers a σ-modification (not in the paper: θ̂̇ gains −σ Γ θ̂), to see it bound the drift.
"""
import argparse
import json
import subprocess
import sys
import tempfile

Q_NOISE = 1e-3                                       # rad, on each measured joint angle
QDOT_NOISES = (0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.08)  # rad/s
SEEDS = (1, 2, 3)
FD1 = 5.3                                            # the analytic arm's fd1 (N·m·s)


def run(binary, out, qdot_noise, seed, sigma):
    done = subprocess.run([binary, "--plant", "analytic", "--no-plots", "--t-final", "30", "--q-noise", f"{Q_NOISE:g}",
                           "--qdot-noise", f"{qdot_noise:g}", "--noise-seed", str(seed), "--sigma", f"{sigma:g}",
                           "--out", out],
                          capture_output=True, text=True)
    if done.returncode not in (0, 1):
        sys.exit(f"noise_scan: paper_comparison exited {done.returncode}:\n{done.stderr}")
    with open(f"{out}/report.json") as f:
        return json.load(f)["controllers"]


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("binary", nargs="?", default="build/examples/paper_comparison")
    p.add_argument("--sigma", type=float, default=0.0, help="both controllers' σ-modification (default 0: the paper's laws)")
    a = p.parse_args()
    binary, sigma = a.binary, a.sigma
    print(f"sensor noise: {Q_NOISE:g} rad on q; analytic arm, 30 s, rk4 at 1 ms; fd1 = {FD1}; σ-modification {sigma:g}")
    print("| σ on q̇ (rad/s) | seed | BLF | BLF max ‖r‖ | BLF f̂d1 at its end | classical | classical max ‖r‖ |")
    print("|---|---|---|---|---|---|---|")
    limit = None
    with tempfile.TemporaryDirectory() as out:
        for qdot_noise in QDOT_NOISES:
            breached = 0
            for seed in SEEDS:
                c = run(binary, out, qdot_noise, seed, sigma)
                blf, classical = c["blf"], c["classical"]
                breach = blf.get("barrier_breach")
                verdict = f"breach at t = {breach['t']:.3f} s" if breach else ("completed" if blf["completed"] else "failed")
                breached += breach is not None
                print(f"| {qdot_noise:g} | {seed} | {verdict} | {blf['max_norm_r']:.4f} | {blf['final_theta_hat'][1]:.3g} | "
                      f"{'completed' if classical['completed'] else 'failed'} | {classical['max_norm_r']:.4f} |")
            if breached == len(SEEDS) and limit is None:
                limit = qdot_noise
    print(f"every seed's BLF run breaches from σ = {limit:g} rad/s on q̇" if limit else "no σ scanned breaches every seed")


if __name__ == "__main__":
    main()
