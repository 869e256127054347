"""Learning curves from run directories: 20-episode running averages vs env steps, mean and spread (DESIGN §5)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np

from harc_marl.runtime.metrics import read_jsonl

CURVES = (
    ("avg20/success", "success (20-ep avg)"),
    ("avg20/intervention_rate", "intervention rate (20-ep avg)"),
    ("avg20/episode_steps", "episode steps (20-ep avg)"),
)


def read_metrics(run_dir: Path) -> list[dict]:
    """A run's metrics.jsonl (a torn last line dropped, as everywhere: `metrics.read_jsonl`)."""
    return read_jsonl(Path(run_dir) / "metrics.jsonl")


def curve(records: list[dict], key: str, grid: np.ndarray) -> np.ndarray:
    """A per-episode metric resampled on `grid` (env steps), holding the last value (NaN before the first)."""
    steps = np.array([r["step"] for r in records if r["kind"] == "episode"], float)
    values = np.array([r[key] if r.get(key) is not None else np.nan for r in records if r["kind"] == "episode"], float)
    idx = np.searchsorted(steps, grid, side="right") - 1
    out = np.where(idx >= 0, values[np.clip(idx, 0, None)] if len(values) else np.nan, np.nan)
    return out


def eval_points(records: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    ev = [r for r in records if r["kind"] == "eval"]
    return np.array([r["step"] for r in ev], float), np.array([r["success_rate"] for r in ev], float)


def stopped_early(run_dir: Path) -> bool:
    """Whether the run ended by `--stop-at` (its eval.json says so; a run still going has none)."""
    path = Path(run_dir) / "eval.json"
    try:
        return bool(json.loads(path.read_text()).get("stopped_early", False))
    except (OSError, ValueError):
        return False


def eval_means(runs: list[tuple[list[dict], bool]]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Evaluation success per step over runs (records, stopped by `--stop-at`): steps, mean, std and how many
    runs are held there. A run that stopped by the rule counts at every later step with its last evaluation
    (it met the rule, so the group's mean does not become the runs still going); a run still going, or one
    that ended otherwise, counts only where it evaluated."""
    evs = [(e, stopped) for e, stopped in ((eval_points(r), s) for r, s in runs) if len(e[0])]
    if not evs:
        return (np.zeros(0),) * 4
    steps = np.array(sorted(set(np.concatenate([e[0] for e, _ in evs]).tolist())))
    ys = np.full((len(evs), len(steps)), np.nan)
    held = np.zeros(len(steps), int)
    for i, ((at, rate), stopped) in enumerate(evs):
        ys[i, np.searchsorted(steps, at)] = rate
        if stopped:
            later = steps > at[-1]
            ys[i, later] = rate[-1]
            held += later
    return steps, np.nanmean(ys, 0), np.nanstd(ys, 0), held


def plot_runs(groups: dict[str, list[Path]], out: Path, title: str = "", points: int = 200) -> Path:
    """One figure: training curves (mean +- std over seeds) per group, plus evaluation success."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # nan-means on grid points before any episode
        return _plot(plt, groups, out, title, points)


def _plot(plt, groups: dict[str, list[Path]], out: Path, title: str, points: int) -> Path:
    from matplotlib.ticker import MaxNLocator

    fig, axes = plt.subplots(1, len(CURVES) + 1, figsize=(4.2 * (len(CURVES) + 1), 3.4))
    for ax, (_, name) in zip(axes, CURVES, strict=False):
        ax.set_title(name)
        ax.set_xlabel("env steps")
    axes[-1].set_title("eval success (20 ep, no interventions)")
    axes[-1].set_xlabel("env steps")
    axes[-1].set_ylim(-0.05, 1.05)
    any_held = False
    for gi, (label, runs) in enumerate(groups.items()):
        color = f"C{gi}"
        logged = [(read_metrics(run), stopped_early(run)) for run in runs]
        logged = [(r, stopped) for r, stopped in logged if r]  # a run that logged nothing yet adds nothing
        recs = [r for r, _ in logged]
        episodes = [r for r in recs if any(x["kind"] == "episode" for x in r)]
        if episodes:
            grid = np.linspace(0, max(r[-1]["step"] for r in episodes), points)
            for ax, (key, _) in zip(axes, CURVES, strict=False):
                ys = np.stack([curve(r, key, grid) for r in episodes])
                mean, std = np.nanmean(ys, 0), np.nanstd(ys, 0)
                ax.plot(grid, mean, color=color, label=f"{label} (n={len(episodes)})")
                ax.fill_between(grid, mean - std, mean + std, color=color, alpha=0.2)
        steps, mean, std, held = eval_means(logged)
        if len(steps):
            axes[-1].errorbar(steps, mean, yerr=std, color=color, marker="o", capsize=3, label=label)
            if held.any():  # hollow: the mean holds runs stopped by --stop-at at their last evaluation
                axes[-1].plot(steps[held > 0], mean[held > 0], "o", color="white", markeredgecolor=color, zorder=3)
                any_held = True
    for ax in axes:
        ax.xaxis.set_major_locator(MaxNLocator(5))  # step labels of 5 digits would overlap
        if not ax.has_data():  # say so, not an empty frame
            what = "no evaluation yet" if ax is axes[-1] else "no episode yet"
            ax.text(0.5, 0.5, what, ha="center", va="center", transform=ax.transAxes, color="0.4")
    if axes[0].has_data():
        axes[0].legend(fontsize=8)
    if any_held:
        axes[-1].text(
            0.98,
            0.02,
            "hollow: runs stopped by --stop-at\nheld at their last evaluation",
            ha="right",
            va="bottom",
            transform=axes[-1].transAxes,
            fontsize=7,
            color="0.3",
        )
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
