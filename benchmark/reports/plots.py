"""Plots of an episode: the style the user wanted against the style painted, and any belief."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from acord_bench.outputs import plot_text


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # files only, never a window
    import matplotlib.pyplot as plt

    return plt


def plot_episode(result: Any, path: str | Path) -> Path:
    """Press and pitch over time (intended vs achieved), and the controller's goal belief
    (stacked, one colour per preset) when the trace has one."""
    from acord_bench.scenarios.styles import load_styles

    plt = _pyplot()
    trace = result.trace
    styles = load_styles()
    t = trace["t"]
    has_belief = "belief" in trace and trace["belief"].size
    rows = 3 if has_belief else 2
    fig, axes = plt.subplots(rows, 1, figsize=(8, 2.2 * rows + 0.6), sharex=True)
    panels = [
        ("press", "intended_press", 1000.0, "press (mm)"),
        ("pitch", "intended_pitch", 180.0 / np.pi, "pitch (deg)"),
    ]
    for ax, (got, want, scale, label) in zip(axes, panels):
        ax.plot(t, trace[want] * scale, color="tab:red", lw=1.5, label="user's intent")
        ax.plot(t, trace[got] * scale, color="tab:blue", lw=1.2, label="painted")
        for preset in styles.presets:
            value = preset.press if got == "press" else preset.pitch
            ax.axhline(value * scale, color="0.85", lw=0.6, zorder=0)
        ax.set_ylabel(label)
        ax.legend(loc="upper right", fontsize=7, ncols=2)
    if has_belief:
        ax = axes[2]
        tab10 = plt.get_cmap("tab10")
        colors = [tab10(j) for j in range(tab10.N)]  # its ten colours, as RGBA
        for j, name in enumerate(styles.names()):
            ax.plot(t, trace["belief"][:, j], color=colors[j], lw=1.3, label=name)
        # The preset nearest to what the user wants, as a coloured strip above the curves.
        intent = styles.normalise(np.stack([trace["intended_press"], trace["intended_pitch"]], 1))
        presets = styles.normalise(styles.preset_array())
        nearest = np.argmin(np.linalg.norm(intent[:, None, :] - presets[None], axis=2), axis=1)
        ax.scatter(
            t, np.full_like(t, 1.06), c=[colors[j] for j in nearest], marker="s", s=6, linewidths=0
        )
        ax.text(t[0], 1.1, "intent's nearest preset", fontsize=7, va="bottom")
        ax.set_ylim(0, 1.2)
        ax.set_ylabel("goal belief")
        ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=7)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(
        plot_text(
            f"{result.controller} on {result.scenario}, user {result.user}, seed {result.seed}"
        ),
        fontsize=10,
    )
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
