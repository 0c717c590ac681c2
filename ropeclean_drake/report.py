"""Tables and figures for ``ropeclean compare`` / ``simulate`` (computation lives elsewhere)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

MODES = ("ftic", "ftic+dob", "ftic+dob+smc")


def comparison_rows(results, scenarios):
    """One row per (scenario, mode): ours and the thesis's max-min and STD."""
    rows = []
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
    return rows


def reduction(base, value):
    return 100.0 * (1.0 - value / base) if base and np.isfinite(base) and np.isfinite(value) else float("nan")


def format_table(rows) -> str:
    lines = [f"{'scenario':28s} {'mode':13s} {'max-min ours':>12s} {'thesis':>8s} {'STD ours':>9s} {'thesis':>8s}"
             f" {'STD cut ours':>12s} {'thesis':>7s}"]
    base = {}
    for row in rows:
        if row["mode"] == "ftic":
            base[row["scenario"]] = row
        b = base.get(row["scenario"])
        ours_cut = reduction(b["std"], row["std"]) if b and row["mode"] != "ftic" else float("nan")
        thesis_cut = reduction(b["thesis_std"], row["thesis_std"]) if b and row["mode"] != "ftic" else float("nan")
        cut = "" if row["mode"] == "ftic" else f"{ours_cut:11.0f}% {thesis_cut:6.0f}%"
        lines.append(f"{row['scenario']:28s} {row['mode']:13s} {row['max_min']:12.2f} {row['thesis_max_min']:8.2f} "
                     f"{row['std']:9.2f} {row['thesis_std']:8.2f} {cut}")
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


def plot_scenario(results_by_mode: dict, scenario, path: Path):
    """Force vs time of each mode, both sides (like Figs. 5.7-5.12)."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for mode, r in results_by_mode.items():
        for side, ax in enumerate(axes):
            ax.plot(r.t, r.force[:, side], lw=0.9, label=f"{mode} (STD {r.metrics['std_' + ('left' if side == 0 else 'right')]:.2f} N)")
    for side, ax in enumerate(axes):
        ax.axhline(scenario.force_reference, color="k", lw=0.6, ls="--")
        ax.set_ylabel(f"force {'left' if side == 0 else 'right'} (N)")
        ax.legend(fontsize=7, loc="upper right")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"{scenario.title}  [{scenario.source}]  ({next(iter(results_by_mode.values())).plant})", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_comparison(rows, path: Path):
    """STD per scenario and mode, ours beside the thesis's (like Fig. 5.20)."""
    plt = _pyplot()
    names = sorted({r["scenario"] for r in rows})
    fig, ax = plt.subplots(figsize=(max(8, 0.9 * len(names)), 4.5))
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
    ax.legend(fontsize=7, ncol=3)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_root_loci(gains, ke: float, path: Path, loop: str = "plant"):
    """Root locus of the FTIC loop over ki, kd, kp and eta (like Fig. 4.4)."""
    from .analysis import rootlocus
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
        ax.set_title(f"{name} (unstable above {thr:.4g})" if np.isfinite(thr) else f"{name} (stable for all)", fontsize=9)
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
    from .analysis import loops
    plt = _pyplot()
    w = np.logspace(-2, 3, 600)
    fig, (am, ap) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    curves = [("L = Pn C'", loops.open_loop(gains)), ("F/F_ref, FTIC", loops.closed_loop_from_reference(gains))]
    curves += [(f"F/F_ref, DOB {fc:g} Hz", loops.closed_loop_from_reference(gains, fc)) for fc in cutoffs[:2]]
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
    from .analysis import loops
    plt = _pyplot()
    w = np.logspace(-4, 3, 800)
    W2 = loops.uncertainty_weight()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for fc in cutoffs:
        axes[0].loglog(w, np.abs((W2 * loops.q_filter(fc, kind))(1j * w)), label=f"fc = {fc:g} Hz")
        axes[1].loglog(w, np.abs((W2 * loops.complementary_with_dob(gains, fc, kind))(1j * w)), label=f"fc = {fc:g} Hz")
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
    from .analysis import sysid
    plt = _pyplot()
    f = np.logspace(np.log10(min(fr.freqs_hz) / 2), np.log10(max(fr.freqs_hz) * 2), 300)
    pn = sysid.thesis_nominal_plant()
    fig, (am, ap) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    am.semilogx(fr.freqs_hz, np.abs(fr.response) / 1000, "ko", label="measured")
    ap.semilogx(fr.freqs_hz, np.degrees(np.angle(fr.response)), "ko")
    for label, model, style in (("fit", fit, "-"), ("thesis Pn (4.23)", pn, "--")):
        h = model.frequency_response(f)
        am.semilogx(f, np.abs(h) / 1000, style, label=label)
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
    ax.plot(spec.freqs_hz[keep], spec.amplitude[keep] * 1000, lw=0.9)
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
    from .analysis.taguchi import FACTORS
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
