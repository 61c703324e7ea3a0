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
    if y.shape[2] == 2 and spec.labelling.q == 2:
        return plot_phase(result, spec, path, title=title)
    y = y[..., output_index]
    t = np.arange(y.shape[1]) * (dt if dt else 1.0)
    finite = [v for _, rs in zip(spec.labelling.letters, spec.labelling.regions) for r in rs
              for v in (r.sides[output_index].lo, r.sides[output_index].hi) if math.isfinite(v)]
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


def plot_phase(result, spec, path, *, title: str | None = None) -> str:
    """A phase plot of 2-D outputs: sample trajectories in the (y1, y2) plane, the letters' boxes shaded.

    The letter of φ (the outside) and the ``else`` letter are left white; starts are dots.
    """
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    y = np.asarray(result.samples["y"])
    finite = np.array([[v for v in (r.sides[k].lo, r.sides[k].hi) if math.isfinite(v)]
                       for k in range(2) for rs in spec.labelling.regions for r in rs], dtype=object)
    los = [min([float(y[..., k].min())] + [v for f in finite[k::2] for v in f]) for k in range(2)]
    his = [max([float(y[..., k].max())] + [v for f in finite[k::2] for v in f]) for k in range(2)]
    pads = [0.08 * (h - lo or 1.0) for lo, h in zip(los, his)]
    lim = [(lo - p, h + p) for lo, h, p in zip(los, his, pads)]
    fig, ax = plt.subplots(figsize=(5.2, 4.6), dpi=150)
    colours = plt.get_cmap("Pastel1").colors
    for i, (name, regions) in enumerate(zip(spec.labelling.letters, spec.labelling.regions)):
        if i == spec.phi_letter or i == spec.labelling.rest:
            continue
        for j, reg in enumerate(regions):
            (a0, b0), (a1, b1) = [(max(sd.lo, l[0]), min(sd.hi, l[1])) for sd, l in zip(reg.sides, lim)]
            if b0 > a0 and b1 > a1:
                ax.add_patch(Rectangle((a0, a1), b0 - a0, b1 - a1, color=colours[i % len(colours)], alpha=0.6,
                                       lw=0, label=name if j == 0 else None))
    for traj in y:
        ax.plot(traj[:, 0], traj[:, 1], color="tab:blue", lw=0.5, alpha=0.5)
    ax.plot(y[:, 0, 0], y[:, 0, 1], "o", color="k", ms=2)
    ax.set_xlim(*lim[0])
    ax.set_ylim(*lim[1])
    ax.set_xlabel("output y₁")
    ax.set_ylabel("output y₂")
    s = result.summary()
    ax.set_title(title or f"{spec.name}: {y.shape[0]} of {s['n_runs']} runs, "
                 f"P_e = {100 * s['p']:.2f} % ({s['adversary']})", fontsize=9)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
    fig.tight_layout()
    fig.savefig(path, format="png")
    plt.close(fig)
    return str(path)
