"""The main comparison's pieces: matched budgets, the baselines' training and resumption, Table 5's
tests and the dependent-correlation test of §3.5.2."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch
from scipy import stats

from flair_lib.base import cache
from flair_lib.flair import baselines, significance
from flair_lib.irl.airl import AIRLConfig
from flair_lib.irl.msrd import MSRDConfig
from flair_lib.rl import experts, training
from flair_lib.rl.experts import ExpertConfig

TINY_AIRL = AIRLConfig(iterations=2, episodes_per_iteration=1, fusion_size=20, fusion_steps=10)
TINY_MSRD = MSRDConfig(iterations=4, episodes_per_iteration=1, fusion_size=20, fusion_steps=10, bcd=False)


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path / "cache"))


@pytest.fixture(scope="module")
def demos():
    policy = experts.train_expert("inverted_pendulum", ExpertConfig(iterations=1, episodes_per_iteration=1), seed=0,
                                  progress=False)[0]
    ds = experts.expert_demonstrations("inverted_pendulum", policy, 2, 1, seed=0, name="tiny")
    return [ds.transitions([i]) for i in range(2)]


def test_matched_iterations_spend_flairs_episodes():
    assert baselines.matched_iterations(28_000, 10, 10) == 280  # per demonstration (AIRL) or per strategy (MSRD)
    assert baselines.matched_iterations(3, 10, 10) == 1  # at least one
    with pytest.raises(ValueError, match="positive"):
        baselines.matched_iterations(100, 0, 10)


def test_the_comparison_runs_flair_with_its_own_settings():
    """Where a profile sets ``Comparison.lifelong``, the comparison's FLAIR (and so the baselines'
    budget) uses it and the other lifelong runs keep ``Lifelong``'s; elsewhere the two are one."""
    from flair_lib.artifact import experiments
    from flair_lib.artifact.profiles import get_profile

    quick = get_profile("quick")
    assert quick.comparison.lifelong is not None
    for domain in quick.comparison.domains:
        own = experiments.config_from_profile(domain, "quick", comparison=True)
        shared = experiments.config_from_profile(domain, "quick")
        assert own.airl.iterations == quick.comparison.lifelong.airl_iterations[domain] != shared.airl.iterations
        assert own.search.cap == quick.comparison.lifelong.cap[domain]
        assert shared.airl.iterations == quick.lifelong.airl_iterations[domain]
    # Figure 8 at quick runs with the comparison's settings (its reference lines are the comparison's FLAIR)
    assert quick.scalability.lifelong == quick.comparison.lifelong
    for domain in quick.scalability.domains:
        assert experiments.config_from_profile(domain, "quick", scalability=True) == \
            experiments.config_from_profile(domain, "quick", comparison=True)
    assert "bipedal_walker" in quick.comparison.domains
    assert get_profile("paper").comparison.lifelong is None
    assert get_profile("paper").scalability.lifelong is None
    assert experiments.config_from_profile("lunar_lander", "paper", comparison=True) == \
        experiments.config_from_profile("lunar_lander", "paper")


def test_episodes_to_reach_counts_to_the_first_iteration_at_the_target():
    ll = np.array([-50.0, -30.0, -10.0, -20.0])
    assert baselines.episodes_to_reach(ll, -15.0, 10) == 30
    assert baselines.episodes_to_reach(ll, -50.0, 10) == 10
    assert np.isnan(baselines.episodes_to_reach(ll, 0.0, 10))


def test_msrd_baseline_refuses_bcd(demos):
    with pytest.raises(ValueError, match="bcd"):
        baselines.MSRDBaseline("inverted_pendulum", demos, MSRDConfig(bcd=True), TINY_AIRL, seed=0)


def _weights(m):
    return cache.tensors_sha256({"task": m.task.state_dict(), "strategy": m.strategy.state_dict(),
                                 "policies": {str(j): p.state_dict() for j, p in enumerate(m.policies)}})


def test_msrd_baseline_resumes_as_if_uninterrupted(demos, tmp_path):
    straight = baselines.MSRDBaseline("inverted_pendulum", demos, TINY_MSRD, TINY_AIRL, seed=3)
    h_straight = training.run(straight, 4, progress=False)
    ck = tmp_path / "ck.pt"
    first = baselines.MSRDBaseline("inverted_pendulum", demos, TINY_MSRD, TINY_AIRL, seed=3)
    training.run(first, 2, ck, every=2, progress=False)
    resumed = baselines.MSRDBaseline("inverted_pendulum", demos, TINY_MSRD, TINY_AIRL, seed=3)
    h_resumed = training.run(resumed, 4, ck, every=2, progress=False)
    assert _weights(resumed.msrd) == _weights(straight.msrd)
    assert [h["log_likelihoods"] for h in h_resumed] == [h["log_likelihoods"] for h in h_straight]


def test_baselines_record_the_likelihood_of_their_final_policies(demos):
    s, a = demos[0]
    airl = baselines.train_airl_baseline("inverted_pendulum", s, a, TINY_AIRL, seed=0, progress=False)
    assert len(airl.history) == TINY_AIRL.iterations
    assert airl.history[-1]["log_likelihood"] == pytest.approx(baselines.demo_log_likelihood(airl.policy, s, a))
    m, hist = baselines.train_msrd_baseline("inverted_pendulum", demos, TINY_MSRD, TINY_AIRL, seed=0, progress=False)
    final = [baselines.demo_log_likelihood(p, s_, a_) for p, (s_, a_) in zip(m.policies, demos, strict=True)]
    assert hist[-1]["log_likelihoods"] == pytest.approx(final)
    again, _ = baselines.train_msrd_baseline("inverted_pendulum", demos, TINY_MSRD, TINY_AIRL, seed=0, progress=False)
    assert _weights(again) == _weights(m)  # from the cache, the same weights
    assert not torch.equal(m.policies[0].mean_net[0].weight, m.policies[1].mean_net[0].weight)


def _tidy(values: np.ndarray) -> pd.DataFrame:
    n, k = values.shape
    methods = ["airl", "msrd", "flair"][:k]
    return pd.DataFrame({"demo": np.repeat(np.arange(n), k), "method": methods * n, "v": values.reshape(-1)})


def test_friedman_and_nemenyi_match_their_definitions():
    r = np.random.default_rng(1)
    values = r.normal(size=(10, 3)) + np.array([0.0, 0.3, 1.0])
    st = significance.friedman_nemenyi(_tidy(values), "v")
    assert st["friedman_Q"] == pytest.approx(stats.friedmanchisquare(*values.T).statistic)
    ranks = stats.rankdata(values, axis=1).mean(axis=0)
    q = abs(ranks[2] - ranks[0]) / np.sqrt(3 * 4 / (12 * 10))
    assert st["nemenyi_airl_q"] == pytest.approx(q)
    assert st["nemenyi_airl_p"] == pytest.approx(stats.studentized_range.sf(q, 3, np.inf), rel=1e-6)


def test_friedman_at_its_maximum_when_one_method_always_wins():
    values = np.tile([1.0, 2.0, 3.0], (10, 1)) + np.linspace(0, 5, 10)[:, None]
    st = significance.friedman_nemenyi(_tidy(values), "v")
    assert st["friedman_Q"] == pytest.approx(20.0)  # the largest Q of 10 blocks and 3 methods
    assert st["nemenyi_airl_q"] == pytest.approx(2 / np.sqrt(0.1))
    assert st["nemenyi_airl_p"] < 0.001 and st["kendall_W"] == pytest.approx(1.0)


def test_friedman_needs_complete_blocks():
    df = _tidy(np.ones((4, 3))).iloc[:-1]
    with pytest.raises(ValueError, match="complete block"):
        significance.friedman_nemenyi(df, "v")


def test_steiger_holds_its_level_where_fishers_independent_test_does_not():
    null = significance.steiger_rejection_rate(200, 0.5, 0.5, 0.9, trials=600, seed=0)
    assert 0.025 < null["steiger"] < 0.08  # about the nominal 5% under equal correlations
    assert null["fisher"] < 0.01  # the independent test ignores the shared variable: far too conservative here


def test_steigers_power_rises_with_the_difference():
    power = [significance.steiger_rejection_rate(200, 0.5 + d, 0.5, 0.9, trials=300, seed=1)["steiger"]
             for d in (0.0, 0.03, 0.08)]
    assert power[0] < power[1] < power[2] and power[2] > 0.8


def test_steiger_formula_on_one_worked_case():
    # r_y1 .6, r_y2 .5, r_12 .9, n 400: z = (atanh .6 - atanh .5) sqrt(397) / sqrt(2 - 2 s)
    rbar = 0.55
    psi = 0.9 * (1 - 2 * rbar**2) - 0.5 * rbar**2 * (1 - 2 * rbar**2 - 0.81)
    s = psi / (1 - rbar**2) ** 2
    expected = (np.arctanh(0.6) - np.arctanh(0.5)) * np.sqrt(397) / np.sqrt(2 - 2 * s)
    z, p = significance.steiger_z(0.6, 0.5, 0.9, 400)
    assert z == pytest.approx(expected) and p == pytest.approx(2 * stats.norm.sf(expected))



def test_tasks_on_two_processes_make_what_one_makes(tmp_path, monkeypatch):
    from parallel_tasks import square

    from flair_lib.artifact.pipeline import parallel

    tasks = {f"square {x}": {"x": x, "out": str(tmp_path / f"{x}.txt")} for x in range(4)}
    monkeypatch.setenv(parallel.VARIABLE, "2")
    parallel.run_tasks(square, tasks)
    assert [(tmp_path / f"{x}.txt").read_text() for x in range(4)] == ["0", "1", "4", "9"]
    with pytest.raises(ValueError, match="expected >= 0") as e:
        parallel.run_tasks(square, {"bad": {"x": -1, "out": str(tmp_path / "bad.txt")}, **tasks})
    assert any("in task bad" in n for n in e.value.__notes__)
    monkeypatch.setenv(parallel.VARIABLE, "zero")
    with pytest.raises(ValueError, match="FLAIR_TASK_WORKERS"):
        parallel.task_workers()


@pytest.mark.parametrize("workers", ["1", "2"])
def test_a_task_starts_only_after_the_tasks_it_waits_for(tmp_path, monkeypatch, workers):
    """``after``: a task given first that waits for a slower one starts only once that one is done, in this
    process and on two; a name that is not a task, or tasks that wait for each other, are refused first."""
    from parallel_tasks import needs

    from flair_lib.artifact.pipeline import parallel

    monkeypatch.setenv(parallel.VARIABLE, workers)
    first, second, third = (str(tmp_path / n) for n in ("first", "second", "third"))
    (tmp_path / "seed").write_text("x")
    tasks = {"third": {"before": second, "out": third}, "second": {"before": first, "out": second},
             "first": {"before": str(tmp_path / "seed"), "out": first, "delay": 0.5}}
    parallel.run_tasks(needs, tasks, "chain", after={"third": ["second"], "second": ["first", "a cached run"]})
    assert (tmp_path / "third").read_text() == "done"
    with pytest.raises(ValueError, match="'fourth' is not one of the tasks"):
        parallel.run_tasks(needs, tasks, "chain", after={"fourth": ["first"]})
    with pytest.raises(ValueError, match=r"the tasks \['first', 'second'\] wait for each other"):
        parallel.run_tasks(needs, tasks, "chain", after={"first": ["second"], "second": ["first"]})


def test_the_comparison_trains_each_baseline_after_its_own_flair_run(monkeypatch):
    """``prepare`` runs one set of tasks: per seed, FLAIR's run and every baseline of it, each baseline
    waiting for that run only, so a seed's comparison is whole before a later seed's run is done."""
    from flair_lib.artifact import experiments
    from flair_lib.artifact.profiles import get_profile
    from flair_lib.artifact.studies import table4_policy_metrics as t4

    P, seen = get_profile("smoke"), {}
    monkeypatch.setattr(experiments, "lifelong_checkpoint", lambda P, spec: (f"run-{spec.seed}", None))
    monkeypatch.setattr(experiments, "lifelong_finished", lambda P, spec: False)
    monkeypatch.setattr(experiments, "arrivals", lambda P, spec: 2)
    monkeypatch.setattr(t4.pipeline_tasks.parallel, "runner",
                        lambda side_by_side: lambda fn, tasks, what, after: seen.update(tasks=tasks, after=after))
    t4.prepare(P, ["inverted_pendulum"], batch=True)
    names = list(seen["tasks"])
    runs = [f"comparison: FLAIR inverted_pendulum seed {k}" for k in range(t4.seeds_of(P, "inverted_pendulum"))]
    assert [n for n in names if "FLAIR" in n] == runs
    for k, run in enumerate(runs):
        mine = [n for n in names if n.endswith(f", inverted_pendulum seed {k}")]
        assert {n.split()[1].rstrip(",") for n in mine} == {"airl_0", "airl_1", "msrd"} | ({"airl_batch"} if k == 0
                                                                                         else set())
        assert all(seen["after"][n] == [run] for n in mine)
        assert names.index(run) < min(names.index(n) for n in mine)
        assert all(seen["tasks"][n]["kwargs"]["seed"] == t4.comparison_seed(P, k) for n in [run, *mine])
    listed = [a for a in t4.artefacts(P) if a.kind == "baseline"]  # the same trainings, waiting for their run
    assert {a.name for a in listed} >= set(names) - set(runs) and all(a.key is None and a.waits for a in listed)


def test_a_later_pool_sees_the_environment_of_its_own_time(tmp_path, monkeypatch):
    """The workers of a forkserver are forked from a server started with the first pool: each pool's
    workers must still get the parent's environment as it is when the pool starts."""
    from parallel_tasks import environment

    from flair_lib.artifact.pipeline import parallel

    monkeypatch.setenv(parallel.VARIABLE, "2")
    for value in ("first", "second"):
        monkeypatch.setenv("FLAIR_TEST_VALUE", value)
        parallel.run_tasks(environment, {f"env {k}": {"name": "FLAIR_TEST_VALUE", "out": str(tmp_path / f"{value}{k}")}
                                         for k in range(2)})
        assert [(tmp_path / f"{value}{k}").read_text() for k in range(2)] == [value, value]


def test_the_cpu_time_of_task_workers_is_counted(monkeypatch):
    """Forkserver workers are not this process's children, so the operating system does not count
    their CPU time for it; a results file's ``cpu_time_s`` must still hold the tasks'."""
    from parallel_tasks import burn

    from flair_lib.artifact.pipeline import parallel
    from flair_lib.base.cputime import cpu_seconds

    monkeypatch.setenv(parallel.VARIABLE, "2")
    before = cpu_seconds()
    parallel.run_tasks(burn, {f"burn {k}": {"seconds": 0.75} for k in range(2)})
    assert cpu_seconds() - before >= 1.5


def test_the_lifelong_experiment_decides_by_the_estimator_it_is_given():
    from flair_lib.artifact import experiments
    from flair_lib.flair.divergence import AUTHORS_IP, OURS

    ours = experiments.config_from_profile("inverted_pendulum", "quick")
    theirs = experiments.config_from_profile("inverted_pendulum", "quick", kl="authors_ip")
    assert ours.kl == OURS and theirs.kl == AUTHORS_IP and theirs.search == ours.search
    assert experiments.run_tag("inverted_pendulum") == "inverted_pendulum"
    assert experiments.run_tag("inverted_pendulum", kl="authors_ip") == "inverted_pendulum_kl_authors_ip"
    from dataclasses import replace

    from flair_lib.artifact.profiles import get_profile

    quick, spec = get_profile("quick"), experiments.LifelongSpec("inverted_pendulum")
    key, _ = experiments.lifelong_checkpoint(quick, spec)
    assert key != experiments.lifelong_checkpoint(quick, replace(spec, kl="authors_ip"))[0]
    with pytest.raises(ValueError, match="kl: expected one of ours, authors_ip, authors_flair_eval, got 'knn'"):
        experiments.config_from_profile("inverted_pendulum", "quick", kl="knn")


def test_the_inventory_lists_a_finished_runs_baselines_under_the_keys_prepare_trains(demos, monkeypatch):
    """``flair cache keys`` (and so ``flair cache pack``) names each comparison's baselines once FLAIR's run is
    finished, with the keys ``prepare`` checks and trains; before that they wait for the run."""
    from types import SimpleNamespace

    from flair_lib.artifact import experiments
    from flair_lib.artifact.profiles import get_profile
    from flair_lib.artifact.studies import table4_policy_metrics as t4

    P = get_profile("smoke")
    learner = SimpleNamespace(demos=demos, demo_ids=[0, 1],
                              records=[{"mixture_episodes": 5, "airl_episodes": 20, "msrd_episodes": 3}] * 2)
    monkeypatch.setattr(experiments, "lifelong_checkpoint", lambda P, spec: (f"run-{spec.seed}", None))
    monkeypatch.setattr(t4, "_learner", lambda P, d, seed, progress=True: learner)
    monkeypatch.setattr(experiments, "lifelong_finished", lambda P, spec: False)
    monkeypatch.setattr(experiments, "arrivals", lambda P, spec: len(demos))
    waiting = [a for a in t4.artefacts(P) if a.kind == "baseline"]
    assert waiting and all(a.key is None and "comparison: FLAIR" in a.waits for a in waiting)

    monkeypatch.setattr(experiments, "lifelong_finished", lambda P, spec: True)
    listed = {a.key for a in t4.artefacts(P) if a.kind == "baseline"}
    trained = []
    monkeypatch.setattr(t4, "_made", lambda key: trained.append(key))
    monkeypatch.setattr(t4.pipeline_tasks.parallel, "runner", lambda parallel: lambda fn, tasks, what, after: None)
    t4.prepare(P, list(P.comparison.domains), batch=True)
    assert None not in listed and listed == set(trained)
    per_run = len(demos) + 1  # AIRL per arrival and MSRD; pooled AIRL once per domain, at seed 0
    assert len(listed) == sum(t4.seeds_of(P, d) * per_run + 1 for d in P.comparison.domains)


def test_the_lifelong_runs_new_strategies_are_figure9s_airl_entries(monkeypatch):
    """Figure 9 lists (and so ``flair cache pack`` carries) each IP demonstration's AIRL strategy under the key the
    lifelong loop trains a new strategy with: a run's AIRL entries are among them."""
    from conftest import make_demoset

    from flair_lib.artifact import experiments
    from flair_lib.artifact.profiles import get_profile
    from flair_lib.artifact.studies import figure9_threshold_roc as f9
    from flair_lib.base.provenance import used_since

    P, ds = get_profile("smoke"), make_demoset(n_demos=2, per_demo=1, domain="inverted_pendulum")
    monkeypatch.setattr(experiments, "load_demos", lambda *a, **k: ds)
    mark = len(used_since())
    experiments.lifelong(P, experiments.LifelongSpec("inverted_pendulum"), progress=False)
    trained = {key for kind, key in used_since(mark) if kind == "airl"}
    listed = {a.key for a in f9.artefacts(P) if a.kind == "airl"}
    assert trained and trained <= listed and len(listed) == ds.n_demonstrations
