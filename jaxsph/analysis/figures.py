"""PNG figures of the paper's plots (Figs. 1-11), written with matplotlib's Agg canvas.

Each function takes arrays and an output path, writes one PNG of figsize * dpi pixels and
returns the path. Figures are built on ``matplotlib.figure.Figure`` with an Agg canvas, not on
pyplot, so nothing here changes the global backend of a notebook session.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from jaxsph.analysis.fits import FitResult
from jaxsph.analysis.lengths import length_shift
from jaxsph.analysis.phases import binned_profile
from jaxsph.analysis.thermo import binodal_curve, conduction_profile, critical_point, spinodal_curve

__all__ = [
    "plot_conduction_profiles",
    "plot_density_slice",
    "plot_kinetic_energy",
    "plot_length_family",
    "plot_lengths",
    "plot_phase_paths",
    "plot_profiles",
    "plot_temperature_slice",
]

FIGSIZE = (6.0, 4.0)
DPI = 100


def _figure(figsize, dpi, nrows=1, ncols=1, **kw):
    """A pyplot-free figure with an Agg canvas and its axes."""
    fig = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=True, **kw)
    return fig, axes


def _save(fig, path):
    """Write the PNG at the figure's own size (no tight bbox, so pixels = figsize * dpi)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", dpi=fig.dpi)
    return path


def _series_list(t, y):
    """Normalise one series or a sequence of series to a list of (t, y) float arrays."""
    if np.ndim(t[0]) == 0:
        return [(np.asarray(t, float), np.asarray(y, float))]
    return [(np.asarray(ti, float), np.asarray(yi, float)) for ti, yi in zip(t, y, strict=True)]


def _slice(pos, box, axis, center, thickness):
    """(mask, in-plane coordinates [M, 2], plane axis indices, plane box) of a periodic slab.

    2D data ([N, 2], or [N, 3] with a constant z) keeps all particles.
    """
    pos = np.asarray(pos, dtype=np.float64)
    d = pos.shape[1]
    box = np.broadcast_to(np.asarray(box, dtype=np.float64), (d,))
    if d == 2 or (d == 3 and np.ptp(pos[:, 2]) == 0.0):
        mask = np.ones(pos.shape[0], dtype=bool)
        plane = [0, 1]
    elif d == 3:
        c = 0.5 * box[axis] if center is None else center
        w = 0.05 * box[axis] if thickness is None else thickness
        off = np.mod(pos[:, axis] - c + 0.5 * box[axis], box[axis]) - 0.5 * box[axis]
        mask = np.abs(off) < 0.5 * w
        plane = [i for i in range(3) if i != axis]
    else:
        raise ValueError(f"a slice needs 2D or 3D positions, got shape {pos.shape}")
    return mask, np.mod(pos[mask][:, plane], box[plane]), plane, box[plane]


def _marker_size(figsize, n):
    """Scatter marker area (pt^2) that tiles the axes: (axes width in points)^2 / n."""
    return float(np.clip((0.7 * figsize[0] * 72.0) ** 2 / max(n, 1), 0.5, 100.0))


def _frame_slice(ax, plane, box_plane, title):
    """Square axes over the periodic box, labelled by the plane's coordinates."""
    names = "xyz"
    ax.set_xlim(0.0, box_plane[0])
    ax.set_ylim(0.0, box_plane[1])
    ax.set_aspect("equal")
    ax.set_xlabel(names[plane[0]])
    ax.set_ylabel(names[plane[1]])
    if title:
        ax.set_title(title)


def plot_conduction_profiles(
    times,
    x,
    T,
    path,
    *,
    T_l=0.8,
    T_r=1.0,
    chi=1.0 / 150.0,
    n_bins=50,
    box=1.0,
    figsize=FIGSIZE,
    dpi=DPI,
):
    """Fig. 1: histogram-binned T(x) at several times over the analytic profile
    (docs/equations.md §8).

    **Arguments:** times [K]; x, T sequences of K per-particle arrays (x coordinate, T).
    """
    fig, ax = _figure(figsize, dpi)
    xf = np.linspace(0.0, box, 400)
    for k, (tk, xk, Tk) in enumerate(zip(times, x, T, strict=True)):
        centres, mean, _ = binned_profile(xk, Tk, n_bins, box)
        line = ax.plot(centres, mean, "o", ms=3, label=f"t = {tk:g}")[0]
        exact = conduction_profile(xf / box, tk, T_l, T_r, chi / box**2)
        ax.plot(xf, exact, "-", color=line.get_color(), lw=1, label="analytic" if k == 0 else None)
    ax.set_xlabel("x")
    ax.set_ylabel("T")
    ax.legend(fontsize="small")
    return _save(fig, path)


def plot_profiles(
    times,
    x,
    T,
    u,
    rho,
    path,
    *,
    n_bins=50,
    box=1.0,
    T_exact: Callable | None = None,
    figsize=(10.0, 3.5),
    dpi=DPI,
):
    """Fig. 2: binned T, u and rho profiles in x at several times (dynamic conduction test).

    **Arguments:** times [K]; x, T, u, rho sequences of K per-particle arrays; T_exact(x, t)
    an optional analytic temperature drawn as lines in the T panel.
    """
    fig, axes = _figure(figsize, dpi, 1, 3)
    xf = np.linspace(0.0, box, 400)
    for k, tk in enumerate(times):
        color = f"C{k % 10}"
        for ax, field in zip(axes, (T, u, rho), strict=True):
            centres, mean, _ = binned_profile(x[k], field[k], n_bins, box)
            ax.plot(centres, mean, "o-", ms=2, lw=0.8, color=color, label=f"t = {tk:g}")
        if T_exact is not None:
            axes[0].plot(xf, T_exact(xf, tk), "-", color=color, lw=1)
    for ax, name in zip(axes, ("T", "u", r"$\rho$"), strict=True):
        ax.set_xlabel("x")
        ax.set_ylabel(name)
    axes[0].legend(fontsize="small")
    fig.tight_layout()
    return _save(fig, path)


def plot_density_slice(
    pos,
    rho,
    path,
    *,
    box=1.0,
    axis=2,
    center=None,
    thickness=None,
    rho_range=None,
    title=None,
    figsize=(5.0, 4.2),
    dpi=DPI,
):
    """Figs. 3, 6: particles in a thin periodic slab (all particles in 2D) coloured by rho.

    **Arguments:** pos [N, 2|3]; rho [N]; the slab is normal to axis, at center (default the
    box middle), of the given thickness (default 5% of the box).
    """
    mask, xy, plane, bp = _slice(pos, box, axis, center, thickness)
    rho = np.asarray(rho, dtype=np.float64)[mask]
    lo, hi = rho_range if rho_range is not None else (None, None)
    fig, ax = _figure(figsize, dpi)
    s = _marker_size(figsize, xy.shape[0])
    sc = ax.scatter(xy[:, 0], xy[:, 1], c=rho, s=s, vmin=lo, vmax=hi, cmap="viridis", linewidths=0)
    fig.colorbar(sc, ax=ax, label=r"$\rho$")
    _frame_slice(ax, plane, bp, title)
    return _save(fig, path)


def plot_temperature_slice(
    pos,
    T,
    vel,
    path,
    *,
    box=1.0,
    axis=2,
    center=None,
    thickness=None,
    max_arrows=200,
    title=None,
    figsize=(5.0, 4.2),
    dpi=DPI,
):
    """Fig. 7: particles in a thin slab coloured by T, with in-plane velocity arrows.

    At most max_arrows evenly strided particles carry an arrow.
    """
    mask, xy, plane, bp = _slice(pos, box, axis, center, thickness)
    T = np.asarray(T, dtype=np.float64)[mask]
    v = np.asarray(vel, dtype=np.float64)[mask][:, plane]
    fig, ax = _figure(figsize, dpi)
    s = _marker_size(figsize, xy.shape[0])
    sc = ax.scatter(xy[:, 0], xy[:, 1], c=T, s=s, cmap="coolwarm", linewidths=0)
    fig.colorbar(sc, ax=ax, label="T")
    stride = max(1, xy.shape[0] // max_arrows)
    ax.quiver(xy[::stride, 0], xy[::stride, 1], v[::stride, 0], v[::stride, 1], width=0.003)
    _frame_slice(ax, plane, bp, title)
    return _save(fig, path)


def plot_phase_paths(
    T_liq,
    rho_liq,
    T_vap,
    rho_vap,
    path,
    *,
    a=2.0,
    b=0.5,
    k_B=1.0,
    t_min=0.5,
    figsize=FIGSIZE,
    dpi=DPI,
):
    """Figs. 4a, 8: the (rho, T) path of each phase over the binodal and spinodal
    (docs/equations.md §6).

    **Arguments:** per-output series of mean T and median rho of each phase (phase_stats).
    """
    fig, ax = _figure(figsize, dpi)
    Tb, rv, rl, _ = binodal_curve(100, t_min, a, b, k_B)
    Ts, sl, sh = spinodal_curve(100, t_min, a, b, k_B)
    ax.plot(np.concatenate([rv, rl[::-1]]), np.concatenate([Tb, Tb[::-1]]), "k-", label="binodal")
    ax.plot(np.concatenate([sl, sh[::-1]]), np.concatenate([Ts, Ts[::-1]]), "k--", label="spinodal")
    ax.plot(rho_liq, T_liq, ".-", ms=3, lw=0.8, label="liquid")
    ax.plot(rho_vap, T_vap, ".-", ms=3, lw=0.8, label="vapour")
    T_c, rho_c, _ = critical_point(a, b, k_B)
    ax.plot([rho_c], [T_c], "k*", ms=6)
    ax.set_xlabel(r"$\rho$")
    ax.set_ylabel("T")
    ax.legend(fontsize="small")
    return _save(fig, path)


def _fit_line(ax, fit: FitResult, scale, color):
    """The fitted power law over its interval, labelled with its exponent."""
    tf = np.geomspace(fit.t_min, fit.t_max, 20)
    label = rf"$\alpha$ = {fit.exponent:.3f} $\pm$ {fit.exponent_stderr:.3f}"
    ax.plot(tf, scale * fit(tf), "--", color=color, lw=1.2, label=label)


def plot_lengths(
    t,
    xi_l,
    xi_v,
    path,
    *,
    fits_l: Sequence[FitResult] = (),
    fits_v: Sequence[FitResult] = (),
    scale=1.0,
    markers: Mapping[str, float] | None = None,
    figsize=FIGSIZE,
    dpi=DPI,
):
    """Figs. 4b/c: xi_l, xi_v against t (log-log) with fitted slope lines (paper Eq. 16).

    **Arguments:** scale multiplies every curve (e.g. length_shift(T0)); markers maps labels
    such as "t_D", "t_xi" to times drawn as vertical lines.
    """
    fig, ax = _figure(figsize, dpi)
    for xi, fits, name in ((xi_l, fits_l, r"$\xi_l$"), (xi_v, fits_v, r"$\xi_v$")):
        line = ax.plot(t, scale * np.asarray(xi, dtype=np.float64), "-", lw=1, label=name)[0]
        for fit in fits:
            _fit_line(ax, fit, scale, line.get_color())
    for name, tm in (markers or {}).items():
        ax.axvline(tm, color="0.5", lw=0.8, ls=":")
        ax.text(tm, 0.02, name, transform=ax.get_xaxis_transform(), fontsize="small")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("t")
    ax.set_ylabel(r"$\xi$" if scale == 1.0 else r"$\xi \, E_T$")
    ax.legend(fontsize="small")
    return _save(fig, path)


def plot_length_family(
    runs: Mapping[float, tuple],
    path,
    *,
    shift=True,
    ylabel=r"$\xi_l$",
    T_c=32.0 / 27.0,
    figsize=FIGSIZE,
    dpi=DPI,
):
    """Figs. 9, 11: one xi(t) per T0, shifted by E_T = exp[(T_c - T0)/0.1] (docs/equations.md §9).

    **Arguments:** runs maps T0 to (t, xi).
    """
    fig, ax = _figure(figsize, dpi)
    for T0, (t, xi) in sorted(runs.items()):
        e = float(length_shift(T0, T_c)) if shift else 1.0
        ax.plot(t, e * np.asarray(xi, dtype=np.float64), "-", lw=1, label=f"$T_0$ = {T0:g}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("t")
    ax.set_ylabel(ylabel + (r" $E_T$" if shift else ""))
    ax.legend(fontsize="x-small", ncol=2)
    return _save(fig, path)


def plot_kinetic_energy(
    t,
    e_kin,
    path,
    *,
    labels: Sequence[str] | None = None,
    logx=True,
    markers: Mapping[str, float] | None = None,
    figsize=FIGSIZE,
    dpi=DPI,
):
    """Fig. 5: E_kin(t) for one run (1D arrays) or several (sequences of arrays, with labels)."""
    fig, ax = _figure(figsize, dpi)
    series = _series_list(t, e_kin)
    labels = labels if labels is not None else [None] * len(series)
    for (ti, ei), lab in zip(series, labels, strict=True):
        ax.plot(ti, ei, "-", lw=1, label=lab)
    for name, tm in (markers or {}).items():
        ax.axvline(tm, color="0.5", lw=0.8, ls=":")
        ax.text(tm, 0.95, name, transform=ax.get_xaxis_transform(), fontsize="small")
    if logx:
        ax.set_xscale("log")
    ax.set_xlabel("t")
    ax.set_ylabel(r"$E_{kin}$")
    if any(lab is not None for lab in labels):
        ax.legend(fontsize="small")
    return _save(fig, path)
