"""The arena drawn with a value at each anchor, for the scripts that measure by anchor
(`anchor-heatmap.py`, `anchors-anywhere.py`): an optional heat map over a grid of anchors,
labelled discs at the anchors given, the walls, and a colour bar. Needs matplotlib.
"""
import os
import sys


def anchor_map(png, title, label, width, height, marks, grid=None, margin=0.15):
    """Writes `png`. `marks`: (x, y, value) drawn as labelled discs; `grid`: (xs, ys, rows of
    values, one row per y) drawn beneath them as a heat map. Values in [0, 1]."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        sys.exit(f"{os.path.basename(sys.argv[0])}: no matplotlib here; the figures are written, the map is not")
    fig, ax = plt.subplots(figsize=(7.5, 5.4))
    shown = None
    if grid is not None:
        xs, ys, rows = grid
        dx, dy = (xs[1] - xs[0]) / 2, (ys[1] - ys[0]) / 2
        shown = ax.imshow(rows, origin="lower", extent=(xs[0] - dx, xs[-1] + dx, ys[0] - dy, ys[-1] + dy), vmin=0, vmax=1,
                          cmap="viridis")
        marked = {(round(m[0], 6), round(m[1], 6)) for m in marks}
        for y, row in zip(ys, rows):
            for x, v in zip(xs, row):
                if (round(x, 6), round(y, 6)) in marked:
                    continue
                ax.text(x, y, f"{v:.2f}", ha="center", va="center", fontsize=7, zorder=4, color="white" if v < 0.6 else "black")
    if marks:
        sc = ax.scatter([m[0] for m in marks], [m[1] for m in marks], c=[m[2] for m in marks], vmin=0, vmax=1, cmap="viridis",
                        s=300 if grid is None else 260, edgecolors="black", zorder=3, clip_on=False)
        shown = shown or sc
        for x, y, v in marks:
            ax.text(x, y, f"{v:.2f}", ha="center", va="center", fontsize=7, zorder=5, color="white" if v < 0.6 else "black")
    ax.add_patch(plt.Rectangle((0, 0), width, height, fill=False, lw=2, color="black"))
    ax.set_xlim(-margin, width + margin)
    ax.set_ylim(-margin, height + margin)
    ax.set_aspect("equal")
    ax.set_xlabel("anchor x (m)")
    ax.set_ylabel("anchor y (m)")
    ax.set_title(title, fontsize=9)
    fig.colorbar(shown, ax=ax, label=label)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    print(f"wrote {png}", file=sys.stderr)
