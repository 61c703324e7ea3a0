"""Figures like the paper's Figures 5 and 6: sample output trajectories with the spec's sets."""

from __future__ import annotations

import math

import numpy as np


def _letter_intervals(spec, y_lo: float, y_hi: float):
    """(letter name, [(lo, hi), ...]) for scalar labellings, intervals clipped to the plot range."""
    out = []
    for name, regions in zip(spec.labelling.letters, spec.labelling.regions):
        ivs = []
        for reg in regions:
            if reg.empty or len(reg.sides) != 1:
                continue
            a, b = reg.sides[0].lo, reg.sides[0].hi
            a, b = max(a, y_lo), min(b, y_hi)
            if b > a:
                ivs.append((a, b))
        out.append((name, ivs))
    return out


def plot_trajectories(result, spec, path, *, dt: float | None = None, title: str | None = None,
                      output_index: int = 0) -> str:
    """Write the kept sample output trajectories against time, the letters' sets shaded, as PNG.

    Parameters
    ----------
    result
        A :class:`~repro.validation.MonteCarloResult` (its ``samples["y"]``, shape (n, H+1, q)).
    spec
        The property; its labelling's intervals are shaded (scalar outputs), the letter of φ
        (the outside) left white.
    path
        PNG file to write.
    dt
        Sampling time: the time axis is in seconds when given, in steps otherwise.
    """
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    y = np.asarray(result.samples["y"])
    if y.ndim != 3 or y.shape[0] == 0:
        raise ValueError("the result holds no sample trajectories")
    y = y[..., output_index]
    t = np.arange(y.shape[1]) * (dt if dt else 1.0)
    finite = [v for _, rs in zip(spec.labelling.letters, spec.labelling.regions) for r in rs
              for v in (r.sides[0].lo, r.sides[0].hi) if math.isfinite(v)]
    lo = min([float(y.min())] + finite)
    hi = max([float(y.max())] + finite)
    pad = 0.08 * (hi - lo or 1.0)
    lo, hi = lo - pad, hi + pad
    fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=150)
    colours = plt.get_cmap("Pastel1").colors
    for i, (name, ivs) in enumerate(_letter_intervals(spec, lo, hi)):
        if i == spec.phi_letter:
            continue
        for j, (a, b) in enumerate(ivs):
            ax.axhspan(a, b, color=colours[i % len(colours)], alpha=0.6, lw=0,
                       label=name if j == 0 else None)
    ax.plot(t, y.T, color="tab:blue", lw=0.5, alpha=0.5)
    ax.set_xlim(t[0], t[-1])
    ax.set_ylim(lo, hi)
    ax.set_xlabel("time (s)" if dt else "time step k")
    ax.set_ylabel("output y")
    s = result.summary()
    ax.set_title(title or f"{spec.name}: {y.shape[0]} of {s['n_runs']} runs, "
                 f"P_e = {100 * s['p']:.2f} % ({s['adversary']})", fontsize=9)
    ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
    fig.tight_layout()
    fig.savefig(path, format="png")
    plt.close(fig)
    return str(path)
