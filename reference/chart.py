"""Draws the speed-vs-accuracy chart from the sweep's CSV (examples/sweep).

x: cost ratio, the method's frame time ÷ the same scene's frame time with every mirror and
glass drawn as a plain surface (no probes), both measured by the same sweep process (geometric
mean over the scenes); y: mean FLIP against the Mitsuba reference, inside the mirrors (left, top:
every scene with a mirror) and inside the dielectrics (left, bottom: every scene with glass),
arithmetic mean over those scenes. One point per method; the Pareto front (no other method is
both faster and more accurate) is joined and marked. Per-scene panels (right) show the FLIP
inside all mirrors and glass, with the Mitsuba noise floor (seed 0 vs seed 1) as a title note
when the CSV has it.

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


def value(row, key):
    v = row.get(key, "")
    return float(v) if v not in ("", None) and not math.isnan(float(v)) else None


def summary_panel(ax, rows, methods, colours, key, what):
    """One point per method: geometric-mean ratio, mean FLIP of `key` over the scenes that have it."""
    by_method = defaultdict(list)
    for r in rows:
        y = value(r, key)
        if y is not None:
            by_method[r["method"]].append((float(r["cost_ratio"]), y))
    shown = [m for m in methods if by_method[m]]
    summary = []
    for m in shown:
        pts = by_method[m]
        summary.append((math.exp(sum(math.log(p[0]) for p in pts) / len(pts)), sum(p[1] for p in pts) / len(pts)))
    front = pareto(summary)
    for i, (m, (x, y)) in enumerate(zip(shown, summary)):
        on_front = i in front
        label = f"{m}  ({x:.2f}×, {y:.3f})" + ("  ◆" if on_front else "")
        ax.scatter([x], [y], s=110 if on_front else 45, color=colours[methods.index(m)],
                   edgecolor="black" if on_front else "none", marker="D" if on_front else "o", zorder=3, label=label)
    ax.plot([summary[i][0] for i in front], [summary[i][1] for i in front], "k--", lw=1, zorder=2)
    ax.set_xscale("log")
    ticks(ax)
    n = len({r["scene"] for r in rows if value(r, key) is not None})
    ax.set_ylabel(f"mean FLIP inside the {what} ({n} scenes)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=6, loc="upper right", title="method (ratio, FLIP); ◆ Pareto front", title_fontsize=6)


def main(src, out):
    rows = list(csv.DictReader(open(src)))
    floor = {r["scene"]: float(r["flip_objects"]) for r in rows if r["technique"] == "Mitsuba" and r["flip_objects"]}
    rows = [r for r in rows if r["technique"] != "Mitsuba" and r["flip_objects"]]
    scenes = list(dict.fromkeys(r["scene"] for r in rows))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    adapter = rows[0]["adapter"] if rows else "?"
    date = rows[0]["date"] if rows else "?"
    colours = [plt.cm.tab20(i) if i < 20 else plt.cm.Dark2(i - 20) for i in range(len(methods))]

    # Per-scene panels three to a row beside the two summaries (at least three rows).
    panel_rows = max(3, -(-len(scenes) // 3))
    fig = plt.figure(figsize=(18, 4 * panel_rows))
    grid = fig.add_gridspec(2 * panel_rows, 5)
    top = fig.add_subplot(grid[:panel_rows, :2])
    summary_panel(top, rows, methods, colours, "flip_mirrors", "mirrors")
    top.set_title(f"bevy_prism speed vs accuracy, {len(scenes)} canonical scenes\n{adapter}, {date}", fontsize=10)
    bottom = fig.add_subplot(grid[panel_rows:, :2])
    summary_panel(bottom, rows, methods, colours, "flip_dielectrics", "dielectrics")
    bottom.set_xlabel("frame time ÷ frame time of the scene without mirrors and glass (same sweep; geometric mean over scenes)")

    for k, scene in enumerate(scenes):
        sub = fig.add_subplot(grid[2 * (k // 3):2 * (k // 3) + 2, 2 + k % 3])
        pts = [(float(r["cost_ratio"]), float(r["flip_objects"]), r["method"]) for r in rows if r["scene"] == scene]
        for x, y, m in pts:
            sub.scatter([x], [y], s=18, color=colours[methods.index(m)])
        f = pareto([(x, y) for x, y, _ in pts])
        sub.plot([pts[i][0] for i in f], [pts[i][1] for i in f], "k--", lw=0.8)
        sub.set_xscale("log")
        ticks(sub)
        title = scene + (f" (noise floor {floor[scene]:.3f})" if scene in floor else "")
        sub.set_title(title, fontsize=9)
        sub.tick_params(labelsize=7)
        sub.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    print(out)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
