#!/usr/bin/env python3
"""Accuracy of ``panto diagnose --level damper`` on data the project's model did not write.

The records come from ``test/_indep_damper.py``, an independent generator (own laws, effects and
integrator; imports nothing from panto_ros.model or panto_ros.analysis.synth): compression laws
constant / tanh / min with transitions 1-60 mm/s, C0 and F_const +-25 % around Case 2, an
extension exponent 0.85-1.15 in a third of the records, EN 13802-style sine blocks, multisines
or band-limited random motion with strokes into the shielding zone, noise 1-3x, with and
without xdot, effect sizes 0.5-2x typical, two effects at once, and two effects outside the
candidate list (dead band, velocity-squared).

Scores (one JSON object on the last line):

* ``detection`` -- per effect and overall: single-effect records whose ``cause`` is the effect;
  two-effect records whose ``causes`` hold both (``pairs_both_found``) or at least one, and
  both among the pairs whose effects the record can show (``pairs_both_found_resolvable``:
  each effect's own force at least :data:`RESOLVABLE_SNR` noise sigmas RMS);
* ``false_alarm_rate`` -- effect-free records (law and parameter mismatch only) in which any
  effect is named; ``unexplained_on_clean`` those reported ``unexplained``;
  ``law_differs_on_clean`` those reported as a baseline-law difference;
* ``out_of_list`` -- share reported ``unexplained`` (or ambiguous), share given a confident
  wrong name;
* ``sizes_within_25pct`` -- of the found in-list effects, the share whose size is within 25 %;
* ``seconds_per_diagnosis`` -- of these records, and of a 60 s record (``--long``).

Usage: python benchmarks/diagnose_accuracy.py [--n 150] [--duration 20] [--seed 2026] [--long 3]
       [--only none,single,two,out] [--rows rows.json] [--summarise rows.json]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..'))
sys.path.insert(0, os.path.join(HERE, '..', 'test'))

import numpy as np  # noqa: E402

import _indep_damper as gen  # noqa: E402
from panto_ros.analysis.recording import damper_recording  # noqa: E402
from panto_ros.diagnosis.damper import diagnose_damper  # noqa: E402

RESOLVABLE_SNR = 1.0
"""A pair counts as resolvable when each effect's own force has an RMS of at least this many
force-noise sigmas (a choice: one sigma) (:func:`signal_to_noise`; e.g. a 20 kg oil column under a 0.4 Hz block and
two strokes adds 1.4-1.7 N RMS against 3.5-8.8 N of noise: 0.2-0.4)."""
GOALS = {'named_right': 0.95, 'false_alarms': 0, 'sizes_within_25pct': 0.90,
         'seconds_per_60s_record': 10.0}


def plan(n: int) -> list[str]:
    """Kinds of the n records: about 27 % effect-free, 40 % single in-list, 17 % pairs, 16 % out-of-list."""
    k_none = round(0.27 * n)
    k_pair = round(0.17 * n)
    k_out = round(0.16 * n)
    k_single = n - k_none - k_pair - k_out
    kinds = ['none'] * k_none + ['two'] * k_pair
    kinds += [gen.OUT_OF_LIST[i % 2] for i in range(k_out)]
    kinds += [gen.IN_LIST[i % len(gen.IN_LIST)] for i in range(k_single)]
    return kinds


def size_of(name: str, d: dict) -> float | None:
    s = d['sizes'].get(name)
    return None if s is None else s['value']


def run_one(kind: str, rng: np.random.Generator | None, duration: float,
            case: tuple[dict, dict] | None = None) -> dict:
    eff, kw = case if case is not None else gen.draw_case(rng, kind, duration)
    r = gen.generate(eff, **kw)
    rec = damper_recording(r.t, r.x, r.force, r.xdot)
    t0 = time.perf_counter()
    d = diagnose_damper(rec, None, figures=False)
    dt = time.perf_counter() - t0
    out = {'kind': kind, 'effects': eff, 'cause': d['cause'], 'causes': d['causes'],
           'ambiguous': [a['pair'] for a in d['ambiguous']],
           'law_differs': d['baseline_refit']['law_differs'], 'seconds': dt,
           'family': kw['family'], 'excitation': kw['excitation'], 'xdot': kw['with_xdot'],
           'noise': kw['noise'], 'seed': kw['seed'], 'sizes': {}}
    for e, true in eff.items():
        if e in gen.IN_LIST:
            got = size_of(e, d)
            out['sizes'][e] = [true, got]
    out['snr'] = signal_to_noise(eff, kw, r.force)
    return out


def signal_to_noise(eff: dict, kw: dict, force: np.ndarray) -> dict:
    """Per in-list effect: RMS of the force it adds (the record minus the same record generated
    without it -- same seed, so the same motion and noise) over the force noise sigma.  The
    truth of whether the record can show the effect at all, from the generator alone."""
    out = {}
    sigma = gen.NOISE['force'][0] * kw['noise']
    for e in eff:
        if e in gen.IN_LIST:
            rest = {k: v for k, v in eff.items() if k != e}
            dF = force - gen.generate(rest, **kw).force
            out[e] = float(np.sqrt(np.mean(dF * dF)) / sigma)
    return out


def score(rows: list[dict]) -> dict:
    per = {e: [] for e in gen.IN_LIST}
    pair_both, pair_one, pair_res = [], [], []
    clean_named, clean_unexp, clean_law = [], [], []
    out_ok, out_wrong = [], []
    sizes = []
    for r in rows:
        named = [c for c in r['causes'] if c in gen.IN_LIST]
        amb = {n for p in r['ambiguous'] for n in p}
        if r['kind'] == 'none':
            clean_named.append(bool(named))
            clean_unexp.append('unexplained' in r['causes'])
            clean_law.append(r['law_differs'])
        elif r['kind'] == 'two':
            want = set(r['effects'])
            pair_both.append(want <= set(named))
            pair_one.append(bool(want & set(named)))
            snr = r.get('snr') or {}
            if snr and min(snr.values()) >= RESOLVABLE_SNR:
                pair_res.append(want <= set(named))
        elif r['kind'] in gen.OUT_OF_LIST:
            ok = r['cause'] == 'unexplained' or bool(amb)
            out_ok.append(ok)
            out_wrong.append(not ok and r['cause'] in gen.IN_LIST)
        else:
            per[r['kind']].append(r['cause'] == r['kind'])
        for e, (true, got) in r['sizes'].items():
            if got is not None:
                sizes.append(abs(got - true) <= 0.25 * abs(true))
    mean = lambda v: (sum(v) / len(v)) if v else None  # noqa: E731
    singles = [x for v in per.values() for x in v]
    secs = [r['seconds'] for r in rows]
    return {
        'records': len(rows),
        'detection': {**{e: mean(v) for e, v in per.items()}, 'single_overall': mean(singles),
                      'pairs_both_found': mean(pair_both), 'pairs_at_least_one': mean(pair_one),
                      'pairs_both_found_resolvable': mean(pair_res),
                      'overall': mean(singles + pair_both)},
        'counts': {'single': len(singles), 'pairs': len(pair_both),
                   'pairs_resolvable': len(pair_res), 'clean': len(clean_named),
                   'out_of_list': len(out_ok), 'sizes': len(sizes)},
        'false_alarm_rate': mean(clean_named), 'false_alarms': int(sum(clean_named)),
        'unexplained_on_clean': mean(clean_unexp), 'law_differs_on_clean': mean(clean_law),
        'out_of_list_unexplained_or_ambiguous': mean(out_ok),
        'out_of_list_confident_wrong_name': mean(out_wrong),
        'sizes_within_25pct': mean(sizes),
        'seconds_per_diagnosis': {'mean': statistics.mean(secs), 'max': max(secs)},
    }


def _write_rows(path: str, rows: list[dict]) -> None:
    tmp = path + '.tmp'
    with open(tmp, 'w', encoding='utf-8') as fh:
        json.dump(rows, fh, indent=1, default=float)
    os.replace(tmp, path)


def summarise(path: str) -> dict:
    """The scores of the rows written by an earlier (possibly stopped) run."""
    with open(path, encoding='utf-8') as fh:
        return score(json.load(fh))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--n', type=int, default=150)
    ap.add_argument('--duration', type=float, default=20.0)
    ap.add_argument('--seed', type=int, default=2026)
    ap.add_argument('--long', type=int, default=3, help='60 s records timed (0: none)')
    ap.add_argument('--rows', default=None, help='write every record\'s result to this JSON file')
    ap.add_argument('--only', default=None,
                    help='comma-separated kinds to run (none, two, single, out, or effect names); '
                         'every record is still drawn, so a record is the same as in the full run')
    ap.add_argument('--summarise', default=None, metavar='ROWS',
                    help='print the scores of the rows file of an earlier run (nothing is run)')
    a = ap.parse_args()
    if a.summarise:
        print(json.dumps(summarise(a.summarise)))
        return
    rng = np.random.default_rng(a.seed)
    rows = []
    kinds = plan(a.n)
    cases = [gen.draw_case(rng, kind, a.duration) for kind in kinds]
    want = None if a.only is None else set(a.only.split(','))

    def wanted(kind: str) -> bool:
        if want is None or kind in want:
            return True
        group = ('single' if kind in gen.IN_LIST else 'out' if kind in gen.OUT_OF_LIST else kind)
        return group in want
    for i, kind in enumerate(kinds):
        if not wanted(kind):
            continue
        r = run_one(kind, None, a.duration, cases[i])
        r['index'] = i + 1
        rows.append(r)
        print(f"{i + 1:3d}/{len(kinds)} {kind:18s} -> {r['cause']:18s} {r['causes']} "
              f"law_differs={r['law_differs']} {r['seconds']:.1f}s", file=sys.stderr, flush=True)
        if a.rows:    # after every record: a run stopped for host time keeps what it measured
            _write_rows(a.rows, rows)
    res = score(rows)
    longs = []
    for j in range(a.long):
        kind = ('none', 'coulomb_friction', 'series_compliance')[j % 3]
        longs.append(run_one(kind, rng, 60.0)['seconds'])
    if longs:
        res['seconds_per_60s_record'] = {'mean': statistics.mean(longs), 'max': max(longs),
                                         'n': len(longs)}
    res['goals'] = GOALS
    res['pantograph_sets'] = 'see benchmarks/diagnose_accuracy_pantograph.py (24 sets of test/_indep_pantograph.py)'
    if a.rows:
        _write_rows(a.rows, rows)
    print(json.dumps(res, default=lambda o: None if isinstance(o, float) and math.isnan(o) else o))


if __name__ == '__main__':
    main()
