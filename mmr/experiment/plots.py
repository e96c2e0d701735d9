"""The experiment's plots (PNG, matplotlib Agg): a top view of ground truth against the fused tracks with
their uncertainty boxes (the paper's Figure 3), position error over time per source, id confidence over time.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mmr.experiment.evaluate import FUSED, Evaluation


def write_plots(ev: Evaluation, out_dir: str | Path, title: str = "") -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    gt = ev.series["gt"]
    fused = ev.series["fused"]
    paths: list[Path] = []

    # 1. top view
    fig, ax = plt.subplots(figsize=(7, 6))
    for i, name in enumerate(gt.names):
        xy = gt.xy[:, i]
        if np.ptp(xy[:, 0]) + np.ptp(xy[:, 1]) > 0.05:
            ax.plot(xy[:, 0], xy[:, 1], "k-", lw=2, alpha=0.6)
        ax.plot(xy[-1, 0], xy[-1, 1], "ks", ms=6)
        ax.annotate(f"{name} ({gt.types[i]})", xy[-1], textcoords="offset points", xytext=(5, 5), fontsize=8)
    uids = sorted({o.uid for o in fused})
    cmap = plt.get_cmap("tab10")
    evaluated = {gt.types[gt.index(n)] for n in ev.series.get("tracked", {}).values()} or {"person", "chair"}
    k = 0
    for uid in uids:
        track = [o for o in fused if o.uid == uid]
        main = track[-1].type in evaluated and len(track) >= 20
        color = cmap(k % 10) if main else "0.6"
        k += main
        ax.plot([o.x for o in track], [o.y for o in track], ".", ms=2 if main else 1, color=color,
                label=f"uid {uid} ({track[-1].type}, {track[-1].id}, {len(track)} outputs)" if main else None)
        if main:  # uncertainty boxes of the tracks that matter, at a few instants
            for o in track[:: max(1, len(track) // 8)]:
                if o.err_x >= 0 and o.err_y >= 0:
                    ax.add_patch(Rectangle((o.x - o.err_x, o.y - o.err_y), 2 * o.err_x, 2 * o.err_y,
                                           fill=False, ec=color, lw=0.8, alpha=0.7))
    ax.plot([], [], ".", color="0.6", label="other fused objects")
    ax.plot(0, 0, "b^", ms=10, label="robot")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{title}: ground truth (black) and fused tracks with uncertainty boxes", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    paths.append(out / "top_view.png")
    fig.savefig(paths[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)

    # 2. position error over time per source
    n = len(ev.series["errors"])
    fig, axes = plt.subplots(n, 1, figsize=(8, 3 * n), squeeze=False)
    for ax, (row, outs) in zip(axes[:, 0], ev.series["errors"].items(), strict=True):
        sources = sorted({o.source for o, _ in outs}, key=lambda s: (s == FUSED, s))
        for s in sources:
            pts = sorted((o.t, d) for o, d in outs if o.source == s)
            if pts:
                t, d = zip(*pts, strict=True)
                ax.plot(t, d, "-" if s == FUSED else ".", ms=3, lw=0.8, label=s)
        ax.set_ylabel(f"{row} error (m)")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, ncol=5)
    axes[-1, 0].set_xlabel("time (s)")
    paths.append(out / "position_error.png")
    fig.savefig(paths[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)

    # 3. id confidence over time (everything attributed to the person)
    fig, ax = plt.subplots(figsize=(8, 3))
    outs = ev.series["errors"].get("person", [])
    for s in sorted({o.source for o, _ in outs}, key=lambda s: (s == FUSED, s)):
        pts = sorted((o.t, o.c_id if o.id != "unknown" else 0.0) for o, _ in outs if o.source == s)
        if pts:
            t, c = zip(*pts, strict=True)
            ax.plot(t, c, "-" if s == FUSED else "o", ms=3, lw=1, label=s)
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("person C_id")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, ncol=5)
    paths.append(out / "id_confidence.png")
    fig.savefig(paths[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)
    return paths
