"""Step 8b: the figures of a damper diagnosis (PNG, matplotlib Agg).

Measured data are drawn *above* the model curves (points, high z-order); the ranking shows
each candidate's share of the explainable residual removed, clipped to a fixed range so that a
diverged fit (marked) cannot squash the others; the residual PSD is drawn against the
estimated noise floor.
"""
from __future__ import annotations

import os
from typing import Any, Mapping

import numpy as np

RANK_RANGE = (-0.5, 1.1)
"""x range of the ranking chart (share of the explainable residual removed)."""


def damper_figures(out: str, sig: Any, F_nom: np.ndarray, F_ref: np.ndarray, F_ext: np.ndarray,
                   held: np.ndarray, result: Mapping[str, Any], z0: float,
                   floor_ms: float) -> list[str]:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from panto_ros.diagnosis.damper import welch
    t = sig.t
    n = t.size
    step = max(1, n // 20000)
    sl = slice(None, None, step)
    causes = result['causes']
    lab_ext = f"final model ({' + '.join(causes)})" if causes else 'final model (baseline)'
    if result['baseline_refit']['law_differs']:
        lab_ext += ', baseline form refitted'
    meas = dict(color='k', s=2, zorder=5, label='measured', linewidths=0)
    paths = []
    r_ref = sig.F - F_ref
    dt = float(np.median(np.diff(t)))
    w = int(round(2.0 / dt))
    score = np.convolve(np.where(held, r_ref ** 2, 0.0), np.ones(min(w, n)), mode='same')
    c = int(np.argmax(score))
    z = slice(max(0, c - w // 2), min(n, c + w // 2))
    fig, ax = plt.subplots(3, 1, figsize=(11, 10))
    ax[0].plot(t[sl], F_nom[sl], lw=0.7, label='baseline (nominal)', zorder=2)
    ax[0].plot(t[sl], F_ext[sl], lw=0.7, label=lab_ext, zorder=3)
    ax[0].scatter(t[sl][::4], sig.F[sl][::4], **{**meas, 's': 1})
    ax[0].set(xlabel='t [s]', ylabel='F [N]', title='damper force: measured vs simulated')
    ax[0].legend(loc='upper right', fontsize=8)
    ax[1].plot(t[z], F_nom[z], lw=1.0, label='baseline (nominal)', zorder=2)
    ax[1].plot(t[z], F_ref[z], lw=1.0, ls='--', label='baseline (refitted)', zorder=2)
    ax[1].plot(t[z], F_ext[z], lw=1.0, label=lab_ext, zorder=3)
    ax[1].scatter(t[z], sig.F[z], **meas)
    ax[1].set(xlabel='t [s]', ylabel='F [N]', title='zoom: largest held-out baseline residual')
    ax[1].legend(loc='upper right', fontsize=8)
    ax[2].plot(sig.x[z] * 1e3, F_ref[z], lw=1.0, ls='--', label='baseline (refitted)', zorder=2)
    ax[2].plot(sig.x[z] * 1e3, F_ext[z], lw=1.0, label=lab_ext, zorder=3)
    ax[2].scatter(sig.x[z] * 1e3, sig.F[z], **meas)
    if sig.x[z].min() - 0.002 < z0 < sig.x[z].max() + 0.002:
        ax[2].axvline(z0 * 1e3, color='k', lw=0.5, ls=':', label='start of b-c-d')
    ax[2].set(xlabel='x [mm]', ylabel='F [N]', title='F-x loops (zoom)')
    ax[2].legend(loc='upper left', fontsize=8)
    fig.tight_layout()
    paths.append(os.path.join(out, 'overlay.png'))
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)
    # residuals before and after, with the noise floor band
    fl = float(np.sqrt(floor_ms))
    fig, ax = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
    for a, rr, lab in ((ax[0], r_ref, 'before: refitted baseline'), (ax[1], sig.F - F_ext, f'after: {lab_ext}')):
        a.plot(t[sl], rr[sl], lw=0.5, zorder=2)
        a.plot(t[held][::step], rr[held][::step], '.', ms=0.8, color='C3', label='held-out', zorder=3)
        a.axhspan(-2 * fl, 2 * fl, color='C2', alpha=0.2, label='+-2 x noise floor', zorder=1)
        a.set(ylabel='measured - model [N]', title=f'residual {lab}')
        a.legend(loc='upper right', fontsize=8)
    ax[1].set_xlabel('t [s]')
    fig.tight_layout()
    paths.append(os.path.join(out, 'residuals.png'))
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)
    # residual PSD against the noise floor
    f, p0 = welch(sig, r_ref)
    _, p1 = welch(sig, sig.F - F_ext)
    fs = 1.0 / dt
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.semilogy(f, p0, label='before (refitted baseline)')
    ax.semilogy(f, p1, label=f'after ({lab_ext})')
    ax.axhline(2.0 * floor_ms / fs, color='k', ls='--', lw=1, label='estimated noise floor')
    ax.set(xlabel='f [Hz]', ylabel='PSD [N^2/Hz]', xlim=(0, min(60.0, f[-1])),
           title='residual power spectral density (Welch) vs noise floor')
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(os.path.join(out, 'psd.png'))
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)
    # force-velocity: measured above
    fig, ax = plt.subplots(figsize=(8, 5))
    ax.plot(sig.v[sl], F_nom[sl], '.', ms=1, label='baseline (nominal)', zorder=2)
    ax.plot(sig.v[sl], F_ext[sl], '.', ms=1, label=lab_ext, zorder=3)
    ax.scatter(sig.v[sl][::2], sig.F[sl][::2], **{**meas, 's': 1})
    ax.set(xlabel='xdot [m/s]', ylabel='F [N]', title='force-velocity characteristic')
    ax.legend(markerscale=8, fontsize=8)
    fig.tight_layout()
    paths.append(os.path.join(out, 'force_velocity.png'))
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)
    # ranking: share of the explainable residual removed (first round), clipped; diverged marked
    rows = [(r['name'], r.get('share_of_explainable'), r.get('diverged', False), r.get('selected', False))
            for r in result['ranking'] if r['status'] == 'fitted']
    rows += [(r['name'], r.get('share_of_explainable'), r['diverged'], r['selected'])
             for r in result['baseline_refit']['form_candidates']]
    fig, ax = plt.subplots(figsize=(8, 0.45 * max(len(rows), 4) + 1.5))
    lo, hi = RANK_RANGE
    for i, (name, share, div, chosen) in enumerate(rows):
        s = 0.0 if share is None else float(share)
        sc = min(max(s, lo), hi)
        col = 'C2' if chosen else ('C7' if not div else 'C3')
        ax.barh(i, sc, color=col, hatch='//' if div else None)
        txt = 'diverged' if div else (f'{100 * s:.0f} %' + (' (clipped)' if sc != s else ''))
        ax.text(max(sc, 0) + 0.02, i, txt, va='center', fontsize=8)
    ax.set_yticks(range(len(rows)), [r[0] for r in rows])
    ax.axvline(result['significance_rule']['min_share_of_explainable'], color='C3', ls=':', lw=1,
               label='practical-size threshold')
    ax.set(xlim=(lo, hi + 0.25), xlabel='share of the explainable residual removed (held out, first round)',
           title='candidates (green: selected; red hatched: diverged)')
    ax.legend(fontsize=8, loc='lower right')
    fig.tight_layout()
    paths.append(os.path.join(out, 'ranking.png'))
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)
    return paths
