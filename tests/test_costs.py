"""The Reproducing page's cost estimates: the counts follow the settings, and the page says they are estimates."""

from __future__ import annotations

from collections import Counter
from dataclasses import replace

import pytest

from flair_lib.artifact.catalogue.studies import cost_models
from flair_lib.artifact.pipeline import costs
from flair_lib.artifact.profiles import Lifelong, get_profile
from flair_lib.artifact.publish.book import estimates_markdown
from flair_lib.artifact.results import Run
from flair_lib.artifact.studies import figure8_scalability as figure8
from flair_lib.flair import baselines

IP = "inverted_pendulum"


def _lf():
    return Lifelong(airl_iterations=dict.fromkeys(costs.CONTROL, 10), msrd_iterations=dict.fromkeys(costs.CONTROL, 2),
                    cap=dict.fromkeys(costs.CONTROL, 5), start_msrd=2)


def test_a_lifelong_run_counts_every_arrival_as_new_and_msrd_over_the_strategies_kept():
    run = costs.lifelong_run(_lf(), IP, 4)
    assert run[("airl", IP)] == 4 * 10 + 2 * (2 + 3 + 4)  # MSRD after arrivals 2, 3 and 4
    assert run[("candidate", IP)] == 3 * 5  # no search for the first arrival
    assert costs.lifelong_run(_lf(), IP, 4, strategies=2)[("airl", IP)] == 40 + 2 * (2 + 2 + 2)


def test_the_baselines_get_the_iterations_table4_gives_them():
    P = get_profile("quick")
    lf, n = P.comparison.lifelong, P.comparison.demonstrations
    flair, baselines_stage = costs.comparison(P, IP, batch=True)
    episodes = costs.flair_episodes(flair[0], lf, IP, P.learning.episodes)
    its = baselines.matched_iterations(int(episodes), n, P.learning.episodes)
    seeds = P.comparison.seeds
    assert len(flair) == seeds and len(baselines_stage) == (n + 1) * seeds + 1
    assert baselines_stage[0][("airl", IP)] == its  # one AIRL per demonstration
    assert baselines_stage[n][("airl", IP)] == its * n  # MSRD: its iterations over n strategies


def test_wall_time_is_bounded_by_the_longest_training_of_each_stage():
    units = {("airl", IP): 1.0}
    work = [[Counter({("airl", IP): 3}), Counter({("airl", IP): 1})], [Counter({("airl", IP): 2})]]
    est = costs.estimate(work, units, cores=(2, 64))
    assert est["cpu_s"] == 6
    assert est["wall_s_2"] == max(4 / 2, 3) + 2 and est["wall_s_64"] == 3 + 2


def test_the_page_says_it_extrapolates_and_from_what(tmp_path):
    names = list(cost_models()) + ["kl_estimator_validation"]
    assert "No `rollout_throughput` results with cost units yet" in estimates_markdown(names, tmp_path)
    old = Run("rollout_throughput", get_profile("quick"), root=tmp_path / "quick")  # made before the units
    old.log("inverted_pendulum.engine_single_steps_per_s", 1.0)
    old.save()
    assert "No `rollout_throughput` results with cost units yet" in estimates_markdown(names, tmp_path)
    run = Run("rollout_throughput", get_profile("smoke"), root=tmp_path / "smoke")
    for d in costs.CONTROL:
        run.log(f"units.{d}.airl_iteration_s", 1.0)
        run.log(f"units.{d}.candidate_s", 0.01)
    run.save()
    md = estimates_markdown(names, tmp_path)
    assert "Extrapolated, not measured" in md and "| table4_policy_metrics |" in md
    assert "Not modelled" in md and "kl_estimator_validation" in md
    # paper asks for more than quick, quick more than smoke
    row = next(line for line in md.splitlines() if line.startswith("| table4_policy_metrics |"))
    smoke, quick, paper = (float(x) for x in row.split("|")[2:5])
    assert smoke < quick < paper


def test_units_missing_from_the_results_name_the_field():
    with pytest.raises(ValueError, match="field 'units'"):
        costs.units_from({"units": {IP: {"airl_iteration_s": 1.0}}})


def test_a_run_that_missed_its_task_workers_cpu_says_so():
    from flair_lib.artifact.publish.book import WORKERS_MISSED_SINCE, _cpu_cells

    counted = {"cpu_time_s": 7200.0, "started": WORKERS_MISSED_SINCE, "cpu_time_counts_task_workers": True}
    assert _cpu_cells(counted) == ("2.00", "60.0 min / 7.5 min / 1.9 min")
    assert _cpu_cells({**counted, "cpu_time_counts_task_workers": None}) == ("2.00, its task workers not counted", "—")
    assert _cpu_cells({"cpu_time_s": 7200.0, "started": "2026-12-20T23:21:34+00:00"})[0] == "2.00"  # spawned: counted
    assert _cpu_cells({"started": WORKERS_MISSED_SINCE}) == ("not recorded", "—")


def test_figure8_expected_trains_one_strategy_per_base_skill_and_is_below_its_bound():
    P = get_profile("paper")
    base, S = P.demos.scalability_base, P.scalability
    bound, expected = figure8.cost(P)[0], figure8.cost(P, expected=True)[0]
    lf = S.lifelong or P.lifelong
    for b, e, d in zip(bound, expected, S.domains, strict=True):
        # the same MSRD and searches; AIRL for the base skills only
        assert b[("airl", d)] - e[("airl", d)] == (S.max_demos or base + P.demos.scalability_mixtures) * \
            lf.airl_iterations[d] - base * lf.airl_iterations[d]
        assert b[("candidate", d)] == e[("candidate", d)]


def test_every_study_with_a_training_declares_its_cost_and_the_models_are_collected_from_them():
    from flair_lib.artifact.catalogue.studies import STUDIES, declared, study

    models = cost_models()
    assert set(models) == {"demonstrations", "airl_learning_curves", "table2_mixture_optimisers",
                           "table4_policy_metrics", "task_reward_correlation", "infogail_comparison",
                           "table6_bcd_ablation", "table6_bcd_fall", "figure8_scalability", "figure9_threshold_roc"}
    assert all(models[nb] is study(nb).cost for nb in models)
    assert [nb for nb in STUDIES if declared(nb).expected_cost] == ["figure8_scalability"]


def test_the_gpo_table_comes_from_the_last_bench(tmp_path):
    import json

    from flair_lib.artifact.publish.book import gpo_markdown

    assert "not been measured" in gpo_markdown(tmp_path)
    values = {"gpo_300_ours_batch_cpu_s": 5.0, "gpo_300_refit_every_batch_cpu_s": 12.5,
              "gpo_2000_ours_batch_cpu_s": 100.0, "gpo_2000_refit_every_batch_cpu_s": 650.0,
              "gpo_40_searches_ours_cpu_h": 28.4, "gpo_40_searches_refit_every_cpu_h": 153.3}
    (tmp_path / "bench.json").write_text(json.dumps({"created": "2026-12-22T12:41:06", "values": values,
                                                     "settings": {"gpo_searches": 40, "gpo_batch": 30}}))
    md = gpo_markdown(tmp_path)
    assert "(2026-12-22)" in md and "| 300 | 5.0 s | 12.5 s | 2.5 |" in md
    assert "| 2,000 | 100.0 s | 650.0 s | 6.5 |" in md
    assert "| 40 searches to 2,000 | 28.4 CPU-h | 153.3 CPU-h | |" in md


@pytest.mark.parametrize("notebook", ["table2_mixture_optimisers", "table6_bcd_ablation", "table6_bcd_fall",
                                      "figure9_threshold_roc"])
def test_what_a_study_lists_costs_what_its_cost_model_counts(notebook, tmp_path, monkeypatch):
    """Each listed artefact carries its share of the study's cost model (``flair graph`` prices the ones not
    made), so the listed costs add up to the model's count, at every profile; the listing loads nothing here
    (an empty cache and no data: what waits for inputs carries their cost too)."""
    from flair_lib.artifact.catalogue.studies import listed_artefacts

    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path))
    for name in ("smoke", "quick", "paper"):
        P = get_profile(name)
        listed = sum((a.cost for a in listed_artefacts(notebook, P)), Counter())
        assert listed == sum((t for stage in cost_models()[notebook](P) for t in stage), Counter()), name


def test_a_baselines_listed_cost_is_the_iterations_table4_gives_it():
    P = get_profile("quick")
    (flair,), stage = costs.comparison(replace(P, comparison=replace(P.comparison, seeds=1)), IP, batch=True)
    e, n = P.learning.episodes, P.comparison.demonstrations
    episodes = round(costs.flair_episodes(flair, P.comparison.lifelong, IP, e))
    assert [costs.baseline(IP, w, episodes, n, e) for w in ("airl_0", f"airl_{n - 1}", "msrd", "airl_batch")] == \
        [stage[0], stage[n - 1], stage[n], stage[n + 1]]
    its = baselines.matched_iterations(episodes, n, e)  # what Table 4's _settings trains each for
    assert [t[("airl", IP)] for t in (stage[0], stage[n], stage[n + 1])] == \
        [its, its * n, baselines.matched_iterations(episodes, 1, e)]
