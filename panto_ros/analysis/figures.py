"""PNG figures of the paper's studies (Figs. 5, 7-19), bench tests and sweeps.

matplotlib's object API with the Agg canvas only: no pyplot, no global backend state, so the
figures render the same on a headless CI runner, in a worker process or next to a GUI.

Every function takes plain arrays and dicts (no model objects), writes one PNG and returns its
path.  Conventions: one colour per damper case (:data:`CASE_COLOURS`), the paper's stated
numbers drawn as dashed grey reference lines or hatched bars labelled "paper", SI units in
the axis labels (forces in N or kN, lengths in m or mm as labelled).
"""
from __future__ import annotations

import math
import os
from typing import Any, Mapping, Sequence

import numpy as np

CASE_COLOURS = {1: '#1f5fa8', 2: '#e08a1e', 3: '#c0392b'}
"""Case 1 (high damping) blue, Case 2 (medium) orange, Case 3 (low) red."""
BIN_LABELS = (('share_lt50', '< 50 N'), ('share_50_60', '50-60 N'), ('share_60_80', '60-80 N'),
              ('share_80_90', '80-90 N'), ('share_gt90', '> 90 N'))
PAPER_GREY = '#7f7f7f'
AXIS_UNITS = {'speed': 'km/h', 'C0': 'N s/m', 'F_const': 'N', 'bcd_level': '-', 'case': '-'}
"""Units of the sweep shorthand axes (dotted keys are in SI units of the parameter file)."""
DPI = 110


def _figure(w: float = 10.0, h: float = 4.2, nrows: int = 1, ncols: int = 2, **kw: Any) -> tuple[Any, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(w, h), layout='constrained')
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes


def _save(fig: Any, path: str) -> str:
    os.makedirs(os.path.dirname(os.path.abspath(path)) or '.', exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path


def colour(label: Any, i: int = 0) -> str:
    """Colour of a case number or label such as 'Case 2'; else the i-th of tab10."""
    if isinstance(label, int) and label in CASE_COLOURS:
        return CASE_COLOURS[label]
    if isinstance(label, str) and label.startswith('Case ') and label[5:6].isdigit():
        return CASE_COLOURS.get(int(label[5:6]), 'k')
    from matplotlib import colormaps
    return colormaps['tab10'](i % 10)


def _mark_frequencies(ax: Any, freqs: Sequence[float], text: str = 'paper') -> None:
    for j, f in enumerate(freqs):
        ax.axvline(f, color=PAPER_GREY, ls='--', lw=0.9, zorder=0)
        ax.text(f, 1.0, f' {f:g} Hz', transform=ax.get_xaxis_transform(), rotation=90,
                va='top', ha='right', fontsize=7, color=PAPER_GREY)
    if freqs:
        ax.plot([], [], color=PAPER_GREY, ls='--', lw=0.9, label=f'{text} main frequencies')


def _psd_of(c: Mapping[str, Any], psd_from: float | None) -> tuple[np.ndarray, np.ndarray] | None:
    from panto_ros.analysis.spectra import psd
    t, y = np.asarray(c['t']), np.asarray(c['y'])
    m = np.ones(len(t), dtype=bool)
    if c.get('t0') is not None:
        m &= t >= c['t0']
    if c.get('t1') is not None:
        m &= t <= c['t1']
    if psd_from is not None:
        m &= t >= psd_from
    if np.count_nonzero(m) < 16:
        return None
    dt = float(np.median(np.diff(t)))
    return psd(y[m], 1.0 / dt)


def time_panels(panels: Sequence[Mapping[str, Any]], path: str, *, title: str,
                psd_panel: Mapping[str, Any] | None = None) -> str:
    """Stacked time histories of several runs, with an optional PSD panel on the right.

    Parameters
    ----------
    panels : sequence of {'curves': {label: {'t', 'y', 't0'?, 't1'?}}, 'ylabel', 'scale'?,
        'band'? (lo, hi) shaded, 'xlim'?, 'window'? (t0, t1) marked}
    psd_panel : {'curves', 'unit', 'paper_freqs'?, 'fmax'?, 'psd_from'?, 'title'?}, optional
        Welch PSD of the given curves (unscaled), the paper's main frequencies as dashed
        lines and our two largest peaks annotated.
    """
    from panto_ros.analysis.spectra import dominant_peaks
    n = len(panels)
    ncols = 2 if psd_panel else 1
    fig, ax = _figure(11.0 if psd_panel else 7.5, max(2.9 * n, 3.6) + 0.8, n, ncols)
    for r, pnl in enumerate(panels):
        a = ax[r][0]
        scale = pnl.get('scale', 1.0)
        if pnl.get('band') is not None:
            lo, hi = pnl['band']
            a.axhspan(lo * scale, hi * scale, color='#2ca02c', alpha=0.10, lw=0,
                      label=pnl.get('band_label', f'normal {lo:g}-{hi:g}'))
        if pnl.get('window') is not None:
            for tw in pnl['window']:
                a.axvline(tw, color=PAPER_GREY, lw=0.8, ls=':')
        for i, (label, c) in enumerate(pnl['curves'].items()):
            a.plot(np.asarray(c['t']), np.asarray(c['y']) * scale, color=c.get('colour') or colour(label, i),
                   lw=1.0, label=label)
        a.set_ylabel(pnl['ylabel'])
        if pnl.get('xlim') is not None:
            a.set_xlim(*pnl['xlim'])
        if pnl.get('ylim') is not None:
            a.set_ylim(*pnl['ylim'])
        a.grid(alpha=0.3)
        if r == 0:
            a.legend(fontsize=8, loc='best')
        if r == n - 1:
            a.set_xlabel('Time [s]')
    if psd_panel:
        gs = ax[0][1].get_gridspec()
        for r in range(n):
            ax[r][1].remove()
        a1 = fig.add_subplot(gs[:, 1])
        fmax = psd_panel.get('fmax', 15.0)
        for i, (label, c) in enumerate(psd_panel['curves'].items()):
            res = _psd_of(c, psd_panel.get('psd_from'))
            if res is None:
                continue
            f, P = res
            col = c.get('colour') or colour(label, i)
            sel = f <= fmax
            a1.plot(f[sel], P[sel], color=col, lw=1.1, label=label)
            for pk in dominant_peaks(f, P, n=2, fmin=psd_panel.get('fmin', 0.3), fmax=fmax):
                a1.annotate(f'{pk.frequency:.2f} Hz', (pk.frequency, pk.psd), fontsize=7, color=col,
                            xytext=(3, 2), textcoords='offset points')
        _mark_frequencies(a1, psd_panel.get('paper_freqs', ()))
        a1.set_xlabel('Frequency [Hz]')
        a1.set_ylabel(f'PSD [{psd_panel.get("unit", "")}]')
        a1.set_xlim(0, fmax)
        if psd_panel.get('log'):
            a1.set_yscale('log')
        a1.grid(alpha=0.3)
        a1.legend(fontsize=8, loc='upper right')
        a1.set_title(psd_panel.get('title', 'Power spectral density'), fontsize=10)
    fig.suptitle(title)
    return _save(fig, path)


def history_psd(curves: Mapping[str, Mapping[str, Any]], path: str, *, ylabel: str, title: str,
                scale: float = 1.0, psd_unit: str = '', paper_freqs: Sequence[float] = (),
                fmax: float = 15.0, band: tuple[float, float] | None = None,
                psd_from: float | None = None) -> str:
    """One time history and its PSD for several runs (a shorthand of :func:`time_panels`)."""
    return time_panels([{'curves': curves, 'ylabel': ylabel, 'scale': scale, 'band': band}], path,
                       title=title, psd_panel={'curves': curves, 'unit': psd_unit,
                                               'paper_freqs': paper_freqs, 'fmax': fmax,
                                               'psd_from': psd_from})


def share_bars(stats: Mapping[str, Mapping[str, float]], path: str, *, title: str,
               paper: Mapping[str, Mapping[str, float]] | None = None) -> str:
    """Contact-force distribution like Figs. 13 and 15.

    Left: share [%] of every band per run; right: normal (60-80 N) and extreme
    (< 50 N or > 90 N) shares, with the paper's stated values as hatched grey bars.

    Parameters
    ----------
    stats : mapping label -> contact_force_stats dict
    paper : mapping label -> {'share_normal': %, 'share_extreme': %}, optional
        The paper's numbers ("over 66.5 %" is drawn as 66.5).
    """
    fig, ax = _figure(11.0, 4.2)
    a0, a1 = ax[0]
    labels = list(stats)
    nb = len(BIN_LABELS)
    w = 0.8 / max(len(labels), 1)
    x = np.arange(nb)
    for i, lab in enumerate(labels):
        vals = [stats[lab][k] for k, _ in BIN_LABELS]
        a0.bar(x + (i - (len(labels) - 1) / 2) * w, vals, w, color=colour(lab, i), label=lab)
    a0.set_xticks(x, [b for _, b in BIN_LABELS])
    a0.set_ylabel('Share of samples [%]')
    a0.set_title('Contact-force distribution')
    a0.grid(axis='y', alpha=0.3)
    a0.legend(fontsize=8)
    keys = (('share_normal', 'normal 60-80 N'), ('share_extreme', 'extreme <50 or >90 N'))
    x2 = np.arange(len(labels))
    for j, (k, name) in enumerate(keys):
        off = (j - 0.5) * 0.38
        vals = [stats[lab][k] for lab in labels]
        bars = a1.bar(x2 + off, vals, 0.36, color=[colour(lab, i) for i, lab in enumerate(labels)],
                      alpha=1.0 if j == 0 else 0.55, edgecolor='k', lw=0.5,
                      label=f'ours: {name}')
        for b, v in zip(bars, vals):
            a1.text(b.get_x() + b.get_width() / 2, v, f'{v:.1f}', ha='center', va='bottom', fontsize=7)
        if paper:
            for i, lab in enumerate(labels):
                pv = (paper.get(lab) or {}).get(k)
                if pv is not None:
                    a1.plot([x2[i] + off - 0.18, x2[i] + off + 0.18], [pv, pv], color='k', lw=2.0,
                            ls=':')
    if paper:
        a1.plot([], [], color='k', ls=':', lw=2.0, label="paper's stated value")
    a1.set_xticks(x2, labels)
    a1.set_ylabel('Share [%]')
    a1.set_title('Normal (solid) and extreme (light) shares')
    a1.grid(axis='y', alpha=0.3)
    a1.legend(fontsize=7)
    fig.suptitle(title)
    return _save(fig, path)


def index_bars(values: Mapping[str, Mapping[str, float]], panels: Sequence[tuple[str, str]],
               path: str, *, title: str, stacked: tuple[str, str] | None = None) -> str:
    """Bars of scalar indices per case (Figs. 8 and 19).

    Parameters
    ----------
    values : mapping label -> {metric: value}
    panels : sequence of (metric, y label)
        One panel per metric; the pseudo-metric ``'stack'`` draws ``stacked`` (e.g. t1, t2)
        as a stacked bar.  NaN values are drawn as a hatched bar at the top with "n/a".
    """
    fig, ax = _figure(3.6 * len(panels), 4.0, 1, len(panels))
    labels = list(values)
    x = np.arange(len(labels))
    for k, (metric, ylabel) in enumerate(panels):
        a = ax[0][k]
        cols = [colour(lab, i) for i, lab in enumerate(labels)]
        if metric == 'stack' and stacked:
            lo = [values[lab][stacked[0]] for lab in labels]
            hi = [values[lab][stacked[1]] for lab in labels]
            a.bar(x, lo, 0.6, color=cols, edgecolor='k', lw=0.5, label=stacked[0])
            a.bar(x, hi, 0.6, bottom=lo, color=cols, alpha=0.45, edgecolor='k', lw=0.5,
                  hatch='//', label=stacked[1])
            for i in range(len(labels)):
                a.text(x[i], lo[i] / 2, f'{lo[i]:.2f}', ha='center', fontsize=7)
                a.text(x[i], lo[i] + hi[i], f'{lo[i] + hi[i]:.2f}', ha='center', va='bottom', fontsize=7)
            a.legend(fontsize=7, loc='upper right')
        else:
            vals = [values[lab][metric] for lab in labels]
            finite = [v for v in vals if v is not None and math.isfinite(v)]
            top = max(finite) * 1.15 if finite else 1.0
            for i, v in enumerate(vals):
                if v is None or not math.isfinite(v):
                    a.bar(x[i], top, 0.6, color='white', edgecolor=cols[i], hatch='xx')
                    a.text(x[i], top, 'not reached\nin the run', ha='center', va='bottom', fontsize=7)
                else:
                    a.bar(x[i], v, 0.6, color=cols[i], edgecolor='k', lw=0.5)
                    a.text(x[i], v, f'{v:.3g}', ha='center', va='bottom', fontsize=7)
        a.set_xticks(x, labels)
        a.set_ylabel(ylabel)
        a.grid(axis='y', alpha=0.3)
    fig.suptitle(title)
    return _save(fig, path)


def speed_study(speeds: Sequence[float], stats: Sequence[Mapping[str, float]], path: str, *,
                title: str, nominal: tuple[float, float] = (120.0, 180.0),
                xlabel: str = 'Speed [km/h]', range_label: str | None = None) -> str:
    """Shares of normal and extreme contact force and sigma against speed (Fig. 15).

    Also used against any swept value (``xlabel``), with ``nominal`` shaded.
    """
    fig, ax = _figure(10.0, 4.0)
    a0, a1 = ax[0]
    v = np.asarray(speeds, dtype=float)
    label = range_label or f'nominal {nominal[0]:g}-{nominal[1]:g} km/h'
    for a in (a0, a1):
        a.axvspan(nominal[0], nominal[1], color='#2ca02c', alpha=0.08, lw=0, label=label)
    a0.plot(v, [s['share_normal'] for s in stats], 'o-', color='#1f77b4', label='normal 60-80 N')
    a0.plot(v, [s['share_extreme'] for s in stats], 's-', color='#d62728', label='extreme')
    a0.set_xlabel(xlabel)
    a0.set_ylabel('Share [%]')
    a0.grid(alpha=0.3)
    a0.legend(fontsize=8)
    a1.plot(v, [s['std'] for s in stats], 'o-', color='k', label='sigma')
    a1.plot(v, [s['max'] - s['min'] for s in stats], 'd--', color='#7f7f7f', label='max - min')
    a1.set_xlabel(xlabel)
    a1.set_ylabel('Contact force [N]')
    a1.grid(alpha=0.3)
    a1.legend(fontsize=8)
    fig.suptitle(title)
    return _save(fig, path)


def damper_loops(panels: Mapping[str, Sequence[Mapping[str, Any]]], path: str, *, title: str,
                 zones: Mapping[str, float] | None = None, zoom: float | None = 2500.0,
                 ncols: int = 2) -> str:
    """Force-displacement loops (Fig. 5): F_d [kN] against stroke x [mm].

    Parameters
    ----------
    panels : mapping panel title -> sequence of {'label', 'x' [m], 'F' [N], 'colour'?, 'ls'?}
        Filled row by row, ``ncols`` per row (e.g. one row per case: amplitudes, velocities).
    zones : mapping, optional
        ``{'zone_start': m, 'end': m}``: the shielding zone b-c-d is shaded.
    zoom : float, optional
        Adds a last column repeating each row's first panel limited to +-zoom [N], where
        sections a-b and d-e-a are visible.
    """
    items = list(panels.items())
    nrows = max(1, math.ceil(len(items) / ncols))
    cols = ncols + (1 if zoom else 0)
    fig, ax = _figure(4.3 * cols, 3.2 * nrows + 0.7, nrows, cols)
    for k, (ptitle, loops) in enumerate(items):
        r, c = divmod(k, ncols)
        targets = [(ax[r][c], False)]
        if zoom and c == 0:
            targets.append((ax[r][ncols], True))
        for a, zoomed in targets:
            if zones:
                a.axvspan(zones['zone_start'] * 1e3, zones['end'] * 1e3, color='#9467bd', alpha=0.08,
                          lw=0, label=None if zoomed else 'shielding zone b-c-d')
            for i, lp in enumerate(loops):
                a.plot(np.asarray(lp['x']) * 1e3, np.asarray(lp['F']) * 1e-3, lw=1.1,
                       ls=lp.get('ls', '-'), color=lp.get('colour') or colour(lp['label'], i),
                       label=None if zoomed else lp['label'])
            a.axhline(0.0, color='k', lw=0.6)
            a.grid(alpha=0.3)
            if r == nrows - 1:
                a.set_xlabel('Stroke x [mm] (extension +)')
            if zoomed:
                a.set_ylim(-zoom * 1e-3, zoom * 1e-3)
                a.set_title(f'{ptitle.split(":")[0]}: zoom to +-{zoom * 1e-3:g} kN', fontsize=9)
            else:
                a.set_title(ptitle, fontsize=9)
                a.legend(fontsize=7, loc='upper left')
            if c == 0 and not zoomed:
                a.set_ylabel('F_d [kN] (tension +)')
    fig.suptitle(title)
    return _save(fig, path)


def force_velocity(series: Sequence[Mapping[str, Any]], path: str, *, title: str) -> str:
    """Peak force against peak velocity (EN 13802 characteristic).

    Panels: extension and compression in the working range, extension in the shielding zone
    (compression does not depend on the stroke).

    Parameters
    ----------
    series : sequence of {'label', 'region' ('working' | 'end_zone'), 'v' [m/s],
        'F_ext' [N], 'F_comp' [N], 'colour'?, 'ls'?}
    """
    fig, ax = _figure(14.0, 4.3, 1, 3)
    a0, a1, a2 = ax[0]
    for i, s in enumerate(series):
        col = s.get('colour') or colour(s['label'], i)
        ls = s.get('ls', '-')
        v = np.asarray(s['v'])
        if s.get('region', 'working') == 'working':
            a0.plot(v, np.asarray(s['F_ext']) * 1e-3, 'o', ls=ls, color=col, ms=3, label=s['label'])
            a1.plot(v, np.abs(np.asarray(s['F_comp'])), 'o', ls=ls, color=col, ms=3, label=s['label'])
        else:
            a2.plot(v, np.asarray(s['F_ext']) * 1e-3, 'o', ls=ls, color=col, ms=3, label=s['label'])
    a0.set_ylabel('Peak extension force [kN]')
    a0.set_title('Extension, working range (a-b)', fontsize=10)
    a1.set_ylabel('Peak compression force [N]')
    a1.set_title('Compression (d-e-a)', fontsize=10)
    a2.set_ylabel('Peak extension force [kN]')
    a2.set_title('Extension, shielding zone (b-c-d)', fontsize=10)
    for a in (a0, a1, a2):
        a.set_xlabel('Peak velocity [m/s]')
        a.grid(alpha=0.3)
    a0.legend(fontsize=7)
    fig.suptitle(title)
    return _save(fig, path)


def sweep_heatmap(rows: Sequence[Mapping[str, Any]], axes: Sequence[str], metric: str, path: str,
                  *, title: str = '') -> str:
    """Heat map of a metric over the first two sweep axes.

    A third axis gives one panel per value (small multiples); further axes are averaged.
    One axis gives a line plot; a Latin-hypercube sample (no common grid) a scatter plot
    coloured by the metric.

    Parameters
    ----------
    rows : sequence of table rows (``axis.<name>`` columns and the metric column)
    """
    ok = [r for r in rows if r.get('status') == 'ok']
    if not ok:
        fig, ax = _figure(6, 3, 1, 1)
        ax[0][0].text(0.5, 0.5, 'no finished case', ha='center', va='center')
        return _save(fig, path)
    cols = [f'axis.{a}' for a in axes]
    names = [f'{a} [{AXIS_UNITS[a]}]' if a in AXIS_UNITS else a for a in axes]
    if len(axes) == 1:
        fig, ax = _figure(6.5, 4.0, 1, 1)
        xs = np.array([float(r[cols[0]]) for r in ok])
        ys = np.array([float(r[metric]) for r in ok])
        o = np.argsort(xs)
        ax[0][0].plot(xs[o], ys[o], 'o-')
        ax[0][0].set_xlabel(names[0])
        ax[0][0].set_ylabel(metric)
        ax[0][0].grid(alpha=0.3)
        fig.suptitle(title)
        return _save(fig, path)
    xv = sorted({float(r[cols[0]]) for r in ok})
    yv = sorted({float(r[cols[1]]) for r in ok})
    is_grid = len(xv) * len(yv) <= len(ok) and len(xv) < len(ok) and len(yv) < len(ok)
    if not is_grid:
        fig, ax = _figure(6.8, 5.0, 1, 1)
        a = ax[0][0]
        sc = a.scatter([float(r[cols[0]]) for r in ok], [float(r[cols[1]]) for r in ok],
                       c=[float(r[metric]) for r in ok], cmap='viridis', s=40, edgecolor='k', lw=0.3)
        fig.colorbar(sc, ax=a, label=metric)
        a.set_xlabel(names[0])
        a.set_ylabel(names[1])
        a.grid(alpha=0.3)
        fig.suptitle(title or f'{metric} (sampled cases)')
        return _save(fig, path)
    third = cols[2] if len(cols) > 2 else None
    zv = sorted({float(r[third]) for r in ok}) if third else [None]
    vals = [float(r[metric]) for r in ok if math.isfinite(float(r[metric]))]
    vmin, vmax = (min(vals), max(vals)) if vals else (0.0, 1.0)
    fig, ax = _figure(4.6 * len(zv) + 1.0, 4.2, 1, len(zv))
    im = None
    for k, z in enumerate(zv):
        grid = np.full((len(yv), len(xv)), np.nan)
        count = np.zeros_like(grid)
        for r in ok:
            if third and float(r[third]) != z:
                continue
            i, j = yv.index(float(r[cols[1]])), xv.index(float(r[cols[0]]))
            v = float(r[metric])
            if math.isfinite(v):
                grid[i, j] = v if count[i, j] == 0 else grid[i, j] + v
                count[i, j] += 1
        grid = np.where(count > 0, grid / np.maximum(count, 1), np.nan)
        a = ax[0][k]
        im = a.imshow(grid, origin='lower', aspect='auto', cmap='viridis', vmin=vmin, vmax=vmax,
                      extent=(-0.5, len(xv) - 0.5, -0.5, len(yv) - 0.5))
        for i in range(len(yv)):
            for j in range(len(xv)):
                if math.isfinite(grid[i, j]):
                    a.text(j, i, f'{grid[i, j]:.3g}', ha='center', va='center', fontsize=7,
                           color='w' if grid[i, j] < 0.5 * (vmin + vmax) else 'k')
        a.set_xticks(range(len(xv)), [f'{v:g}' for v in xv], rotation=45, fontsize=7)
        a.set_yticks(range(len(yv)), [f'{v:g}' for v in yv], fontsize=7)
        a.set_xlabel(names[0])
        a.set_ylabel(names[1])
        if third:
            a.set_title(f'{names[2]} = {z:g}', fontsize=9)
    fig.colorbar(im, ax=list(ax[0]), label=metric)
    fig.suptitle(f'{title}: {metric}' if title else metric)
    return _save(fig, path)
