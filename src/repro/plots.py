"""Figures like the paper's Figures 5 and 6: sample output trajectories with the spec's sets."""

from __future__ import annotations

import math

import numpy as np


def _finish(fig, path, dpi: float | None = None):
    """Write the figure to ``path`` (PNG) and close it, returning the path; return it open when ``path`` is None."""
    if path is None:
        return fig
    import matplotlib.pyplot as plt

    fig.savefig(path, format="png", **({} if dpi is None else {"dpi": dpi}))
    plt.close(fig)
    return str(path)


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
        A :class:`~repro.core.validation.MonteCarloResult` (its ``samples["y"]``, shape (n, H+1, q)).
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
    lo, hi = _limits(y, spec, output_index)
    fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=150)
    colours = plt.get_cmap("Pastel1").colors
    for i, (name, ivs) in enumerate(_letter_intervals(spec, lo, hi)):
        if i == spec.sink_letter:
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
    return _finish(fig, path)


def _limits(y: np.ndarray, spec, k: int) -> tuple[float, float]:
    """Axis limits for output k: the samples and every finite bound of the letters' regions, padded 8 %."""
    finite = [v for rs in spec.labelling.regions for r in rs for v in (r.sides[k].lo, r.sides[k].hi)
              if math.isfinite(v)]
    lo, hi = min([float(y.min())] + finite), max([float(y.max())] + finite)
    pad = 0.08 * (hi - lo or 1.0)
    return lo - pad, hi + pad


def plot_phase(result, spec, path, *, title: str | None = None) -> str:
    """A phase plot of 2-D outputs: sample trajectories in the (y1, y2) plane, the letters' boxes shaded.

    The letter of φ (the outside) and the ``else`` letter are left white; starts are dots.
    """
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    y = np.asarray(result.samples["y"])
    lim = [_limits(y[..., k], spec, k) for k in range(2)]
    fig, ax = plt.subplots(figsize=(5.2, 4.6), dpi=150)
    colours = plt.get_cmap("Pastel1").colors
    for i, (name, regions) in enumerate(zip(spec.labelling.letters, spec.labelling.regions)):
        if i == spec.sink_letter or i == spec.labelling.rest:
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
    return _finish(fig, path)


def slice_through(V: np.ndarray, centers, at=None) -> tuple[np.ndarray, tuple[int, ...], str]:
    """The 2-D slice of V (|Q|, n_1, …, n_s) through the point ``at`` along axes 3…s.

    Returns the slice (|Q|, n_1, n_2), the fixed cell index of each later axis (the cell whose
    centre is nearest ``at``; the middle cell when ``at`` is None) and a text naming the fixed
    coordinates (``"x̂₃ = 33.2, x̂₄ = 32.85"``; empty for s ≤ 2).
    """
    V = np.asarray(V)
    if V.ndim <= 3:
        return V, (), ""
    fixed = tuple(int(np.argmin(np.abs(np.asarray(centers[k]) - float(at[k])))) if at is not None
                  else V.shape[k + 1] // 2 for k in range(2, V.ndim - 1))
    text = ", ".join(f"x̂{_sub(k + 1)} = {float(centers[k][i]):.4g}" for k, i in zip(range(2, V.ndim - 1), fixed))
    return V[(slice(None), slice(None), slice(None)) + fixed], fixed, text


def _wrap(text: str, fig) -> str:
    """Text wrapped to the width of the figure (about 15 characters per inch at 9 pt)."""
    import textwrap

    width = max(20, int(15 * fig.get_figwidth()))
    return "\n".join(textwrap.fill(line, width) for line in text.split("\n"))


def _sub(k: int) -> str:
    return str(k).translate(str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉"))


def plot_values(V: np.ndarray, states, centers, path=None, *, at=None, title: str | None = None):
    """Heatmaps (2-D grids) or curves (1-D) of V_H per DFA state; states constant on the grid are skipped.

    Returns the figure (and writes a PNG when ``path`` is given).  Grids of more than two
    axes show the slice through ``at`` (a point of the abstract state space, e.g. x̂0; the
    middle cell when None) along the later axes, with the fixed coordinates in the title;
    ``at`` is marked.
    """
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    V = np.asarray(V)
    states = [str(q) for q in states]
    show = [i for i in range(len(states)) if not np.all(V[i] == V[i].flat[0])] or list(range(len(states)))
    V, _, fixed_text = slice_through(V, centers, at)
    fig, axes = plt.subplots(1, len(show), figsize=(3.2 * len(show), 3.0 if not fixed_text else 3.3),
                             squeeze=False, sharey=True, constrained_layout=True)
    im = None
    for ax, i in zip(axes[0], show):
        if V.ndim == 3:
            c0, c1 = centers[0], centers[1]
            im = ax.imshow(V[i].T, origin="lower", aspect="auto", vmin=0, vmax=1, cmap="viridis",
                           extent=[c0[0], c0[-1], c1[0], c1[-1]])
            if at is not None:
                ax.plot([at[0]], [at[1]], marker="x", color="red", ms=7, mew=1.5, ls="none", label="x̂0")
            ax.set_xlabel("x̂₁")
            if ax is axes[0][0]:
                ax.set_ylabel("x̂₂")
        else:
            ax.plot(centers[0], V[i])
            if at is not None:
                ax.axvline(float(at[0]), color="red", lw=0.8, ls="--")
            ax.set_ylim(-0.02, 1.02)
            ax.set_xlabel("x̂")
        ax.set_title(f"V_H(·, {states[i]})", fontsize=9)
    if im is not None:
        fig.colorbar(im, ax=axes[0].tolist(), shrink=0.8)
    if title or fixed_text:
        where = f"slice at {fixed_text}" if fixed_text else ""
        fig.suptitle(_wrap("\n".join(s for s in (title, where) if s), fig), fontsize=9)
    return _finish(fig, path, dpi=110)


def plot_guarantee_marginals(G: np.ndarray, centers, path=None, *, at=None, title: str | None = None):
    """Marginals of a guarantee over the region of an n-D grid (n > 2): what the slices do not show.

    One panel per axis k: over the cells with x̂_k fixed, the minimum, mean and maximum of
    ``G`` (n_1, …, n_s; e.g. the guarantee P_f from the DFA state q̄0), and a heatmap of the
    mean over axes 3…s on the (x̂₁, x̂₂) plane.  ``at`` (x̂0) is marked.  Returns the figure.
    """
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    G = np.asarray(G, float)
    n = G.ndim
    ncols = min(n + 1, 3)
    nrows = -(-(n + 1) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.0 * ncols, 2.7 * nrows + 0.4), squeeze=False,
                             constrained_layout=True)
    panels = list(axes.ravel())
    for ax in panels[n + 1:]:
        ax.set_axis_off()
    for k in range(n):
        ax = panels[k]
        others = tuple(j for j in range(n) if j != k)
        c = np.asarray(centers[k])
        ax.fill_between(c, G.min(axis=others), G.max(axis=others), color="tab:blue", alpha=0.25, lw=0,
                        label="min–max")
        ax.plot(c, G.mean(axis=others), color="tab:blue", lw=1.2, label="mean")
        if at is not None:
            ax.axvline(float(at[k]), color="red", lw=0.8, ls="--", label="x̂0")
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel(f"x̂{_sub(k + 1)}")
        ax.set_title("over the other axes", fontsize=8)
        if k % ncols == 0:
            ax.set_ylabel("guarantee")
        if k == 0:
            ax.legend(fontsize=7, loc="lower left")
    ax = panels[n]
    mean2 = G.mean(axis=tuple(range(2, n))) if n > 2 else G
    c0, c1 = np.asarray(centers[0]), np.asarray(centers[1])
    im = ax.imshow(mean2.T, origin="lower", aspect="auto", vmin=0, vmax=1, cmap="viridis",
                   extent=[c0[0], c0[-1], c1[0], c1[-1]])
    if at is not None:
        ax.plot([at[0]], [at[1]], marker="x", color="red", ms=7, mew=1.5, ls="none")
    ax.set_xlabel("x̂₁")
    ax.set_ylabel("x̂₂")
    ax.set_title("mean over " + ", ".join(f"x̂{_sub(k + 1)}" for k in range(2, n)), fontsize=8)
    fig.colorbar(im, ax=ax, shrink=0.8)
    fig.suptitle(_wrap(title or "marginals of the guarantee over the region", fig), fontsize=9)
    return _finish(fig, path, dpi=110)


def dfa_layout(record) -> dict[str, tuple[float, float]]:
    """Positions of a DFA's states on a circle, q0 on the left, then clockwise in breadth-first order.

    On a circle a straight or slightly bent edge never crosses a third state.
    """
    order = [record["initial"]]
    for src in order:
        for dst in record["transitions"][src].values():
            if dst not in order:
                order.append(dst)
    order += [s for s in record["states"] if s not in order]
    n = len(order)
    radius = max(1.0, n / 4.0)
    return {s: (round(radius * math.cos(math.pi - 2 * math.pi * k / n), 9),
                round(radius * math.sin(math.pi - 2 * math.pi * k / n), 9)) for k, s in enumerate(order)}


def draw_dfa(record, path, *, title: str | None = None) -> str:
    """Draw a DFA (a :func:`repro.spec.dfa_ops.dfa_record`) as PNG with networkx and matplotlib.

    Accepting states have a double ring, the initial state an incoming arrow; each edge is
    labelled with its letters.  No graphviz binary is needed.
    """
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    import networkx as nx

    from repro.spec.dfa_ops import edge_labels

    edges = edge_labels(record)
    graph = nx.DiGraph()
    graph.add_nodes_from(record["states"])
    graph.add_edges_from(edges)
    pos = dfa_layout(record)
    reach_x = max(abs(x) for x, _ in pos.values()) + 0.8
    reach_y = max(abs(y) for _, y in pos.values()) + 0.8
    fig, ax = plt.subplots(figsize=(1.0 + 2.4 * reach_x, 1.4 + 2.4 * reach_y), dpi=130)
    accepting = set(record["accepting"])
    nx.draw_networkx_nodes(graph, pos, ax=ax, node_size=900, node_color="white", edgecolors="black")
    nx.draw_networkx_nodes(graph, pos, nodelist=[s for s in record["states"] if s in accepting], ax=ax,
                           node_size=600, node_color="white", edgecolors="black")
    nx.draw_networkx_labels(graph, pos, ax=ax, font_size=10)
    n_letters = len(record["letters"])
    labels = {e: "any" if len(v) == n_letters else ", ".join(v) for e, v in edges.items()}
    loops = [e for e in edges if e[0] == e[1]]
    arcs = [e for e in edges if e[0] != e[1]]
    style = "arc3,rad=0.12"        # reversed edges bend to opposite sides
    nx.draw_networkx_edges(graph, pos, edgelist=arcs, ax=ax, node_size=900, arrows=True, arrowsize=14,
                           connectionstyle=style)
    nx.draw_networkx_edge_labels(graph, pos, edge_labels={e: labels[e] for e in arcs}, ax=ax, font_size=7,
                                 node_size=900, connectionstyle=style, rotate=False, label_pos=0.4,
                                 bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.85})
    nx.draw_networkx_edges(graph, pos, edgelist=loops, ax=ax, node_size=900, arrows=True, arrowsize=12)
    for src, _ in loops:
        x, y = pos[src]
        ax.annotate(labels[(src, src)], xy=(x, y), xytext=(0, 34), textcoords="offset points", ha="center",
                    va="bottom", fontsize=7)
    x0, y0 = pos[record["initial"]]
    ax.annotate("", xy=(x0 - 0.1, y0), xytext=(x0 - 0.4, y0),
                arrowprops={"arrowstyle": "-|>", "color": "black"})
    ax.set_title(title or (record.get("formula") or ""), fontsize=9)
    ax.set_xlim(-reach_x, reach_x)
    ax.set_ylim(-reach_y, reach_y)
    ax.set_axis_off()
    fig.tight_layout()
    return _finish(fig, path)
