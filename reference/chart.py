"""Draws the speed-vs-accuracy chart from the sweep's CSV (examples/sweep).

x: frame-time ratio, probes updating / probes paused, measured in the same run (geometric mean
over the scenes in the summary panel); y: mean FLIP against the Mitsuba reference inside the
mirror/glass mask (arithmetic mean over the scenes). One point per method; the Pareto front
(no other method is both faster and more accurate) is joined and marked. Per-scene panels show
the Mitsuba noise floor (seed 0 vs seed 1) as a dashed line when the CSV has it.

    python reference/chart.py bench/results/accuracy.csv bench/results/accuracy.png
"""

import csv
import math
import sys
from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.ticker import FormatStrFormatter, NullFormatter


def pareto(points):
    """Indices of the points no other point beats on both x and y (both minimised)."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    front, best = [], math.inf
    for i in order:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


def ticks(ax):
    lo, hi = ax.get_xlim()
    candidates = [0.5, 0.7, 1, 1.5, 2, 3, 4, 5, 7, 10, 15, 20, 30]
    ax.set_xticks([t for t in candidates if lo <= t <= hi])
    ax.xaxis.set_major_formatter(FormatStrFormatter("%g"))
    ax.xaxis.set_minor_formatter(NullFormatter())


def main(src, out):
    rows = list(csv.DictReader(open(src)))
    floor = {r["scene"]: float(r["flip_objects"]) for r in rows if r["technique"] == "Mitsuba" and r["flip_objects"]}
    rows = [r for r in rows if r["technique"] != "Mitsuba" and r["flip_objects"]]
    scenes = list(dict.fromkeys(r["scene"] for r in rows))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    adapter = rows[0]["adapter"] if rows else "?"
    date = rows[0]["date"] if rows else "?"

    by_method = defaultdict(list)
    for r in rows:
        by_method[r["method"]].append((float(r["frame_time_ratio"]), float(r["flip_objects"])))
    summary = []
    for m in methods:
        pts = by_method[m]
        x = math.exp(sum(math.log(p[0]) for p in pts) / len(pts))
        y = sum(p[1] for p in pts) / len(pts)
        summary.append((x, y))

    colours = plt.cm.tab20(range(len(methods)))
    fig = plt.figure(figsize=(16, 10))
    grid = fig.add_gridspec(3, 4)
    ax = fig.add_subplot(grid[:, :2])
    front = pareto(summary)
    for i, (m, (x, y)) in enumerate(zip(methods, summary)):
        on_front = i in front
        label = f"{m}  ({x:.2f}×, {y:.3f})" + ("  ◆ Pareto" if on_front else "")
        ax.scatter([x], [y], s=110 if on_front else 50, color=colours[i], edgecolor="black" if on_front else "none",
                   marker="D" if on_front else "o", zorder=3, label=label)
    ax.plot([summary[i][0] for i in front], [summary[i][1] for i in front], "k--", lw=1, zorder=2)
    ax.set_xscale("log")
    ticks(ax)
    ax.set_xlabel("frame time ÷ frame time with probes paused (same run; geometric mean over scenes)")
    ax.set_ylabel("mean FLIP vs Mitsuba 3 inside the mirror/glass mask (mean over scenes)")
    nf = f"; reference noise floor {sum(floor.get(s, 0) for s in scenes) / len(scenes):.3f}" if floor else ""
    ax.set_title(f"bevy_prism speed vs accuracy, {len(scenes)} canonical scenes{nf}\n{adapter}, {date}", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper right", title="method (ratio, FLIP); dashed: Pareto front", title_fontsize=7)

    for k, scene in enumerate(scenes[:6]):
        sub = fig.add_subplot(grid[k // 2, 2 + k % 2])
        pts = [(float(r["frame_time_ratio"]), float(r["flip_objects"]), r["method"]) for r in rows if r["scene"] == scene]
        for x, y, m in pts:
            sub.scatter([x], [y], s=20, color=colours[methods.index(m)])
        f = pareto([(x, y) for x, y, _ in pts])
        sub.plot([pts[i][0] for i in f], [pts[i][1] for i in f], "k--", lw=0.8)
        sub.set_xscale("log")
        ticks(sub)
        title = scene + (f" (noise floor {floor[scene]:.3f})" if scene in floor else "")
        sub.set_title(title, fontsize=9)
        sub.tick_params(labelsize=7)
        sub.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    print(out)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
