"""Paper Fig. 9 from Python: run-up and run-down frequency–amplitude curves of the 500 kg rotor
for radial clearances 2δ0 = 10, 20, 40, 80 µm, one panel per contact law, drawn with matplotlib
from the DataFrame that ``sweep_gpu.run`` returns (the spec is ``sweeps/fig9_clearance.toml``).

    python python/examples/fig9_clearance.py                      # the spec's 116 speeds
    python python/examples/fig9_clearance.py --speed-steps 24 --out fig9.png --backend cpu

Run it from the repository root (or pass ``--spec``). Needs matplotlib.
"""

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import sweep_gpu  # noqa: E402

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default="sweeps/fig9_clearance.toml", help="the Fig. 9 spec")
    ap.add_argument("--speed-steps", type=int, help="fewer speeds than the spec's (a quicker, coarser figure)")
    ap.add_argument("--backend", default="auto", choices=["auto", "gpu", "cpu"])
    ap.add_argument("--out", default="fig9_clearance.png", help="the figure file")
    args = ap.parse_args()

    spec = tomllib.loads(Path(args.spec).read_text())
    if args.speed_steps:
        spec["axes"]["speed_rad_s"]["steps"] = args.speed_steps
    res = sweep_gpu.run(spec, backend=args.backend)
    pts = res.points
    pts = pts[pts["status"] == "ok"]

    laws = list(pts["law"].cat.categories.intersection(["hertz", "cubic"]))
    clearances = sorted(pts["clearance_um"].unique())
    colours = plt.get_cmap("viridis")([i / max(1, len(clearances) - 1) for i in range(len(clearances))])
    fig, axes = plt.subplots(1, len(laws), figsize=(6 * len(laws), 4.5), sharey=True, squeeze=False)
    for ax, law in zip(axes[0], laws):
        for clearance, colour in zip(clearances, colours):
            for direction, style in (("up", "-"), ("down", "--")):
                curve = pts[(pts["law"] == law) & (pts["clearance_um"] == clearance) & (pts["direction"] == direction)]
                curve = curve.sort_values("speed_rad_s")
                label = f"2δ0 = {clearance:g} µm" if direction == "up" else None
                ax.plot(curve["speed_rad_s"], curve["y_half_p2p_um"], style, color=colour, label=label, lw=1.4)
        ax.set_title(f"{law} law: run-up (solid), run-down (dashed)")
        ax.set_xlabel("shaft speed ω (rad/s)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("y half peak-to-peak (µm)")
    axes[0][0].legend()
    fig.suptitle("Paper Fig. 9: frequency–amplitude curves for four radial clearances (m = 500 kg, e = 20 µm)")
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out} from {len(pts)} points ({res.summary.splitlines()[0]})")


if __name__ == "__main__":
    main()
