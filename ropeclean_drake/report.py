"""Tables and figures for ``ropeclean compare`` / ``simulate`` (computation lives elsewhere)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from .analysis import rootlocus, sysid
from .analysis.taguchi import FACTORS
from .control.builder import MODES
from .model import loops
from .model.dob import DobConfig
from .model.units import MM_PER_M


def comparison_rows(results, scenarios, robust=None):
    """One row per (scenario, mode): ours and the thesis's max-min and STD; with ``robust``
    ({(scenario, mode): Result} of another design) also that design's, as ``robust_*``."""
    rows = []
    robust = robust or {}
    for (name, mode), r in sorted(results.items(), key=lambda kv: (kv[0][0], MODES.index(kv[0][1]))):
        thesis = scenarios[name].thesis.get(mode, {})
        rows.append({"scenario": name, "source": scenarios[name].source, "mode": mode, "plant": r.plant,
                     "max_min": r.metrics["max_min"], "std": r.metrics["std"],
                     "thesis_max_min": thesis.get("max_min", float("nan")),
                     "thesis_std": thesis.get("std", float("nan")),
                     "settling_time": r.metrics["settling_time"],
                     "steady_state_error": r.metrics["steady_state_error"],
                     "dob_error_p95_m": r.metrics.get("smc_dob_error_p95", r.metrics.get("dob_error_p95", float("nan"))),
                     "smc_inside_layer": r.metrics.get("smc_inside_layer", float("nan")),
                     "smc_premise_held": r.metrics.get("smc_premise_held", float("nan")),
                     "wall_time": r.wall_time})
        if robust:
            other = robust.get((name, mode))
            rows[-1]["robust_max_min"] = other.metrics["max_min"] if other else float("nan")
            rows[-1]["robust_std"] = other.metrics["std"] if other else float("nan")
    return rows


def reduction(base, value):
    return 100.0 * (1.0 - value / base) if base and np.isfinite(base) and np.isfinite(value) else float("nan")


def format_table(rows) -> str:
    with_robust = bool(rows) and "robust_std" in rows[0]
    lines = [f"{'scenario':28s} {'mode':13s} {'max-min ours':>12s} {'thesis':>8s} {'STD ours':>9s} {'thesis':>8s}"
             f" {'STD cut ours':>12s} {'thesis':>7s}" + (f" {'STD robust':>10s} {'max-min':>8s}" if with_robust else "")]
    base = {}
    for row in rows:
        if row["mode"] == "ftic":
            base[row["scenario"]] = row
        b = base.get(row["scenario"])
        ours_cut = reduction(b["std"], row["std"]) if b and row["mode"] != "ftic" else float("nan")
        thesis_cut = reduction(b["thesis_std"], row["thesis_std"]) if b and row["mode"] != "ftic" else float("nan")
        cut = "" if row["mode"] == "ftic" else f"{ours_cut:11.0f}% {thesis_cut:6.0f}%"
        extra = ""
        if with_robust and row["mode"] != "ftic":
            extra = " " * max(0, 21 - len(cut)) + f" {row['robust_std']:10.2f} {row['robust_max_min']:8.2f}"
        lines.append(f"{row['scenario']:28s} {row['mode']:13s} {row['max_min']:12.2f} {row['thesis_max_min']:8.2f} "
                     f"{row['std']:9.2f} {row['thesis_std']:8.2f} {cut}{extra}")
    return "\n".join(lines).replace("nan", "  -")


def write_csv(rows, path: Path):
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _robust_limits(values, reference, pad=0.15):
    """y-limits that show the tracking, not a brief spike: the 0.5-99.5 % range of the data, the
    reference inside, padded."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    lo, hi = (np.percentile(v, [0.5, 99.5]) if v.size else (reference - 1, reference + 1))
    lo, hi = min(lo, reference), max(hi, reference)
    span = max(hi - lo, 1.0)
    return lo - pad * span, hi + pad * span


def plot_scenario(results_by_mode: dict, scenario, path: Path) -> dict:
    """Force vs time of each mode, both sides (like Figs. 5.7-5.12), under the wall's motion.

    Panels: the wall (offset in mm, angle in deg), the left and right forces with the reference,
    each mode's STD and max-min beside the thesis's in the legend (outside the data), contact losses
    shaded, and for steps a zoom on the first 2 s after the step. y-limits follow the tracking
    (0.5-99.5 % of the samples); a spike beyond them is marked with its peak. Returns what it drew
    (panel titles, legend texts), for tests."""
    plt = _pyplot()
    steps = [c.start for c in scenario.wall if c.kind == "step"]
    rows = 4 if steps else 3
    fig, axes = plt.subplots(rows, 1, figsize=(10, 2.2 * rows + 0.6),
                             gridspec_kw={"height_ratios": [0.7] + [1] * (rows - 1)})
    first = next(iter(results_by_mode.values()))
    t = first.t
    wall = scenario.disturbance.evaluate(t)
    axes[0].plot(t, 1000 * wall[:, 0], "k", lw=0.9, label="offset toward the unit (mm)")
    if np.any(wall[:, 1]):
        axes[0].plot(t, np.degrees(wall[:, 1]), "tab:purple", lw=0.9, label="angle (deg)")
    axes[0].set_ylabel("wall (mm, deg)" if np.any(wall[:, 1]) else "wall (mm)")
    if np.any(wall[:, 1]):
        axes[0].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    axes[0].set_title("wall disturbance", fontsize=8, loc="left")
    legends = []
    for mode, r in results_by_mode.items():
        thesis = scenario.thesis.get(mode, {})
        for side, ax in enumerate(axes[1:3]):
            key = "left" if side == 0 else "right"
            label = (f"{mode}: STD {r.metrics['std_' + key]:.2f} N, max-min {r.metrics['max_min_' + key]:.1f} N"
                     + (f"  | thesis {thesis['std']:.2f} / {thesis['max_min']:.1f} N" if thesis else ""))
            line, = ax.plot(r.t, r.force[:, side], lw=0.9, label=label)
            lost = r.force[:, side] <= 0.5
            if lost.any():
                ax.fill_between(r.t, 0, 1, where=lost, transform=ax.get_xaxis_transform(), color=line.get_color(),
                                alpha=0.15, label=f"{mode}: contact lost {lost.mean() * (r.t[-1] - r.t[0]):.2f} s")
    forces = np.concatenate([r.force.ravel() for r in results_by_mode.values()])
    lo, hi = _robust_limits(forces, scenario.force_reference)
    for side, ax in enumerate(axes[1:3]):
        ax.axhline(scenario.force_reference, color="k", lw=0.6, ls="--")
        ax.set_ylabel(f"force {'left' if side == 0 else 'right'} (N)")
        ax.set_title(f"contact force, {'left (load cell 1)' if side == 0 else 'right (load cell 2)'}",
                     fontsize=8, loc="left")
        ax.set_ylim(lo, hi)
        peak = max(float(np.nanmax(r.force[:, side])) for r in results_by_mode.values())
        if peak > hi:
            ax.annotate(f"peak {peak:.0f} N (off scale)", xy=(0.01, 0.93), xycoords="axes fraction", fontsize=7,
                        color="tab:red")
        leg = ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
        legends += [text.get_text() for text in leg.get_texts()]
    if steps:
        zoom = axes[3]
        t0 = steps[0]
        for mode, r in results_by_mode.items():
            keep = (r.t >= t0 - 0.2) & (r.t <= t0 + 2.0)
            zoom.plot(r.t[keep], r.force[keep, 0], lw=0.9, label=mode)
        zoom.axhline(scenario.force_reference, color="k", lw=0.6, ls="--")
        zoom.set_title(f"zoom: left force from {t0 - 0.2:g} to {t0 + 2:g} s (the step and its recovery)", fontsize=8,
                       loc="left")
        zoom.set_ylabel("force (N)")
        zoom.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(figure_title(scenario, first.plant), fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    titles = [ax.get_title(loc="left") for ax in axes]
    plt.close(fig)
    return {"titles": titles, "legends": legends, "ylim": (lo, hi)}


def plot_comparison(rows, path: Path) -> dict:
    """STD per scenario and mode, ours beside the thesis's (like Fig. 5.20); legend below the axes."""
    plt = _pyplot()
    names = sorted({r["scenario"] for r in rows})
    fig, ax = plt.subplots(figsize=(max(8, 0.9 * len(names)), 5.2))
    width = 0.13
    x = np.arange(len(names))
    colors = {"ftic": "tab:red", "ftic+dob": "tab:blue", "ftic+dob+smc": "tab:green"}
    for k, mode in enumerate(MODES):
        ours = [next((r["std"] for r in rows if r["scenario"] == n and r["mode"] == mode), np.nan) for n in names]
        theirs = [next((r["thesis_std"] for r in rows if r["scenario"] == n and r["mode"] == mode), np.nan) for n in names]
        ax.bar(x + (2 * k - 2.5) * width, ours, width, color=colors[mode], label=f"{mode} ours")
        ax.bar(x + (2 * k - 1.5) * width, theirs, width, color=colors[mode], alpha=0.35, hatch="//", label=f"{mode} thesis")
    ax.set_xticks(x)
    ax.set_xticklabels(names, rotation=35, ha="right", fontsize=7)
    ax.set_ylabel("force STD (N)")
    ax.set_yscale("log")
    ax.set_title("Force STD per scenario: ours (solid) beside the thesis's (hatched), Ch. 5", fontsize=10)
    legend = fig.legend(*ax.get_legend_handles_labels(), fontsize=7, ncol=6, loc="lower center",
                        bbox_to_anchor=(0.5, 0.0))
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(path, dpi=110)
    inside = legend.get_window_extent().overlaps(ax.get_window_extent())
    plt.close(fig)
    return {"title": ax.get_title(), "legend_overlaps_axes": bool(inside)}


def figure_title(scenario, plant: str) -> str:
    """A scenario figure's title: its title, its thesis source in brackets when it has one, the station."""
    parts = [scenario.title or scenario.name] + ([f"[{scenario.source}]"] if scenario.source else [])
    return "  ".join(parts + [f"({plant} station)"])


def root_locus_title(name: str, threshold: float) -> str:
    """A root-locus panel's title from ``rootlocus.stability_threshold`` (NaN: unstable already)."""
    if np.isnan(threshold):
        return f"{name} (unstable at these gains)"
    return f"{name} (unstable above {threshold:.4g})" if np.isfinite(threshold) else f"{name} (stable for all)"


def plot_root_loci(gains, ke: float, path: Path, loop: str = "plant"):
    """Root locus of the FTIC loop over ki, kd, kp and eta (like Fig. 4.4)."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(9, 7))
    for ax, name in zip(axes.ravel(), rootlocus.GAIN_NAMES):
        base = getattr(gains, name)
        values = np.logspace(np.log10(max(base, 1e-3)) - 2, np.log10(max(base, 1e-3)) + 2.5, 150)
        poles = rootlocus.locus(gains, name, values, ke, loop)
        for k in range(poles.shape[1]):
            sc = ax.scatter(poles[:, k].real, poles[:, k].imag, c=np.log10(values), s=4, cmap="viridis")
        now = rootlocus.poles(gains, ke, loop)
        ax.plot(now.real, now.imag, "rx", ms=8, label=f"{name} = {base:g}")
        thr = rootlocus.stability_threshold(gains, name, ke, loop)
        ax.axvline(0, color="k", lw=0.6)
        ax.set_title(root_locus_title(name, thr), fontsize=9)
        ax.set_xlim(-60, 10)
        ax.set_ylim(-40, 40)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        fig.colorbar(sc, ax=ax, label=f"log10 {name}")
    fig.suptitle(f"FTIC root loci, loop with {'Pn' if loop == 'plant' else 'ideal position control'}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_bode(gains, cutoffs, path: Path):
    """Bode of L = Pn C' and of the closed loops F/F_ref with and without the DOB."""
    plt = _pyplot()
    w = np.logspace(-2, 3, 600)
    fig, (am, ap) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    curves = [("L = Pn C'", loops.open_loop(gains)), ("F/F_ref, FTIC", loops.closed_loop_from_reference(gains))]
    curves += [(f"F/F_ref, DOB {fc:g} Hz", loops.closed_loop_from_reference(gains, DobConfig(cutoff_hz=fc)))
               for fc in cutoffs[:2]]
    for label, tf in curves:
        h = tf(1j * w)
        am.semilogx(w, 20 * np.log10(np.abs(h)), label=label)
        ap.semilogx(w, np.degrees(np.unwrap(np.angle(h))))
    am.set_ylabel("magnitude (dB)")
    ap.set_ylabel("phase (deg)")
    ap.set_xlabel("frequency (rad/s)")
    am.legend(fontsize=7)
    for ax in (am, ap):
        ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_robust(gains, cutoffs, path: Path, kind: str = "butterworth"):
    """|W2 Q| and |W2 T'| against frequency per cut-off, with the small-gain bound 1 (Fig. 4.18, 4.21)."""
    plt = _pyplot()
    w = np.logspace(-4, 3, 800)
    W2 = loops.uncertainty_weight()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for fc in cutoffs:
        axes[0].loglog(w, np.abs((W2 * loops.q_filter(fc, kind))(1j * w)), label=f"fc = {fc:g} Hz")
        axes[1].loglog(w, np.abs((W2 * loops.complementary_with_dob(gains, DobConfig(cutoff_hz=fc, kind=kind)))(1j * w)), label=f"fc = {fc:g} Hz")
    for ax, title in zip(axes, ("|W2 Q| (Eq. 4.35)", "|W2 T'| (Eq. 4.46)")):
        ax.axhline(1.0, color="k", lw=0.8, ls="--")
        ax.set_title(f"{title}, {kind}", fontsize=9)
        ax.set_xlabel("frequency (rad/s)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_sysid(fr, fit, path: Path, title: str = ""):
    """Bode of measured points, the fitted model and the thesis's Pn (like Fig. 4.14), N/mm."""
    plt = _pyplot()
    f = np.logspace(np.log10(min(fr.freqs_hz) / 2), np.log10(max(fr.freqs_hz) * 2), 300)
    pn = sysid.thesis_nominal_plant()
    fig, (am, ap) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    am.semilogx(fr.freqs_hz, np.abs(fr.response) / 1000, "ko", label="measured")
    ap.semilogx(fr.freqs_hz, np.degrees(np.angle(fr.response)), "ko")
    for label, model, style in (("fit", fit, "-"), ("thesis Pn (4.23)", pn, "--")):
        h = model.frequency_response(f)
        am.semilogx(f, np.abs(h) / MM_PER_M, style, label=label)
        ap.semilogx(f, np.degrees(np.angle(h)), style)
    am.set_ylabel("|F / h_cmd| (N/mm)")
    ap.set_ylabel("phase (deg)")
    ap.set_xlabel("frequency (Hz)")
    am.legend(fontsize=8)
    am.set_title(title, fontsize=9)
    for ax in (am, ap):
        ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_spectrum(spec, path: Path, title: str = "", f_max: float = 2.0):
    """Amplitude spectrum with the cumulative energy share (like Figs. 5.3-5.4)."""
    plt = _pyplot()
    keep = (spec.freqs_hz > 0) & (spec.freqs_hz <= f_max)
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(spec.freqs_hz[keep], spec.amplitude[keep] * MM_PER_M, lw=0.9)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("amplitude (mm)")
    ax.grid(alpha=0.3)
    cum = np.cumsum(spec.power[1:]) / spec.power[1:].sum()
    ax2 = ax.twinx()
    ax2.plot(spec.freqs_hz[1:][keep[1:]], 100 * cum[keep[1:]], "r-", lw=0.9)
    ax2.set_ylabel("energy below f (%)", color="r")
    ax2.axhline(90, color="r", ls=":", lw=0.7)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_taguchi(result, path: Path):
    """Mean S/N per level of each factor (like Fig. 2.10)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(10, 3.5), sharey=True)
    for ax, f in zip(axes, "ABC"):
        name, unit, values = FACTORS[f]
        means = result["level_means"][f]
        ax.plot([1, 2, 3], [means[k] for k in (1, 2, 3)], "o-", label="from the data")
        if result.get("level_means_printed"):
            printed = result["level_means_printed"][f]
            ax.plot([1, 2, 3], [printed[k] for k in (1, 2, 3)], "s--", alpha=0.7, label="from printed S/N")
        ax.set_xticks([1, 2, 3])
        ax.set_xticklabels([f"{v:g}" for v in values])
        ax.set_xlabel(f"{f}: {name} ({unit})")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("mean S/N (dB)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_montecarlo(rows, scenario, path: Path) -> dict:
    """STD over the draws per mode (box and points), the thesis's nominal value marked; draws the
    supervisor took over and draws with an unstable loop in red. Returns the medians drawn."""
    plt = _pyplot()
    modes = list(dict.fromkeys(r["mode"] for r in rows))
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    medians = {}
    for k, mode in enumerate(modes):
        mine = [r for r in rows if r["mode"] == mode and np.isfinite(r["std"])]
        std = np.array([r["std"] for r in mine])
        if std.size:
            ax.boxplot([std], positions=[k], widths=0.5, whis=(5, 95), showfliers=False)
            jitter = np.random.default_rng(k).uniform(-0.18, 0.18, std.size)
            bad = np.array([r["took_over"] is True or r["stable"] is False for r in mine])
            ax.scatter(k + jitter[~bad], std[~bad], s=6, alpha=0.4, color="tab:blue")
            ax.scatter(k + jitter[bad], std[bad], s=8, alpha=0.8, color="tab:red")
            medians[mode] = float(np.median(std))
        thesis = scenario.thesis.get(mode, {}).get("std")
        if thesis is not None:
            ax.plot([k - 0.3, k + 0.3], [thesis, thesis], color="k", lw=2)
            ax.annotate(f"thesis {thesis:.2f} N", (k + 0.32, thesis), fontsize=7, va="center")
    ax.set_xticks(range(len(modes)), modes)
    ax.set_yscale("log")
    from matplotlib.ticker import FormatStrFormatter
    for axis in (ax.yaxis,):
        axis.set_major_formatter(FormatStrFormatter("%g"))
        axis.set_minor_formatter(FormatStrFormatter("%g"))
    ax.tick_params(axis="y", which="minor", labelsize=7)
    ax.set_ylabel("force STD over the window (N)")
    ax.set_title(f"{scenario.name}: {len(rows) // max(len(modes), 1)} draws per mode\n(box 25-75 %, whiskers "
                 "5-95 %; red: supervisor took over or loop unstable; black bar: the thesis's value)", fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return medians
