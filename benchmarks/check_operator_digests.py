"""Digests of every Bellman operator's outputs (ours and the Haesaert–Soudjani baseline), bit for bit.

The companion of ``check_paper_digests.py`` (which digests the sound certificate of the paper
experiments): this one covers what that does not — the paper operator, policy evaluation, the
Haesaert–Soudjani operator of :mod:`repro.baselines.haesaert` on the comparison system of Section 6.4
and on small random systems (several DFA shapes, φ's letter leading to F, a trap or a live state,
several ŵ), and the numbers of the ``compare_haesaert`` task.  Only public functions are used, so the
same file runs on any commit::

    PYTHONPATH=<before>/src python benchmarks/check_operator_digests.py --out before.json
    python benchmarks/check_operator_digests.py --out after.json
    python benchmarks/check_operator_digests.py --compare before.json after.json
"""

from __future__ import annotations

import argparse
import hashlib
import json

import numpy as np

from _digests import array_digest, compare, emit


def _haesaert(res) -> dict:
    return {f: array_digest(getattr(res, f)) for f in ("V", "V_phi", "S", "S_all", "policy")}


def _ours(res) -> dict:
    out = {f: array_digest(getattr(res, f)) for f in ("V", "V_phi", "policy")}
    if res.adversary is not None:
        out["adversary"] = array_digest(res.adversary)
    return out


def _spec(name: str, accepting: list[str], sink: str, transitions: dict, labels: dict, states: list[str],
          horizon: int):
    from repro.spec.automata import Spec
    return Spec.from_config(dict(name=name, problem="satisfaction", horizon=horizon, states=states,
                                 initial=states[0], accepting=accepting, labels=labels, sink_letter=sink,
                                 transitions=transitions))


def _specs(horizon: int) -> dict:
    """Reach-avoid (φ → trap), two-stage (4 states), φ → F, and φ → a live state."""
    ra_labels = {"p1": ["[-0.6, -0.1)", "(0.1, 0.6]"], "p2": "[-0.1, 0.1]", "p3": "else"}
    return {
        "reach_avoid": _spec("reach", ["q1"], "p3", {"q0": {"p1": "q0", "p2": "q1", "p3": "q2"}, "q1": "q1",
                                                      "q2": "q2"}, ra_labels, ["q0", "q1", "q2"], horizon),
        "two_stage": _spec("two_stage", ["q2"], "d",
                           {"q0": {"a": "q1", "b": "q0", "c": "q0", "d": "q3"},
                            "q1": {"a": "q1", "b": "q2", "c": "q1", "d": "q3"}, "q2": "q2", "q3": "q3"},
                           {"a": "(0.2, 0.8]", "b": "[-0.8, -0.2)", "c": "[-0.2, 0.2]", "d": "else"},
                           ["q0", "q1", "q2", "q3"], horizon),
        "phi_to_F": _spec("phi_to_F", ["q1"], "p3", {"q0": {"p1": "q0", "p2": "q0", "p3": "q1"}, "q1": "q1"},
                          ra_labels, ["q0", "q1"], horizon),
        "phi_to_live": _spec("phi_to_live", ["q2"], "p3",
                             {"q0": {"p1": "q0", "p2": "q2", "p3": "q1"},
                              "q1": {"p1": "q1", "p2": "q2", "p3": "q0"}, "q2": "q2"},
                             ra_labels, ["q0", "q1", "q2"], horizon),
    }


def _random_abstraction(seed: int, s: int, n_w: int):
    from repro.core.abstraction import Abstraction, UniformGrid, input_points
    from repro.core.models import Box, Game
    rng = np.random.default_rng(seed)
    game = Game(A=rng.normal(size=(s, s)) * 0.5, B=rng.normal(size=(s, 1)) * 0.6, C=np.eye(1, s),
                D=rng.normal(size=(s, 1)) * 0.2 if n_w > 1 else np.zeros((s, 1)), E=np.zeros(s), F=np.zeros(s),
                R=np.diag(rng.uniform(0.08, 0.3, size=s)), U=Box([-1.0], [1.0]),
                W=Box([-0.5], [0.5]) if n_w > 1 else Box([0.0], [0.0]), name=f"random{s}")
    grid = UniformGrid(Box(-np.ones(s), np.ones(s)), {1: [0.1], 2: [0.2, 0.25]}[s])
    w_hat = input_points(Box([-0.5], [0.5]), 1.0 / n_w, "w") if n_w > 1 else np.zeros((1, 1))
    return Abstraction(game, grid, input_points(Box([-1.0], [1.0]), 0.25, "u"), w_hat)


def random_systems() -> dict:
    from repro.baselines import haesaert_operator
    from repro.core.synthesis import synthesize
    out = {}
    for seed, s, n_w in [(3, 1, 1), (5, 2, 1), (7, 1, 3), (11, 2, 2)]:
        ab = _random_abstraction(seed, s, n_w)
        rng = np.random.default_rng(seed)
        for name, spec in _specs(6).items():
            for eps, delta in [(0.0, 0.0), (0.05, 0.02), (0.13, 0.1)]:
                key = f"seed{seed}_s{s}_w{n_w}_{name}_eps{eps}_delta{delta}"
                hs = haesaert_operator(ab, spec, eps, delta)
                pol = rng.integers(0, ab.u_hat.shape[0], size=(6, spec.dfa.n_states, ab.grid.size))
                rec = {"haesaert": _haesaert(hs),
                       "haesaert_own_policy": _haesaert(haesaert_operator(ab, spec, eps, delta, policy=hs.policy)),
                       "haesaert_random_policy": _haesaert(haesaert_operator(ab, spec, eps, delta, policy=pol)),
                       "haesaert_H3": _haesaert(haesaert_operator(ab, spec, eps, delta, horizon=3))}
                for op in ("sound", "paper"):
                    res = synthesize(ab, spec, eps, delta, operator=op, progress=False)
                    rec[op] = _ours(res)
                    rec[f"{op}_random_policy"] = _ours(synthesize(ab, spec, eps, delta, operator=op, policy=pol,
                                                                  progress=False))
                out[key] = rec
    return out


def comparison_system() -> dict:
    from repro.baselines import haesaert_operator
    from repro.core.synthesis import synthesize
    from repro.framework.build import abstraction_from_config
    from repro.framework.testing import paper_case, paper_config
    from repro.spec.automata import Spec
    case, cfg = paper_case("comparison"), paper_config("compare_haesaert")
    rel = case["relation"]
    ab = abstraction_from_config(case["reduction"].with_R_r(rel.R_r).game_r, cfg["abstraction"])
    spec = Spec.from_config(cfg["spec"])
    hs = haesaert_operator(ab, spec, rel.epsilon, rel.delta)
    pol = np.random.default_rng(0).integers(0, ab.u_hat.shape[0], size=hs.policy.shape)
    out = {"haesaert": _haesaert(hs),
           "haesaert_random_policy": _haesaert(haesaert_operator(ab, spec, rel.epsilon, rel.delta, policy=pol)),
           "haesaert_delta0_H20": _haesaert(haesaert_operator(ab, spec, rel.epsilon, 0.0, horizon=20))}
    for op in ("sound", "paper"):
        out[op] = _ours(synthesize(ab, spec, rel.epsilon, rel.delta, operator=op, progress=False))
    paper = synthesize(ab, spec, rel.epsilon, rel.delta, operator="paper", progress=False)
    out["sound_at_paper_policy"] = _ours(synthesize(ab, spec, rel.epsilon, rel.delta, operator="sound",
                                                    policy=paper.policy, progress=False))
    return out


def counterexample_and_running_example() -> dict:
    import repro
    from repro.core.synthesis import synthesize
    from repro.framework.testing import counterexample
    game, reduction, relation, ab, spec = counterexample()
    out = {}
    for op in ("sound", "paper"):
        res = synthesize(ab, spec, relation.epsilon, relation.delta, operator=op, progress=False)
        out[f"counterexample_{op}"] = _ours(res)
    p = repro.Problem.from_experiment("running_example_psi", ["cache.enabled=false"])
    paper = synthesize(p.abstraction, p.spec, p.relation.epsilon, p.relation.delta, operator="paper", progress=False)
    out["running_example_paper"] = _ours(paper)
    out["running_example_sound_at_paper_policy"] = _ours(synthesize(
        p.abstraction, p.spec, p.relation.epsilon, p.relation.delta, operator="sound", policy=paper.policy,
        progress=False))
    return out


def compare_haesaert_task() -> dict:
    from repro.framework.testing import paper_config
    from repro.tasks.comparisons import run_compare_haesaert
    rec = run_compare_haesaert(paper_config("compare_haesaert"), None)
    keep = {k: rec[k] for k in ("gap", "gap_best", "gap_sound_haesaert", "min_gap_all_states",
                                "ours_ge_haesaert_everywhere", "epsilon", "delta")}
    keep["rows"] = [{k: repr(v) for k, v in row.items()} for row in rec["rows"]]
    return {"record": hashlib.sha256(json.dumps(keep, sort_keys=True, default=repr).encode()).hexdigest(),
            "gap": repr(rec["gap"]), "min_gap_all_states": repr(rec["min_gap_all_states"])}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compare", nargs="+", help="compare the JSON outputs of earlier runs")
    ap.add_argument("--out", help="write the JSON here (default: stdout)")
    args = ap.parse_args()
    if args.compare:
        return compare(args.compare, lambda record: record["digests"])
    import repro
    record = {"repro": repro.__file__, "digests": {
        "random_systems": random_systems(), "comparison_system": comparison_system(),
        "counterexample_and_running_example": counterexample_and_running_example(),
        "compare_haesaert_task": compare_haesaert_task()}}
    emit(record, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
