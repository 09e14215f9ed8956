"""``demonstrations``: the DIAYN demonstrations, test and scalability sets of every domain, described."""

from __future__ import annotations

import numpy as np
import pandas as pd

from flair_lib.artifact import demo_sets
from flair_lib.artifact.pipeline import costs
from flair_lib.artifact.profiles import Profile
from flair_lib.artifact.studies import Result, Study
from flair_lib.base.paths import repo_root
from flair_lib.base.seeding import seed_sequence
from flair_lib.data import load_demoset
from flair_lib.data.domains import EPSILON
from flair_lib.demos.selection import failed_trajectories
from flair_lib.flair.divergence import kl_knn, kl_matrix, near_duplicates
from flair_lib.rl.experts import normalised
from flair_lib.rl.policies import MixturePolicy
from flair_lib.sim.rollout import rollout

STUDY = Study(reads=("learning", "demos"), timing=("*.make_wall_s.*",))

WEAK_COLUMNS = ["domain", "demonstration", "trajectories below threshold", "of", "worst return", "worst normalised"]
FAILED, SOLVED = 0.5, 0.9  # normalised return of a test trajectory: below FAILED it failed, from SOLVED on it solved


def test_set_spread(test, rnd: float, exp_ret: float) -> dict:
    """How far a test set's returns spread from failure to success: shares failed and solved,
    percentiles of the return, and how many trajectories come from the run learning from scratch."""
    norm = normalised(np.asarray(test.returns, float), rnd, exp_ret)
    p5, p25, p50, p75, p95 = np.percentile(test.returns, [5, 25, 50, 75, 95])
    labels = np.asarray(test.strategy_labels)[test.demo_index]
    return {"trajectories": len(norm), "share_failed": float((norm < FAILED).mean()),
            "share_solved": float((norm >= SOLVED).mean()), "p5": p5, "p25": p25, "median": p50, "p75": p75,
            "p95": p95, "from_scratch": int(np.char.startswith(labels.astype(str), "from scratch").sum())}


def lander_contact(ds) -> dict:
    """Per Lunar Lander demonstration: the share of steps with a leg on the ground (observation
    dimensions 6 and 7) and the share of its trajectories that end at rest (the environment pays
    exactly +100 a step only then)."""
    legs = [float(ds.observations[ds.demo_index == i][..., 6:8].max(-1).mean()) for i in range(ds.n_demonstrations)]
    rest = ([float((ds.rewards[ds.demo_index == i][:, -1] == 100).mean()) for i in range(ds.n_demonstrations)]
            if ds.rewards is not None else [float("nan")] * ds.n_demonstrations)
    return {"leg_contact_share": legs, "at_rest_share": rest}


def cost(P: Profile) -> costs.Work:
    """``make data``: the experts (and, for a domain with a teacher, the run from scratch), then the skills."""
    L, D = P.learning, P.demos
    experts = [costs.airl(d, L.expert_iterations[d] * (2 if d in demo_sets.TEACHERS else 1)) for d in costs.CONTROL]
    skills = [costs.airl(d, D.skill_iterations[d] * D.skills * D.episodes_per_skill / L.episodes)
              for d in costs.CONTROL]
    return [experts, skills]


def compute(P: Profile) -> Result:
    """Per domain: returns, pairwise KL and near-duplicates, failing trajectories, the KL between
    two recordings of one skill (the estimator's floor); the same KL summary for the authors' Lunar
    Lander set. Tables: ``sets`` (domain -> (demonstrations, test set, scalability set)),
    ``skills``, ``summary``, ``kls``, ``weak``, ``floor``, ``reference`` ((DemoSet, KL matrix))."""
    D, res = P.demos, Result(timing=STUDY.timing)
    sets, skills, summary, kls, weak_rows, floor_rows = {}, {}, [], {}, [], []
    for domain in demo_sets.CONTROL_DOMAINS:
        sk = demo_sets.train_or_load_skills(domain, P)
        ds = demo_sets.load(domain, "diayn", P)
        test = demo_sets.load(domain, "test_set", P)
        scal = demo_sets.load(domain, "scalability", P)
        sets[domain], skills[domain] = (ds, test, scal), sk
        _, rnd, exp_ret = demo_sets.expert_and_reference_returns(domain, P)
        ret = np.array([ds.returns[ds.demo_index == i].mean() for i in range(ds.n_demonstrations)])
        norm = normalised(ret, rnd, exp_ret)
        m = kls[domain] = kl_matrix(ds)
        dup = near_duplicates(m, EPSILON[domain])
        n_pairs = ds.n_demonstrations * (ds.n_demonstrations - 1) // 2
        res.log(f"{domain}.pairs_exceeding_epsilon", n_pairs - len(dup))  # in at least one direction
        res.log(f"{domain}.pairs", n_pairs)
        spread = test_set_spread(test, rnd, exp_ret)
        for k, v in spread.items():
            res.log(f"test_set.{domain}.{k}", v)
        failing = [int(i) for i in np.flatnonzero(norm < 0.5)]
        # per trajectory, against the rule that chose the snapshots (each of its selection rollouts passes)
        weak = failed_trajectories(ds, rnd, exp_ret, D.success_threshold[domain])
        weak_rows.extend({"domain": domain, **w} for w in weak)
        off = m[~np.isnan(m)]
        row = {"domain": domain, "demonstrations": ds.n_demonstrations, "trajectories": len(ds.demo_index),
               "KL min": off.min(), "KL median": float(np.median(off)), "KL max": off.max(),
               "epsilon": EPSILON[domain], "near-duplicate pairs": len(dup), "failing": len(failing),
               "with a failed trajectory": len(weak),
               "trajectories failed": sum(w["trajectories below threshold"] for w in weak),
               "return min": ret.min(), "return max": ret.max(), "expert return": exp_ret, "random return": rnd,
               "test-set trajectories": len(test.demo_index), "scalability demonstrations": scal.n_demonstrations}
        summary.append(row)
        for k in ("KL min", "KL median", "KL max", "return min", "return max", "expert return", "random return"):
            res.log(f"{domain}.{k.lower().replace(' ', '_')}", row[k])
        res.log(f"{domain}.returns", ret)
        res.log(f"{domain}.normalised_returns", norm)
        res.log(f"{domain}.near_duplicates", dup)
        res.log(f"{domain}.failing", failing)
        res.log(f"{domain}.weak_demonstrations", [w["demonstration"] for w in weak])
        res.log(f"{domain}.trajectories_failed", row["trajectories failed"])
        # a fall fails a trajectory whatever its return (demo_sets.recording_rule); None: no fall reward
        fall = D.fall_reward[domain]
        row["trajectories fallen"] = None if fall is None else int((ds.rewards <= fall).any(axis=1).sum())
        res.log(f"{domain}.trajectories_fallen", row["trajectories fallen"])
        # failed attempts re-rolled from their own skill while recording (set version 3)
        row["re-rolled attempts"] = ds.provenance.get("replaced_failures")
        res.log(f"{domain}.replaced_failures", ds.provenance.get("replaced_failures"))
        res.log(f"{domain}.failing_after_retries", ds.provenance.get("failing_after_retries"))
        res.log(f"{domain}.kl_matrix", m)
        res.log(f"{domain}.test_set_trajectories", len(test.demo_index))
        res.log(f"{domain}.scalability_demonstrations", scal.n_demonstrations)
        res.log(f"{domain}.skill_iteration", ds.provenance.get("skill_iteration"))
        res.log(f"{domain}.make_wall_s", ds.provenance.get("make_wall_s"))
        row["skill iteration used"] = ds.provenance.get("skill_iteration")

    for domain in demo_sets.CONTROL_DOMAINS:  # the floor: two recordings of the same skill
        pols, ds, n = skills[domain].policies, sets[domain][0], D.trajectories
        again = rollout(domain, MixturePolicy.for_candidates(pols, np.eye(len(pols)), repeats=n), len(pols) * n,
                        seed_sequence(P.seed, "noise-floor", domain))
        floor = np.array([kl_knn(ds.pooled_states(k), again.state_samples(slice(k * n, (k + 1) * n)))
                          for k in range(len(pols))])
        cross = kls[domain][~np.isnan(kls[domain])]
        above = int((cross > floor.max()).sum())
        res.log(f"{domain}.kl_floor", floor)
        res.log(f"{domain}.kl_floor_max", float(floor.max()))
        res.log(f"{domain}.pairs_above_floor", above)
        floor_rows.append({"domain": domain, "same skill: median": float(np.median(floor)),
                           "same skill: max": float(floor.max()), "different skills: min": float(cross.min()),
                           "different skills: median": float(np.median(cross)),
                           "ordered pairs above the same-skill max": f"{above} of {cross.size}",
                           "epsilon": EPSILON[domain]})

    ll = "lunar_lander"  # does the demonstrator land? its expert, and every demonstration
    expert, rnd, exp_ret = demo_sets.expert_and_reference_returns(ll, P)
    ev = rollout(ll, expert, P.learning.eval_episodes, seed_sequence(P.seed, "eval-expert", ll))
    res.log("lunar_lander.expert_at_rest_share", float((ev.rewards[:, -1] == 100).mean()))
    contact = lander_contact(sets[ll][0])
    res.log("lunar_lander.leg_contact_share", contact["leg_contact_share"])
    res.log("lunar_lander.at_rest_share", contact["at_rest_share"])
    norm_ll = normalised(np.array([sets[ll][0].returns[sets[ll][0].demo_index == i].mean()
                                   for i in range(sets[ll][0].n_demonstrations)]), rnd, exp_ret)
    res.log("lunar_lander.demonstrations_solving", int((norm_ll >= SOLVED).sum()))
    # a trajectory can land late (a lower return) and still land: every trajectory at rest at its end
    res.log("lunar_lander.demonstrations_all_at_rest", int((np.array(contact["at_rest_share"]) == 1).sum()))

    ref = load_demoset(repo_root() / "data" / "reference" / "lunar_lander_flair_original")
    res.log("reference_ll.leg_contact_share", lander_contact(ref)["leg_contact_share"])
    mref = kl_matrix(ref)
    n_ref = ref.n_demonstrations * (ref.n_demonstrations - 1) // 2
    res.log("reference_ll.pairs_exceeding_epsilon", n_ref - len(near_duplicates(mref, EPSILON[ll])))
    off = mref[~np.isnan(mref)]
    res.log("reference_ll.kl_min", off.min())
    res.log("reference_ll.kl_median", float(np.median(off)))
    res.log("reference_ll.kl_max", off.max())
    res.log("reference_ll.near_duplicates", len(near_duplicates(mref, EPSILON["lunar_lander"])))
    res.tables.update(sets=sets, skills=skills, summary=pd.DataFrame(summary).set_index("domain"), kls=kls,
                      weak=pd.DataFrame(weak_rows, columns=WEAK_COLUMNS),
                      floor=pd.DataFrame(floor_rows).set_index("domain"), reference=(ref, mref))
    return res
