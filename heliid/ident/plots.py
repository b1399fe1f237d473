"""Figures of frequency-domain identification: Bode with coherence and fit, parameter table.

Every function returns a matplotlib Figure (Agg, no display needed); callers save it (PNG or SVG).
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

__all__ = ["plot_frf_pair", "plot_parameter_table"]


def _figure(fig=None, nrows=3, heights=(3, 2, 1.2), size=(7.0, 7.0)):
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    fig = fig or Figure(figsize=size)
    axes = fig.subplots(nrows, 1, sharex=True, gridspec_kw={"height_ratios": heights})
    return fig, axes


def plot_frf_pair(frf, output: str, input: str, fit: np.ndarray | Callable | None = None,
                  coherence_min: float = 0.6, fig=None, fit_label: str = "model", cost: float | None = None,
                  fit_range: tuple[float, float] | None = None, fit_range_note: str = ""):
    """Bode plot of one pair: magnitude (dB), phase (deg), coherence; points below coherence_min hollow grey.

    fit_range : (w_min, w_max) rad/s of the pair's fit; the frequencies outside it are shaded on every panel
    (the model is not fitted there: below a structure's validity floor, or past the sweep), with
    ``fit_range_note`` (e.g. why it starts where it does) in the legend."""
    p = frf.pair(output, input)
    w = p["freq_rad_s"]
    good = p["coherence"] >= coherence_min
    fig, (am, ap, ac) = _figure(fig)
    if fit_range is not None:
        lo, hi = fit_range
        label = f"not fitted (fit {lo:.3g}-{hi:.3g} rad/s{'; ' + fit_range_note if fit_range_note else ''})"
        spans = [(a, b) for a, b in ((w[0], lo), (hi, w[-1])) if b > a]
        for ax in (am, ap, ac):
            for k, (a, b) in enumerate(spans):
                ax.axvspan(a, b, color="0.85", alpha=0.5, lw=0, label=label if ax is am and k == 0 else None)
    for ax, y in ((am, p["magnitude_db"]), (ap, p["phase_deg"])):
        ax.semilogx(w, np.where(good, y, np.nan), "-", color="C0", lw=1.4, label="flight data")
        ax.semilogx(w[~good], y[~good], "o", mfc="none", mec="0.6", ms=3, label=f"coherence < {coherence_min:g}")
        ax.grid(True, which="both", alpha=0.3)
    if fit is not None:
        T = fit(w) if callable(fit) else np.asarray(fit)
        ph = np.degrees(np.unwrap(np.angle(T)))
        # put the model phase on the data's branch where the data are good
        if np.any(good):
            k = int(np.flatnonzero(good)[0])
            ph += 360.0 * np.round((p["phase_deg"][k] - ph[k]) / 360.0)
        am.semilogx(w, 20 * np.log10(np.abs(T)), "--", color="C3", lw=1.2, label=fit_label)
        ap.semilogx(w, ph, "--", color="C3", lw=1.2)
    ac.semilogx(w, p["coherence"], color="C2")
    ac.axhline(coherence_min, color="0.5", lw=0.8, ls=":")
    ac.set_ylim(0, 1.05)
    am.set_ylabel("magnitude (dB)")
    ap.set_ylabel("phase (deg)")
    ac.set_ylabel("coherence")
    ac.set_xlabel("frequency (rad/s)")
    title = f"{output} / {input}"
    if cost is not None:
        title += f"   J = {cost:.1f}"
    am.set_title(title)
    am.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return fig


def plot_parameter_table(rows: list[dict[str, Any]], title: str = "identified parameters", fig=None):
    """A table figure: name, value, CR %, insensitivity %, flagged where CR > 20 % or I > 10 %."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    fig = fig or Figure(figsize=(7.0, 0.32 * (len(rows) + 2) + 0.6))
    ax = fig.add_subplot(111)
    ax.axis("off")
    cells, colours = [], []
    for r in rows:
        cr, ins = r.get("cr_percent"), r.get("insensitivity_percent")
        fmt = lambda v: "-" if v is None or not np.isfinite(v) else f"{v:.1f}"  # noqa: E731
        cells.append([r["name"], f"{r['value']:.5g}", r.get("unit", ""), fmt(cr), fmt(ins),
                      "free" if r.get("free", True) else "fixed"])
        bad = (cr is not None and np.isfinite(cr) and cr > 20) or (ins is not None and np.isfinite(ins) and ins > 10)
        colours.append(["#fde0dc" if bad else "white"] * 6)
    tab = ax.table(cellText=cells, colLabels=["parameter", "value", "unit", "CR %", "I %", ""], cellColours=colours,
                   loc="center")
    tab.auto_set_font_size(False)
    tab.set_fontsize(8)
    ax.set_title(title)
    fig.tight_layout()
    return fig
