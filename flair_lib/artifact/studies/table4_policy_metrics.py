"""``table4_policy_metrics``: FLAIR against AIRL and MSRD on each domain's demonstrations (Tables 4-5).

FLAIR runs its lifelong loop (``experiments.lifelong``); its episodes, counted from its own record,
are the budget AIRL (per demonstration) and MSRD (all demonstrations, ground-truth labels) are
trained to (``flair_lib.flair.baselines``). Every method is scored on every demonstration with the
same rollout seeds (common random numbers): log-likelihood, return, KL and strategy reward.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
from scipy import stats

from flair_lib.artifact import experiments
from flair_lib.artifact.pipeline import costs
from flair_lib.artifact.pipeline import tasks as pipeline_tasks
from flair_lib.artifact.profiles import Profile, get_profile
from flair_lib.artifact.studies import CONTROL_READS, Artefact, Result, Study, Task
from flair_lib.base.cache import Entry
from flair_lib.base.seeding import int_seed
from flair_lib.data import DataFormatError
from flair_lib.flair import baselines, metrics, significance
from flair_lib.irl.airl import AIRLConfig
from flair_lib.irl.msrd import MSRDConfig

STUDY = Study(reads=(*CONTROL_READS, "comparison"), lifelong=True)

SHORT = {"inverted_pendulum": "ip", "lunar_lander": "ll", "bipedal_walker": "bw"}
METHODS = ("airl", "msrd", "flair")
METRICS = ("log_likelihood", "return", "kl", "strategy_reward")
HIGHER_IS_BETTER = {"log_likelihood": True, "return": True, "kl": False, "strategy_reward": True}


def comparison_seed(P: Profile, k: int) -> int:
    """Seed of the k-th whole comparison: the profile's for k = 0 (the runs the other notebooks
    share), derived from it for the others."""
    return P.seed if k == 0 else int_seed(P.seed, "comparison-seed", k)


def seeds_of(P: Profile, domain: str) -> int:
    """Whole comparisons on ``domain``: ``Comparison.seeds`` on its ``seed_domains``, else one."""
    return P.comparison.seeds if domain in P.comparison.seed_domains else 1


def flair_episodes(learner) -> int:
    """Environment episodes FLAIR spent: mixture search, new strategies' AIRL and MSRD."""
    return int(sum(r["mixture_episodes"] + r["airl_episodes"] + r.get("msrd_episodes", 0) for r in learner.records))


def _mean_reward(fn, states: np.ndarray) -> float:
    return float(np.mean(fn(states[:, :-1])))


def lifelong_spec(P: Profile, domain: str, seed: int) -> experiments.LifelongSpec:
    """FLAIR's run in the comparison of ``domain`` with ``seed``: the comparison's arrivals and loop settings."""
    return experiments.LifelongSpec(domain, max_demos=P.comparison.demonstrations, seed=seed, comparison=True)


def _learner(P: Profile, domain: str, seed: int, progress: bool = True):
    return experiments.lifelong(P, lifelong_spec(P, domain, seed), progress=progress)


def _settings(P: Profile, domain: str, learner) -> tuple[dict, AIRLConfig, MSRDConfig]:
    """The budget and the baselines' settings: FLAIR's episodes spread over the demonstrations."""
    lr, n, episodes = P.learning, len(learner.demos), flair_episodes(learner)
    its = baselines.matched_iterations(episodes, n, lr.episodes)
    airl = lr.airl_config(domain, its)  # plain AIRL: no L2 on its reward
    msrd = replace(experiments.config_from_profile(domain, P, comparison=True).msrd, iterations=its, bcd=False)
    budget = {"flair_episodes": episodes, "demonstrations": n, "baseline_iterations": its,
              "episodes_per_iteration": lr.episodes, "airl_episodes_each": its * lr.episodes,
              "msrd_episodes": its * lr.episodes * n}
    return budget, airl, msrd


def _airl_inputs(P: Profile, domain: str, learner, budget: dict, airl_cfg: AIRLConfig, which: str):
    """The demonstration trajectories and settings of an AIRL baseline: ``airl_<position>`` or
    ``airl_batch`` (all demonstrations pooled, for FLAIR's episodes in total)."""
    if which == "airl_batch":
        its = baselines.matched_iterations(budget["flair_episodes"], 1, P.learning.episodes)
        return (np.concatenate([s for s, _ in learner.demos]), np.concatenate([a for _, a in learner.demos]),
                replace(airl_cfg, iterations=its), "AIRL batch")
    pos = int(which.removeprefix("airl_"))
    return (*learner.demos[pos], airl_cfg, f"AIRL demo {learner.demo_ids[pos]}")


def train(P: Profile, domain: str, seed: int, which: str, progress: bool = True):
    """One of a comparison's trainings: ``"lifelong"`` (FLAIR), ``"msrd"``, ``"airl_batch"`` (one
    AIRL on all demonstrations, for FLAIR's episodes in total; ``task_reward_correlation``) or
    ``"airl_<position>"`` (the AIRL baseline of FLAIR's position-th arrival). Cached: a repeated call
    loads."""
    learner = _learner(P, domain, seed, progress and which == "lifelong")  # a baseline's call only loads it
    if which == "lifelong":
        return learner
    budget, airl_cfg, msrd_cfg = _settings(P, domain, learner)
    if which == "msrd":
        return baselines.train_msrd_baseline(domain, learner.demos, msrd_cfg, airl_cfg, seed, progress)
    states, actions, cfg, label = _airl_inputs(P, domain, learner, budget, airl_cfg, which)
    return baselines.train_airl_baseline(domain, states, actions, cfg, seed, progress, label=label)


def _baseline_key(P: Profile, domain: str, seed: int, which: str, learner) -> str:
    budget, airl_cfg, msrd_cfg = _settings(P, domain, learner)
    if which == "msrd":
        return baselines.msrd_baseline_key(domain, learner.demos, msrd_cfg, airl_cfg, seed)
    states, actions, cfg, _ = _airl_inputs(P, domain, learner, budget, airl_cfg, which)
    return baselines.airl_baseline_key(domain, states, actions, cfg, seed)


def _made(key: str) -> bool:
    return Entry("baseline", key).exists()


def _baselines_of(P: Profile, seed: int, arrivals: int, batch: bool) -> list[str]:
    """The baseline trainings of a comparison of ``arrivals`` demonstrations: AIRL per arrival, MSRD, and
    (``batch``, seed 0) pooled AIRL."""
    return [f"airl_{i}" for i in range(arrivals)] + ["msrd"] + (["airl_batch"] if batch and seed == P.seed else [])


def tasks(P: Profile, domains: list[str] | None = None, batch: bool = True) -> list[Task]:
    """Every training of the comparisons on ``domains`` (default the profile's), seed by seed: FLAIR's run,
    then its baselines (AIRL per arrival, MSRD and, with ``batch``, pooled AIRL at seed 0), each after that
    run: its episode count is their budget, so until it is finished their keys wait for it. Where a domain's
    demonstrations are not made yet, its runs wait for them."""
    out, lf = [], P.comparison.lifelong or P.lifelong
    for d in P.comparison.domains if domains is None else domains:
        for k in range(seeds_of(P, d)):
            seed, run = comparison_seed(P, k), f"comparison: FLAIR {d} seed {k}"
            spec = lifelong_spec(P, d, seed)
            flair = costs.lifelong_run(lf, d, P.comparison.demonstrations or costs.SET_SIZE)  # an upper bound
            try:
                key = experiments.lifelong_checkpoint(P, spec)[0]
            except DataFormatError:  # StaleDataset too: the run raises it, naming the file
                out.append(Task(Artefact("lifelong", run, waits=f"its demonstrations (make data PROFILE={P.name})",
                                         cost=flair), _train_task, _job(P, d, seed, "lifelong")))
                continue
            finished = experiments.lifelong_finished(P, spec)
            out.append(Task(Artefact("lifelong", run, key, cost=flair), _train_task, _job(P, d, seed, "lifelong"),
                            done=finished))
            learner = _learner(P, d, seed, progress=False) if finished else None
            arrivals = len(learner.demos) if finished else experiments.arrivals(P, spec)
            episodes = (flair_episodes(learner) if finished
                        else round(costs.flair_episodes(flair, lf, d, P.learning.episodes)))
            for w in _baselines_of(P, seed, arrivals, batch):
                name = f"comparison: {w}, {d} seed {k}"
                key = None if learner is None else _baseline_key(P, d, seed, w, learner)
                art = Artefact("baseline", name, key, waits="" if key else run,
                               cost=costs.baseline(d, w, episodes, arrivals, P.learning.episodes))
                done = key is not None and _made(key)
                out.append(Task(art, _train_task, _job(P, d, seed, w), done=done, after=(run,)))
    return out


def _job(P: Profile, domain: str, seed: int, which: str) -> dict:
    return {"profile": P.name, "domain": domain, "seed": seed, "which": which}


def artefacts(P: Profile) -> list[Artefact]:
    """Every comparison's FLAIR run (domain and seed) and its baselines, pooled AIRL included (``tasks``)."""
    return pipeline_tasks.artefacts(tasks(P))


def _train_task(profile: str, domain: str, seed: int, which: str) -> None:
    train(get_profile(profile), domain, seed, which, progress=False)


def prepare(P: Profile, domains: list[str], batch: bool = False) -> None:
    """Every training of the comparisons on ``domains`` (every seed) that is not cached yet, as one set of
    tasks side by side (``Comparison.parallel``), each baseline after its own FLAIR run: one comparison is
    whole as soon as its own tasks are, and a stop loses only the tasks under way, not a wave of them."""
    pipeline_tasks.run(tasks(P, domains, batch), "comparison trainings", P.comparison.parallel)


def comparison(P: Profile, domain: str, seed: int, progress: bool = True) -> dict:
    """One whole comparison on ``domain``: the FLAIR learner, the AIRL baselines (one per
    demonstration, in FLAIR's arrival order), the MSRD baseline and its history, and the budget."""
    learner = train(P, domain, seed, "lifelong", progress)
    budget, _, _ = _settings(P, domain, learner)
    airl = [train(P, domain, seed, f"airl_{i}", progress) for i in range(len(learner.demos))]
    msrd, msrd_history = train(P, domain, seed, "msrd", progress)
    return {"learner": learner, "airl": airl, "msrd": msrd, "msrd_history": msrd_history, "budget": budget}


def score(domain: str, run: dict, episodes: int, seed: int, evaluations: dict | None = None) -> pd.DataFrame:
    """Tidy rows ``(demo, position, method, log_likelihood, return, kl, strategy_reward)``: each
    method's policy for each demonstration. Strategy reward: the per-step mean, over the
    demonstration, of the reward the method learned for that demonstration's strategy (AIRL: its
    reward; MSRD: r_S of the demonstration's own strategy; FLAIR: its mixture weights times each
    strategy's r_S). ``evaluations`` (name -> ``metrics.Evaluation``; default ours alone): one row per
    evaluation too, named in an ``evaluation`` column, all from the same rollouts."""
    hows = evaluations or {"ours": metrics.EVALUATIONS["ours"]}
    learner, rows = run["learner"], []
    for pos, ((states, actions), demo) in enumerate(zip(learner.demos, learner.demo_ids, strict=True)):
        w = learner.weights[pos]
        s_r = learner.msrd.strategy_rewards(states[:, :-1]).mean(axis=(1, 2))  # (K,)
        a, m = run["airl"][pos], run["msrd"]
        methods = {
            "airl": ([a.policy], np.ones(1), _mean_reward(a.strategy_reward, states)),
            "msrd": ([m.policies[pos]], np.ones(1), float(m.strategy_rewards(states[:, :-1])[pos].mean())),
            "flair": (learner.strategies, w, float(np.dot(w, s_r))),
        }
        for method, (policies, weights, strategy_reward) in methods.items():
            scored = metrics.score(domain, policies, weights, states, actions, episodes,
                                   int_seed(seed, "table4-eval", demo), hows)
            for name, m in scored.items():
                rows.append({"demo": demo, "position": pos, "method": method, "strategy_reward": strategy_reward,
                             **m, **({"evaluation": name} if evaluations else {})})
    return pd.DataFrame(rows)


def authors_paths(scored: pd.DataFrame) -> pd.DataFrame:
    """From ``score``'s rows under every evaluation, each method scored the way the authors' IP code scored
    it: AIRL and MSRD by their baselines' path, FLAIR by its own (``metrics.EVALUATIONS``)."""
    mine = scored[(scored.method == "flair") == (scored.evaluation == "authors_flair")]
    return mine[mine.evaluation.isin(["authors_baselines", "authors_flair"])].assign(evaluation="authors_paths")


def _interval(x: np.ndarray, resamples: int, seed: int) -> list[float]:
    """95% percentile bootstrap interval of the mean over demonstrations."""
    if len(x) < 2 or np.ptp(x) == 0:
        return [float(np.mean(x))] * 2
    ci = stats.bootstrap((x,), np.mean, n_resamples=resamples, method="percentile",
                         rng=np.random.default_rng(seed)).confidence_interval
    return [float(ci.low), float(ci.high)]


def better(metric: str, a: float, b: float) -> bool:
    """Whether ``a`` is better than ``b`` on ``metric`` (KL: lower)."""
    return a > b if HIGHER_IS_BETTER[metric] else a < b


def cost(P: Profile) -> costs.Work:
    """Every domain's comparison side by side (``costs.comparison``), without the pooled AIRL."""
    return costs.merge([costs.comparison(P, d, batch=False) for d in P.comparison.domains])


def compute(P: Profile, domains: list[str] | None = None) -> Result:
    """Every domain's comparison at the profile's seed (Tables 4 and 5), and ``Comparison.seeds``
    whole comparisons on ``seed_domains``. Tables: ``runs`` ((domain, k) -> comparison), ``scores``
    (tidy, every seed), ``table4`` (seed 0 means), ``table5`` (seed 0 tests), ``intervals``,
    ``seeds`` (per seed means) and ``orderings`` (share of seeds on which FLAIR beats each baseline)."""
    C, res = P.comparison, Result()
    domains = list(P.comparison.domains) if domains is None else domains
    unknown = [d for d in domains if d not in SHORT]
    if unknown:
        raise ValueError(f"parameter domains: expected some of {list(SHORT)}, got {unknown}")
    prepare(P, domains)
    runs, frames = {}, []
    for domain in domains:
        for k in range(seeds_of(P, domain)):
            seed = comparison_seed(P, k)
            run = runs[domain, k] = comparison(P, domain, seed)
            scored = score(domain, run, C.eval_episodes, seed, metrics.evaluations_for(domain))
            frames.append(scored.assign(domain=domain, seed=k))
            if k == 0:
                for key, v in run["budget"].items():
                    res.log(f"{SHORT[domain]}.budget.{key}", v)
    every = pd.concat(frames, ignore_index=True)
    scores = every[every.evaluation == "ours"].drop(columns="evaluation").reset_index(drop=True)
    first = scores[scores.seed == 0]
    # the same policies under the authors' evaluations (one for all methods, and each method's own path):
    # the ledger's [[variant]] rules read these
    theirs = pd.concat([every[every.evaluation != "ours"], authors_paths(every)])
    for (ev, domain, method), row in (theirs[theirs.seed == 0].groupby(["evaluation", "domain", "method"])
                                      [["log_likelihood", "kl"]].mean().iterrows()):
        for metric in ("log_likelihood", "kl"):
            res.log(f"variants.{ev}.{SHORT[domain]}.{method}.{metric}", float(row[metric]))

    table4 = first.groupby(["domain", "method"])[list(METRICS)].mean()
    t5, intervals = [], []
    for domain in domains:
        short, mine = SHORT[domain], first[first.domain == domain]
        for metric in METRICS:
            for method in METHODS:
                x = mine.loc[mine.method == method, metric].to_numpy(float)
                res.log(f"{short}.{method}.{metric}", float(x.mean()))
                ci = _interval(x, C.bootstrap, int_seed(P.seed, "table4-ci", domain, method, metric))
                res.log(f"{short}.{method}.{metric}_ci95", ci)
                intervals.append({"domain": domain, "method": method, "metric": metric, "mean": x.mean(),
                                  "low": ci[0], "high": ci[1]})
            st = significance.friedman_nemenyi(mine, metric)
            for key, v in st.items():
                res.log(f"stats.{short}.{metric}.{key}", v)
            t5.append({"domain": domain, "metric": metric, **st})
    gains = [100 * (table4.loc[(d, "flair"), "return"] - table4.loc[(d, b), "return"])
             / abs(table4.loc[(d, b), "return"]) for d in domains for b in ("airl", "msrd")]
    res.log("summary.return_improvement_pct", float(np.mean(gains)))
    res.log("summary.domains", list(domains))  # the abstract's 57% averages all three; a run may have fewer

    per_seed = scores.groupby(["domain", "seed", "method"])[list(METRICS)].mean()
    orderings = []
    for domain in domains:
        seeds = sorted(scores.loc[scores.domain == domain, "seed"].unique())
        for metric in METRICS:
            for b in ("airl", "msrd"):
                wins = [better(metric, per_seed.loc[(domain, k, "flair"), metric], per_seed.loc[(domain, k, b), metric])
                        for k in seeds]
                orderings.append({"domain": domain, "metric": metric, "flair better than": b, "seeds": len(seeds),
                                  "share": float(np.mean(wins))})
                if len(seeds) > 1:
                    res.log(f"seeds.{SHORT[domain]}.{metric}.flair_beats_{b}", float(np.mean(wins)))
        if len(seeds) > 1:
            res.log(f"seeds.{SHORT[domain]}.count", len(seeds))
    res.log("scores", scores.to_dict(orient="records"))
    res.tables.update(runs=runs, scores=scores, by_evaluation=theirs, table4=table4,
                      table5=pd.DataFrame(t5).set_index(["domain", "metric"]), intervals=pd.DataFrame(intervals),
                      seeds=per_seed, orderings=pd.DataFrame(orderings))
    res.tables.update(shown_tables(res.values, domains))
    return res


def shown_tables(values: dict, domains: list[str]) -> dict[str, pd.DataFrame]:
    """The notebook's three tables from the study's dotted ``values``, each row with the
    key of the claim it holds (``claim`` columns; ``notebook.beside_paper`` adds the paper's value):
    ``rows`` (Table 4: mean and 95% interval), ``tests`` (Table 5) and ``against`` (each of the paper's
    orderings at seed 0, and the share of seeds where several ran)."""
    rows, tests, against = [], [], []
    for d in domains:
        s = SHORT[d]
        for metric in METRICS:
            for method in METHODS:
                lo, hi = values[f"{s}.{method}.{metric}_ci95"]
                rows.append({"domain": d, "metric": metric, "method": method, "ours": values[f"{s}.{method}.{metric}"],
                             "95% interval": f"[{lo:.4g}, {hi:.4g}]", "claim": f"{s}.{method}.{metric}"})
            st = {k.rsplit(".", 1)[1]: v for k, v in values.items() if k.startswith(f"stats.{s}.{metric}.")}
            row = {"domain": d, "metric": metric, "Shapiro min p": st["shapiro_min_p"], "Levene p": st["levene_p"],
                   "Q": st["friedman_Q"], "p": st["friedman_p"], "W": st["kendall_W"],
                   "claim Q": f"stats.{s}.{metric}.friedman_Q"}
            for b in ("airl", "msrd"):
                row[f"q vs {b.upper()}"] = st[f"nemenyi_{b}_q"]
                row[f"p vs {b.upper()}"] = st[f"nemenyi_{b}_p"]
                row[f"claim q vs {b.upper()}"] = f"stats.{s}.{metric}.nemenyi_{b}_q"
            tests.append(row)
            f = values[f"{s}.flair.{metric}"]
            for b in ("airl", "msrd"):
                v = values[f"{s}.{b}.{metric}"]
                share = values.get(f"seeds.{s}.{metric}.flair_beats_{b}")
                against.append({"domain": d, "metric": metric, "against": b.upper(), "FLAIR": f, "baseline": v,
                                "FLAIR better (seed 0)": better(metric, f, v), "share of seeds": share})
    return {"rows": pd.DataFrame(rows).set_index(["domain", "metric", "method"]),
            "tests": pd.DataFrame(tests).set_index(["domain", "metric"]),
            "against": pd.DataFrame(against).set_index(["domain", "metric", "against"])}

