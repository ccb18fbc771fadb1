"""Step 5: when does a candidate improve a model -- the noise-aware test, and forward selection.

A candidate (a baseline form or an effect) is *accepted* over the current model when all hold:

1. **Likelihood ratio / BIC on the effective sample size**: on the training samples,
   ``dBIC = n_eff ln(RSS_ref / RSS_cand) - dk ln(n_eff) >= MIN_DELTA_BIC`` (10: "very strong"
   on the Kass-Raftery scale), ``n_eff`` the AR(1) effective size of the candidate's residual
   (:func:`panto_ros.analysis.fitting.effective_n`; the reference's would still hold the misfit
   under test, and its correlation would make every test fail);
2. **practical size against the explainable residual**: on the held-out samples the mean
   square drops by at least ``MIN_SHARE`` of the *explainable* residual of the reference
   (its mean square minus the noise floor of :mod:`.noise`) and by at least ``MIN_FLOOR`` of
   the noise floor -- a candidate that only nibbles at a large misfit is not a cause.  The
   drop counted is the one beyond the fall of the candidate's own floor when the level sets
   it (``Score.floor_ms``; the damper level does for the series spring, the one candidate
   that filters the whole force path): the floor holds the input noise that a model passes
   into its prediction (rate noise through a sharp relief knee), and a model that passes
   less -- a series spring low-passes the knee -- lowers its mean square by that alone;
3. the size parameter is at least ``MIN_Z`` standard errors from its no-effect value.

Forward selection (:func:`forward`) adds, round after round, the accepted candidate with the
largest held-out drop, refitting everything jointly, until none is accepted.  After every
round that leaves two or more picks, a **backward step** re-tests each earlier pick against
the current model without it (the same test, the reduced model as reference): a pick that a
later one made redundant (a spurious delay that stood in for a large series compliance) is
dropped, weakest first.  The *contribution* of each final pick is the held-out mean-square
rise when it alone is removed and the rest refitted (leave-one-out), which orders ``causes``.

Two candidates explain the same residual -- an *ambiguous* pair, reported with the excitation
that would separate them -- when either

* both were accepted in a round, with drops within ``AMBIGUOUS_RATIO``, and the loser is no
  longer accepted once the winner is in; or
* (**swap check**, :func:`swap_ambiguity`) the final model with a pick *replaced* by another
  candidate loses less than ``SWAP_SHARE`` of that pick's contribution on the held-out
  samples and its training BIC is within ``SWAP_DBIC`` of the final model's: the data cannot
  tell them apart, and no confident name is given.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

MIN_DELTA_BIC = 10.0
MIN_SHARE = 0.25
MIN_FLOOR = 0.10
MIN_Z = 3.0
AMBIGUOUS_RATIO = 0.6
MAX_ROUNDS = 5
SWAP_SHARE = 0.15
"""A swap that keeps >= 85 % of a pick's held-out contribution is as good as the pick."""
SWAP_DBIC = 10.0
"""... and whose training BIC is within this of the final model's (the acceptance bar)."""
SWAP_MIN_FIRST = 0.5
"""Swap partners tried: candidates whose first-round drop was >= this share of the pick's."""
PROMISING_DBIC = -math.inf
"""A candidate is refitted in the next round only if its BIC improvement exceeded this
(-inf: always; a large misfit can mask an effect completely in the first round)."""

SEPARATING = {
    frozenset({'sensor_delay', 'series_compliance'}):
        'sine blocks at higher frequency (10-20 Hz, small amplitude): a delay shifts the phase '
        'in proportion to frequency at any force level, a series spring only where the force '
        'changes fast, and its lag saturates with the damper slope',
    frozenset({'fluid_inertia', 'series_compliance'}):
        'high-frequency sines at constant peak velocity: inertia force grows with f, the spring '
        'lag with the force rate',
    frozenset({'fluid_inertia', 'sensor_delay'}):
        'sines at two frequencies with the same peak velocity: inertia is in phase with xddot, '
        'a delay with Fdot',
    **{frozenset({'coulomb_friction', form}):
       'very slow strokes (1-5 mm/s) in both directions: friction is symmetric, a relief-valve '
       'knee acts in compression only' for form in ('form:tanh', 'form:min')},
    frozenset({'gas_spring', 'coulomb_friction'}):
        'a slow full-stroke ramp with a hold: a gas force stays at rest, friction vanishes',
}
DEFAULT_SEPARATING = ('blocks that excite the two candidates differently: vary frequency at '
                      'constant peak velocity, and add slow strokes in both directions')


@dataclass
class Score:
    """A fitted candidate against its reference model."""

    name: str
    model: Any
    fit: Any
    rss_train: float
    ms_held: float
    k: int
    z: float
    diverged: bool = False
    carries: str = ''
    """A form the candidate's fit chose for itself (the series spring fitted with the
    compression family free, :data:`panto_ros.diagnosis.damper.SPRING_FAMILY_FREE`): its
    held-out drop includes that form's, so it is no rival of a form that wins the round."""
    floor_ms: float | None = None
    """The candidate's own held-out noise floor [N^2] (None: not known; the test then takes
    the whole drop as structure)."""


def test(ref: Score, cand: Score, n_eff: float, floor_ms: float) -> dict[str, Any]:
    """Apply the rule of the module docstring; returns the numbers and the verdict."""
    dk = max(cand.k - ref.k, 1)
    ratio = ref.rss_train / cand.rss_train if cand.rss_train > 0 else math.inf
    lr = n_eff * math.log(ratio) if ratio > 0 else -math.inf
    dbic = lr - dk * math.log(max(n_eff, 2.0))
    explainable = max(ref.ms_held - floor_ms, 0.0)
    drop = ref.ms_held - cand.ms_held
    # a model that passes less input noise into its prediction lowers its held-out mean
    # square by that alone: only the drop beyond the fall of its own floor is structure
    quieter = max(floor_ms - cand.floor_ms, 0.0) if cand.floor_ms is not None else 0.0
    drop_s = drop - quieter
    need = max(MIN_SHARE * explainable, MIN_FLOOR * floor_ms)
    fails = []
    if cand.diverged:
        fails.append('fit diverged')
    if not dbic >= MIN_DELTA_BIC:
        fails.append(f'BIC improvement {dbic:.1f} < {MIN_DELTA_BIC:g}')
    if not drop_s >= need:
        share = drop_s / explainable if explainable > 0 else math.nan
        fails.append(f'held-out drop {drop_s:.3g} N^2 = {100 * share:.0f} % of the explainable '
                     f'{explainable:.3g} N^2 (need {100 * MIN_SHARE:.0f} % and '
                     f'{100 * MIN_FLOOR:.0f} % of the floor)'
                     + (f' after {quieter:.3g} N^2 that are only less noise through the model'
                        if quieter > 0.0 else ''))
    if not cand.z >= MIN_Z:
        fails.append(f'size {cand.z:.1f} standard errors from its no-effect value < {MIN_Z:g}')
    ok = not fails
    reason = ('; '.join(fails) if fails else
              f'BIC improvement {dbic:.1f}, held-out drop {100 * drop_s / explainable if explainable > 0 else math.inf:.0f} % '
              f'of the explainable residual, size {cand.z:.1f} standard errors from its no-effect '
              'value')
    return {'accepted': ok, 'reason': reason, 'delta_bic_improvement': dbic, 'lr': lr,
            'held_drop_N2': drop, 'explainable_N2': explainable, 'noise_drop_N2': quieter,
            'share_of_explainable': drop_s / explainable if explainable > 0 else None,
            'z_size': cand.z}


def _pair(a: str, b: str, da: float, db: float, ba: float, bb: float, how: str) -> dict[str, Any]:
    return {'pair': [a, b], 'held_drop_N2': [da, db], 'delta_bic_improvement': [ba, bb],
            'check': how,
            'separating_excitation': SEPARATING.get(frozenset({a, b}), DEFAULT_SEPARATING)}


def backward(current: Score, chosen: list[dict[str, Any]],
             fit_without: Callable[[Score, str], Score],
             n_eff_of: Callable[[Score], float], floor_of: Callable[[Score], float],
             protect: str | None = None, keep: Callable[[str], bool] | None = None
             ) -> tuple[Score, list[dict[str, Any]], list[dict[str, Any]]]:
    """Backward elimination: refit ``current`` without each pick (but ``protect``, the one
    that just entered), test the full model against that reduced one; drop the weakest pick
    that fails, repeat.  Returns the new current model, the kept picks (each with
    ``contribution_N2``, its leave-one-out held-out drop) and the dropped ones."""
    dropped: list[dict[str, Any]] = []
    while True:
        if len(chosen) < 2 and protect is not None:
            return current, chosen, dropped
        tests = []
        for c in chosen:
            if c['name'] == protect:
                continue
            red = fit_without(current, c['name'])
            ne = current.fit.n_eff if current.fit is not None else n_eff_of(current)
            t = test(red, current, ne, floor_of(red))
            tests.append((c, red, t))
            c['contribution_N2'] = red.ms_held - current.ms_held
            c['retest'] = t['reason']
        # a baseline form is never dropped for effects: effects that together imitate a
        # law form (friction plus a gas preload standing in for a sharp relief valve) are
        # the failure this hierarchy exists to prevent; ``keep`` says which picks stay
        fails = [q for q in tests if not q[1].diverged and not q[2]['accepted']
                 and not (keep is not None and keep(q[0]['name']))]
        if not fails or len(chosen) < 2:
            return current, chosen, dropped
        c, red, t = min(fails, key=lambda q: q[2]['delta_bic_improvement'])
        c['dropped'] = 'dropped on re-test: ' + t['reason']
        dropped.append(c)
        chosen = [q for q in chosen if q is not c]
        current = red


def swap_ambiguity(final: Score, chosen: list[dict[str, Any]], first: dict[str, dict[str, Any]],
                   fit_swap: Callable[[Score, str, str], Score | None],
                   n_eff_of: Callable[[Score], float],
                   exclusive: Callable[[str, list[str]], bool]) -> list[dict[str, Any]]:
    """The swap check of the module docstring; ``first`` maps names to first-round rows,
    ``fit_swap(final, pick, other)`` refits the final model with ``pick`` replaced by
    ``other`` (None: not possible)."""
    out = []
    names = [c['name'] for c in chosen]
    for c in chosen:
        if c['name'].startswith('form:'):
            continue
        contrib = c.get('contribution_N2', c['held_drop_N2'])
        f0 = first.get(c['name'], {}).get('held_drop_N2', contrib)
        if not contrib > 0.0:
            continue
        for o, row in first.items():
            if o in names or row['score'].diverged or not row['held_drop_N2'] >= SWAP_MIN_FIRST * f0:
                continue
            rest = [n for n in names if n != c['name']]
            if exclusive(o, rest):
                continue
            sw = fit_swap(final, c['name'], o)
            if sw is None or sw.diverged:
                continue
            loss = sw.ms_held - final.ms_held
            ne = final.fit.n_eff if final.fit is not None else n_eff_of(final)
            dk = final.k - sw.k
            dbic = (ne * math.log(sw.rss_train / final.rss_train)
                    - dk * math.log(max(ne, 2.0))) if final.rss_train > 0 else math.inf
            if loss <= SWAP_SHARE * contrib and dbic <= SWAP_DBIC:
                out.append(_pair(c['name'], o, contrib, contrib - loss,
                                 c['delta_bic_improvement'], c['delta_bic_improvement'] - dbic,
                                 f'swap: {o} in place of {c["name"]} loses {100 * loss / contrib:.0f} % '
                                 f'of its held-out contribution, BIC {dbic:+.1f}'))
    return out


def forward(ref: Score, candidates: list[str], fit_one: Callable[[Score, str], Score | None],
            n_eff_of: Callable[[Score], float], floor_of: Callable[[Score], float],
            exclusive: Callable[[str, list[str]], bool],
            progress: Callable[[str], None] | None = None,
            fit_without: Callable[[Score, str], Score] | None = None,
            fit_swap: Callable[[Score, str, str], Score | None] | None = None,
            priority: Callable[[str], int] | None = None,
            keep: Callable[[str], bool] | None = None) -> dict[str, Any]:
    """Forward selection over ``candidates`` (names); ``fit_one(current, name)`` fits the
    current model plus ``name`` (None: not applicable); ``exclusive(name, chosen)`` says whether
    ``name`` can no longer be added; ``floor_of(current)`` is the held-out noise floor [N^2] of
    the current model (a sharp valve knee turns rate noise into force noise: the floor belongs
    to the model).  ``priority(name)`` (default 0 for all) orders the kinds of candidate: in a
    round, an accepted candidate of the lowest priority present is picked before any other
    (the damper level gives its baseline forms 0 and its effects 1: baseline structure before
    effects, so an effect never soaks up a law-form misfit that a form explains; the effects
    are then tested on the refitted form); ``keep(name)`` true: the backward step never drops
    that pick (the damper level: its forms)."""
    prio = priority or (lambda n: 0)
    chosen: list[dict[str, Any]] = []
    rounds: list[list[dict[str, Any]]] = []
    ambiguous: list[dict[str, Any]] = []
    current = ref
    pending: list[tuple[dict[str, Any], dict[str, Any]]] = []
    dropped: list[dict[str, Any]] = []
    promising = set(candidates)
    for _ in range(MAX_ROUNDS):
        n_eff = n_eff_of(current)
        floor_ms = floor_of(current)
        rows = []
        for name in candidates:
            if name in [c['name'] for c in chosen] or exclusive(name, [c['name'] for c in chosen]) \
                    or name not in promising:
                continue
            if progress:
                progress(name)
            sc = fit_one(current, name)
            if sc is None:
                continue
            # effective sample size of the *candidate's* residual: the reference residual still
            # holds the misfit under test, whose correlation would shrink n_eff to nothing
            ne = sc.fit.n_eff if sc.fit is not None else n_eff
            row = {'name': name, 'score': sc, 'n_eff': ne, **test(current, sc, ne, floor_ms)}
            rows.append(row)
        rounds.append(rows)
        # later rounds refit only what improved the BIC at all in this one (a candidate that a
        # chosen one masked improves it a little already; one that fits nothing never will)
        promising = {r['name'] for r in rows if r['delta_bic_improvement'] > PROMISING_DBIC}
        # candidates close to the previous winner that are no longer accepted: ambiguous
        for win, other in pending:
            again = next((r for r in rows if r['name'] == other['name']), None)
            if again is not None and not again['accepted']:
                ambiguous.append(_pair(win['name'], other['name'], win['held_drop_N2'],
                                       other['held_drop_N2'], win['delta_bic_improvement'],
                                       other['delta_bic_improvement'],
                                       'both accepted in one round; the second no longer once '
                                       'the first is in'))
        pending = []
        ok = [r for r in rows if r['accepted']]
        if not ok:
            break
        top = min(prio(r['name']) for r in ok)
        best = max((r for r in ok if prio(r['name']) == top), key=lambda r: r['held_drop_N2'])
        for r in ok:
            if r is not best and r['held_drop_N2'] >= AMBIGUOUS_RATIO * best['held_drop_N2'] \
                    and not (r['score'].carries and best['name'].startswith('form:')):
                pending.append((best, r))
        chosen.append(best)
        current = best['score']
        if fit_without is not None and len(chosen) >= 2:
            current, chosen, gone = backward(current, chosen, fit_without, n_eff_of, floor_of,
                                             protect=best['name'], keep=keep)
            dropped += gone
            if gone:   # a dropped pick may come back later only if the data still ask for it
                promising |= {g['name'] for g in gone}
    if fit_without is not None and chosen:
        current, chosen, gone = backward(current, chosen, fit_without, n_eff_of, floor_of,
                                         keep=keep)
        dropped += gone
    if fit_swap is not None and chosen and rounds:
        first = {r['name']: r for r in rounds[0]}
        seen = {frozenset(a['pair']) for a in ambiguous}
        for a in swap_ambiguity(current, chosen, first, fit_swap, n_eff_of, exclusive):
            if frozenset(a['pair']) not in seen:
                ambiguous.append(a)
                seen.add(frozenset(a['pair']))
    return {'chosen': chosen, 'rounds': rounds, 'ambiguous': ambiguous, 'final': current,
            'dropped': dropped}


def held_ms(r: np.ndarray, held: np.ndarray) -> float:
    """Mean square [N^2] of a residual over the held-out samples."""
    return float(np.mean(r[held] ** 2))
