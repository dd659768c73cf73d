"""Deposit per metre along the mark: an ABS stop against a locked-wheel stop from the same
speed (docs/model.md §4.11). Writes docs/figures/abs_vs_locked.png.

    python scripts/abs_vs_locked.py [--v0 25] [--out docs/figures/abs_vs_locked.png]
"""

from __future__ import annotations

import argparse

import jax
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

jax.config.update("jax_enable_x64", True)
import twqd_jax as tj  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--v0", type=float, default=25.0, help="initial speed [m/s]")
    ap.add_argument("--torque", type=float, default=3000.0, help="demand per wheel [N m]")
    ap.add_argument("--out", default="docs/figures/abs_vs_locked.png")
    a = ap.parse_args()
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for ax, road in zip(axes, ("dry_asphalt", "wet_asphalt")):
        p = tj.default_params(road)
        for anti_lock, color in ((False, "k"), (True, "tab:red")):
            m = tj.Maneuver(a.v0, 0.0, a.torque, a.torque, anti_lock=anti_lock)
            tr = tj.simulate(p, m)
            s, dep = np.asarray(tr.path_length[:, 0]), np.asarray(tr.deposit[:, 0]) * 1e6
            moving = np.asarray(tr.moving) > 1e-6
            label = (f"{'ABS' if anti_lock else 'locked'}: stop {float(tr.stopping_distance):.1f} m, "
                     f"rubber {float(tr.wear[-1, 0]) * 1e6:.2f} mg")  # fmt: skip
            ax.plot(s[moving], dep[moving], color=color, label=label)
            print(road, "ABS" if anti_lock else "locked", f"{float(tr.stopping_distance):.2f} m")
        ax.set_title(f"{road}, {a.v0:g} m/s, {a.torque:g} N m per wheel demanded (front left)")
        ax.set_ylabel("deposit [mg/m]")
        ax.set_ylim(bottom=0.0)
        ax.legend(loc="lower right")
    axes[-1].set_xlabel("distance along the wheel's path [m]")
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    print("wrote", a.out)


if __name__ == "__main__":
    main()
