#!/usr/bin/python3
"""Draws the paper's five figures from the CSV logs that paper_comparison writes.

fig1 ||r|| with kappa, fig2 e, fig3 q with q_d, fig4 qdot with qdot_d and the velocity bound,
fig5 tau with tau_max (and the per-joint limit tau_max/sqrt(n)). Both controllers on each figure.
Beyond the paper's five, fig6 the parameter estimates theta_hat with the analytic arm's theta (--theta), the
true one for the paper's URDF. A failed run (--blf-failed / --classical-failed), and one stopped by a signal
(--blf-interrupted / --classical-interrupted), is marked on every figure: a vertical line where its curves end,
and on fig1 a legend entry saying why (with the breach's ||r|| marked).
Uses matplotlib from Debian (python3-matplotlib), headless.
"""
import argparse
import csv
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

STYLE = {"blf": ("BLF + saturation (proposed)", "tab:blue", "-"),
         "classical": ("classical adaptive", "tab:red", "--")}


def read(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ValueError(f"{path}: empty file")
    header, data = rows[0], rows[1:]
    columns = {name: [float(r[i]) for r in data] for i, name in enumerate(header)}
    if "t" not in columns:
        raise ValueError(f"{path}: no 't' column (header: {header})")
    return columns


def joints(columns, name):
    k, out = 1, []
    while f"{name}_{k}" in columns:
        out.append(columns[f"{name}_{k}"])
        k += 1
    if not out:
        raise ValueError(f"no columns '{name}_1'..: header has {sorted(columns)}")
    return out


def norm(series):
    return [math.sqrt(sum(v[i] ** 2 for v in series)) for i in range(len(series[0]))]


def save(fig, out, name):
    fig.tight_layout()
    path = os.path.join(out, name)
    tmp = path + ".tmp.png"
    fig.savefig(tmp, dpi=120)
    os.replace(tmp, path)
    plt.close(fig)


def stacked(rows, height):
    """`rows` axes one above the other, sharing the time axis, as a list (one axis for a one-joint arm too:
    plt.subplots returns a bare Axes for a single row, which the loops over joints cannot iterate)."""
    fig, axes = plt.subplots(rows, 1, figsize=(7, height), sharex=True, squeeze=False)
    return fig, list(axes[:, 0])


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--out", required=True)
    p.add_argument("--blf")
    p.add_argument("--classical")
    p.add_argument("--kappa", type=float, required=True)
    p.add_argument("--beta1", type=float, required=True)
    p.add_argument("--beta2", type=float, required=True)
    p.add_argument("--tau-max", type=float, required=True)
    p.add_argument("--theta", help="the arm's true parameters, comma-separated (drawn on fig6)")
    p.add_argument("--theta-names", help="fig6's axis labels, separated by ';' (default: the paper's p3, fd1, fd2 for "
                   "3 estimates, theta1, theta2, ... otherwise)")
    p.add_argument("--theta-source", default="analytic arm", help="whose parameters --theta are, for fig6's legend")
    p.add_argument("--prismatic", default="", help="1-based joints that are prismatic (units m, m/s, N)")
    p.add_argument("--measured-e", action="store_true",
                   help="e is the controllers' measured error (sensor noise on q), not q − q_d of the logged q")
    for key in ("blf", "classical"):
        p.add_argument(f"--{key}-failed", metavar="T[,NORM_R]",
                       help=f"the {key} run failed at T (a barrier breach: where, with its ||r||); marked on every figure")
        p.add_argument(f"--{key}-interrupted", metavar="T", type=float,
                       help=f"the {key} run was stopped by a signal at T; marked on every figure")
    a = p.parse_args()
    prismatic = {int(i) - 1 for i in a.prismatic.split(",") if i}

    def unit(i, revolute, linear):
        return linear if i in prismatic else revolute

    def norm_unit(revolute, linear):
        return f"{revolute}, {linear}" if prismatic else revolute
    runs = {k: read(v) for k, v in (("blf", a.blf), ("classical", a.classical)) if v}
    if not runs:
        sys.exit("plot_figures: give --blf and/or --classical CSV files")

    def each(draw):
        for key, cols in runs.items():
            label, color, ls = STYLE[key]
            draw(cols, label, color, ls)

    # Where each run that did not complete ended: (time, line style, what ended it).
    ends = []
    for key in ("blf", "classical"):
        failed = getattr(a, f"{key}_failed")
        if failed:
            ends.append((key, float(failed.split(",")[0]), "--", "run failed"))
        stopped = getattr(a, f"{key}_interrupted")
        if stopped is not None:
            ends.append((key, stopped, "-.", "run interrupted"))

    def mark_ends(axes, legend_axis=None):
        """A vertical line on each axis where a run's curves end, so that they do not read as a run that held;
        on `legend_axis` also a legend entry saying which run and when."""
        for key, t, ls, what in ends:
            label, color, _ = STYLE[key]
            for ax in axes:
                ax.axvline(t, color=color, ls=ls, lw=0.8)
            if legend_axis is not None:
                legend_axis.plot([], [], color=color, ls=ls, lw=0.8, label=f"{label}: {what} at t = {t:.4f} s")

    fig, ax = plt.subplots(figsize=(7, 4.6))
    each(lambda c, l, col, ls: ax.plot(c["t"], norm(joints(c, "r")), color=col, ls=ls, label=l))
    ax.axhline(a.kappa, color="k", ls=":", label=f"barrier κ = {a.kappa:.4f}")
    # A failed run's curve just ends: say where and why, so that it does not read as a run that held. A
    # barrier breach is marked where it happened, with its ||r||, in place of the plain legend entry.
    breaches = {}
    for key in ("blf", "classical"):
        failed = getattr(a, f"{key}_failed")
        values = [float(v) for v in failed.split(",")] if failed else []
        if len(values) > 1:
            breaches[key] = values
    mark_ends([ax])
    for key, t, ls, what in ends:
        label, color, _ = STYLE[key]
        if what == "run failed" and key in breaches:
            t, norm_r = breaches[key][:2]
            ax.plot([t], [norm_r], "x", color=color, ms=9, mew=2,
                    label=f"{label}: barrier breached, ‖r‖ = {norm_r:.4f} at t = {t:.4f} s")
        else:
            ax.plot([], [], color=color, ls=ls, lw=0.8, label=f"{label}: {what} at t = {t:.4f} s")
    ax.set(xlabel="time (s)", ylabel=f"‖r‖ ({norm_unit('rad/s', 'm/s')})", title="Fig. 1 — filtered tracking error norm")
    # Below the axes: inside, it hid the curves' ends near the barrier, where a breach is marked.
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, frameon=False)
    fig.subplots_adjust(bottom=0.28)
    save(fig, a.out, "fig1_filtered_error.png")

    n = len(joints(next(iter(runs.values())), "q"))
    fig, axes = stacked(n, 2.6 * n)
    for i, ax in enumerate(axes):
        each(lambda c, l, col, ls: ax.plot(c["t"], joints(c, "e")[i], color=col, ls=ls, label=l))
        ax.set(ylabel=f"e{i + 1} ({unit(i, 'rad', 'm')})")
        ax.axhline(0, color="0.6", lw=0.5)
    axes[0].set_title("Fig. 2 — tracking error e = q − q_d\nas the controllers measure it (sensor noise on q)"
                      if a.measured_e else "Fig. 2 — tracking error e = q − q_d")
    axes[-1].set(xlabel="time (s)")
    mark_ends(axes, axes[0])
    axes[0].legend(fontsize=8)
    save(fig, a.out, "fig2_tracking_error.png")

    fig, axes = stacked(n, 2.6 * n)
    # The reference from the run that reached the latest time: the first run's stopped at its failure (or
    # was empty when it was refused at t = 0) while the other went on. By time, not rows: a run logging
    # every step near its failure has many rows over a short time.
    first = max(runs.values(), key=lambda c: c["t"][-1] if c["t"] else float("-inf"))
    for i, ax in enumerate(axes):
        each(lambda c, l, col, ls: ax.plot(c["t"], joints(c, "q")[i], color=col, ls=ls, label=l))
        ax.plot(first["t"], joints(first, "q_d")[i], color="k", ls=":", label="reference q_d")
        ax.set(ylabel=f"q{i + 1} ({unit(i, 'rad', 'm')})")
    axes[0].set_title(f"Fig. 3 — joint positions (bound ‖q‖ < β₁ = {a.beta1})")
    axes[-1].set(xlabel="time (s)")
    mark_ends(axes, axes[0])
    axes[0].legend(fontsize=8)
    save(fig, a.out, "fig3_position.png")

    fig, axes = stacked(n + 1, 2.6 * (n + 1))
    for i in range(n):
        ax = axes[i]
        each(lambda c, l, col, ls: ax.plot(c["t"], joints(c, "qdot")[i], color=col, ls=ls, label=l))
        ax.plot(first["t"], joints(first, "qdot_d")[i], color="k", ls=":", label="reference q̇_d")
        ax.set(ylabel=f"q̇{i + 1} ({unit(i, 'rad/s', 'm/s')})")
    ax = axes[n]
    each(lambda c, l, col, ls: ax.plot(c["t"], norm(joints(c, "qdot")), color=col, ls=ls, label=l))
    ax.axhline(a.beta2, color="k", ls=":", label=f"bound β₂ = {a.beta2}")
    ax.set(ylabel=f"‖q̇‖ ({norm_unit('rad/s', 'm/s')})", xlabel="time (s)")
    ax.legend(fontsize=8)
    axes[0].set_title("Fig. 4 — joint velocities")
    mark_ends(axes, axes[0])
    axes[0].legend(fontsize=8)
    save(fig, a.out, "fig4_velocity.png")

    fig, axes = stacked(n + 1, 2.6 * (n + 1))
    limit = a.tau_max / math.sqrt(n)
    # With actuators (a lag, effort limits), the torque the controller commanded too (tau_c), faint behind the
    # plant's.
    lagged = any("tau_c_1" in cols for cols in runs.values())
    for i in range(n):
        ax = axes[i]
        each(lambda c, l, col, ls: ax.plot(c["t"], joints(c, "tau")[i], color=col, ls=ls, label=l))
        each(lambda c, l, col, ls: ax.plot(c["t"], joints(c, "tau_c")[i], color=col, ls=ls, lw=0.7, alpha=0.45,
                                           label=f"{l}, commanded") if "tau_c_1" in c else None)
        for s in (1, -1):
            ax.axhline(s * limit, color="0.4", ls=":", lw=0.8)
        ax.set(ylabel=f"τ{i + 1} ({unit(i, 'N·m', 'N')})")
    ax = axes[n]
    each(lambda c, l, col, ls: ax.plot(c["t"], norm(joints(c, "tau")), color=col, ls=ls, label=l))
    ax.axhline(a.tau_max, color="k", ls=":", label=f"τ_max = {a.tau_max}")
    ax.set(ylabel=f"‖τ‖ ({norm_unit('N·m', 'N')})", xlabel="time (s)")
    ax.legend(fontsize=8)
    axes[0].set_title(f"Fig. 5 — control input (per joint ±τ_max/√n = ±{limit:.3f})"
                      + ("\nthe plant's τ after the actuators; faint: the commanded τ_c" if lagged else ""))
    mark_ends(axes, axes[0])
    axes[0].legend(fontsize=8)
    save(fig, a.out, "fig5_input.png")

    estimates = {key: joints(cols, "theta_hat") for key, cols in runs.items()}
    m = len(next(iter(estimates.values())))
    theta = [float(v) for v in a.theta.split(",")] if a.theta else []
    if theta and len(theta) != m:
        raise ValueError(f"--theta has {len(theta)} values, the logs have {m} estimates")
    fig, axes = stacked(m, 2.2 * m)
    # Estimates of θ = [p₃, fd₁, fd₂] (the combining hat does not render in matplotlib's fonts).
    names = ["p₃ (kg·m²)", "fd₁ (N·m·s)", "fd₂ (N·m·s)"] if m == 3 else [f"θ{i + 1}" for i in range(m)]
    if a.theta_names:
        names = a.theta_names.split(";")
        if len(names) != m:
            raise ValueError(f"--theta-names has {len(names)} names, the logs have {m} estimates")
    for i, ax in enumerate(axes):
        each(lambda c, l, col, ls: ax.plot(c["t"], joints(c, "theta_hat")[i], color=col, ls=ls, label=l))
        if theta:
            # The controllers' model's parameters: the analytic arm's are the true ones of the paper's URDF,
            # not of another two-joint arm's.
            ax.axhline(theta[i], color="k", ls=":", label=f"{a.theta_source} {theta[i]:g}")
        ax.set(ylabel=names[i])
    mark_ends(axes, axes[0])
    for ax in axes:
        ax.legend(fontsize=8)
    axes[0].set_title("Fig. 6 — estimates of the unknown parameters θ (not in the paper)")
    axes[-1].set(xlabel="time (s)")
    save(fig, a.out, "fig6_estimates.png")


if __name__ == "__main__":
    try:
        main()
    except (OSError, ValueError) as e:
        sys.exit(f"plot_figures: {e}")
