"""The claims ledger: complete, well-formed, and its verdicts follow from the results files."""

from __future__ import annotations

import pytest

from flair_lib.artifact.claims import Claim, ClaimsError, assess, conditions, ledger, load_claims
from flair_lib.artifact.profiles import get_profile
from flair_lib.artifact.publish.ledger_pages import render_claims as render_markdown
from flair_lib.artifact.results import Run


def test_every_claim_is_well_formed_and_there_are_enough():
    claims = load_claims()
    assert len(claims) >= 30
    sources = " ".join(c.source for c in claims)
    for needed in ("Table 1", "§1.4", "Table 2", "Table 4", "Table 5", "Table 6", "§3.5.2", "Figure 9", "§3.5.6"):
        assert needed in sources, needed


def test_named_examples_are_in_the_ledger():
    by_id = {c.id: c for c in load_claims()}
    assert by_id["S1.4.t.task.best_vs_scratch"].paper == 5.06
    assert by_id["T2.random_search"].paper == pytest.approx(2.78, abs=0.01)
    assert by_id["T2.cmaes"].paper == pytest.approx(18.69, abs=0.01)
    assert by_id["F9.auc"].paper == 0.92
    assert by_id["T6.without_bcd.cosine_distance"].paper == 0.43
    assert by_id["T6.with_bcd.cosine_distance"].paper == 0.03


def _claim(**kw):
    base = dict(id="x", source="s", text="t", paper=10.0, notebook="nb", key="a", tol=0.1)
    base.update(kw)
    return Claim(**base)


@pytest.mark.parametrize(
    "values, verdict",
    [
        ({"a": 10.5, "b": 1.0}, "reproduced"),
        ({"a": 20.0, "b": 1.0}, "same direction"),
        ({"a": 0.5, "b": 1.0}, "not reproduced"),
        ({"a": 10.5, "b": 20.0}, "not reproduced"),  # close in value, but the qualitative claim fails
        ({"b": 1.0}, "not yet run"),
    ],
)
def test_verdicts(values, verdict):
    c = _claim(direction=("a", ">", "b"))
    assert assess(c, values, "quick").verdict == verdict


def test_absolute_tolerance_and_numeric_direction():
    c = _claim(paper=0.92, tol=None, abs_tol=0.05, direction=("a", ">", 0.8))
    assert assess(c, {"a": 0.9}, "quick").verdict == "reproduced"
    assert assess(c, {"a": 0.85}, "quick").verdict == "same direction"
    assert assess(c, {"a": 0.6}, "quick").verdict == "not reproduced"


def test_a_lower_bound_stands_in_for_a_target_never_reached():
    c = _claim(lower_bound="bound", direction=("a", ">", "b"))
    # the bound lies below the tolerance's top and above b: undecided, with the direction proved
    a = assess(c, {"bound": 8.0, "b": 5.0}, "quick")
    assert (a.verdict, a.ours, a.bound, a.direction_holds) == ("never reached", 8.0, True, True)
    assert "> 8" in render_markdown([a]) and "never reached <small>(direction holds)</small>" in render_markdown([a])
    # a bound already beyond the tolerance settles it, and proves the direction
    assert assess(c, {"bound": 30.0, "b": 5.0}, "quick").verdict == "same direction"
    # a bound below b proves nothing about the direction
    assert assess(c, {"bound": 8.0, "b": 9.0}, "quick").direction_holds is None
    assert assess(c, {"bound": 30.0, "b": 40.0}, "quick").verdict == "not reproduced"
    # the value itself, where present, wins over the bound
    assert assess(c, {"a": 10.2, "bound": 30.0, "b": 5.0}, "quick").verdict == "reproduced"
    assert assess(c, {"b": 5.0}, "quick").verdict == "not yet run"


def test_a_value_over_fewer_domains_than_the_papers_says_which_it_covers():
    returns = _claim(scope="s.domains")  # the paper's value averages its comparison's three domains
    one = {"a": 10.0, "s": {"domains": ["inverted_pendulum"]}}
    a = assess(returns, one, "paper")
    assert a.verdict == "reproduced" and a.covers == "Inverted Pendulum only"
    assert "Inverted Pendulum only" in render_markdown([a])
    every = {"a": 10.0, "s": {"domains": ["bipedal_walker", "inverted_pendulum", "lunar_lander"]}}
    assert assess(returns, every, "paper").covers is None
    assert assess(returns, {"a": 10.0}, "paper").covers is None  # a file from before the study logged them
    episodes = _claim(scope="s.domains", paper_scope=("lunar_lander", "bipedal_walker"))
    assert assess(episodes, {"a": 10.0, "s": {"domains": ["lunar_lander"]}}, "paper").covers == "Lunar Lander only"
    assert assess(episodes, {"a": 10.0, "s": {"domains": ["bipedal_walker", "lunar_lander"]}}, "paper").covers is None
    by_id = {c.id: c for c in load_claims()}
    assert by_id["ABS.returns"].scope == by_id["ABS.episodes"].scope == "summary.domains"


@pytest.mark.parametrize("extra, message", [('paper_scope = "lunar_lander"\nscope = "d"\n', "expected a list"),
                                            ('paper_scope = ["lunar_lander"]\n', "needs 'scope'")])
def test_a_bad_paper_scope_is_a_clear_error(tmp_path, extra, message):
    p = tmp_path / "claims.toml"
    p.write_text('[[claim]]\nid = "a"\nsource = "s"\ntext = "t"\npaper = 1\nnotebook = "n"\nkey = "k"\ntol = 0.1\n'
                 + extra)
    with pytest.raises(ClaimsError, match=f"claim #1 \\(a\\): field 'paper_scope'.*{message}"):
        load_claims(p)


def test_a_significant_difference_the_wrong_way_does_not_hold_the_papers_direction():
    """The paper's z claims say FLAIR's correlation is *higher*: a small two-sided p with FLAIR lower fails."""
    zs = [c for c in load_claims() if c.id.startswith("S3.5.2.") and ".z_" in c.id]
    assert len(zs) == 6
    for c in zs:
        d, b = c.key.split(".")[0], c.key.rsplit("_", 1)[1]
        lower = {d: {f"z_flair_vs_{b}": -7.0, f"p_flair_vs_{b}": 1e-10}}
        higher = {d: {f"z_flair_vs_{b}": 7.0, f"p_flair_vs_{b}": 1e-10}}
        assert assess(c, lower, "quick").direction_holds is False
        assert assess(c, higher, "quick").direction_holds is True
    # the user study's paired t-tests: a reversed difference with a small p fails too
    ts = {c.id: c for c in load_claims() if c.id.startswith("S1.4.t.")}
    c = ts["S1.4.t.strategy.best_vs_scratch"]
    reversed_ = {"posthoc": {"strategy": {"best_vs_scratch": {"t": -6.45, "p_holm": 1e-9}}}}
    assert assess(c, reversed_, "quick").direction_holds is False
    # a list of conditions is checked as a whole when the file is read
    assert all(len(cond) == 3 for c in ts.values() for cond in conditions(c))


def test_ledger_reads_results_files_and_prefers_faithful_profiles(tmp_path):
    c = _claim(notebook="demo_nb", key="v")
    for prof, value in (("smoke", 0.0), ("quick", 10.2)):
        run = Run("demo_nb", get_profile(prof), root=tmp_path / prof)
        run.log("v", value)
        run.save()
    (a,) = ledger([c], results_root=tmp_path)
    assert (a.profile, a.ours, a.verdict) == ("quick", 10.2, "reproduced")
    md = render_markdown([a])
    assert "<small>`x`</small>" in md and "reproduced" in md and "results/quick/demo_nb.json" in md


def test_ledger_without_results_says_not_yet_run(tmp_path):
    rows = ledger(results_root=tmp_path)
    assert rows and all(a.verdict == "not yet run" for a in rows)
    assert "not yet run" in render_markdown(rows)


def test_a_direction_of_several_conditions_must_all_hold():
    c = _claim(direction=(("a", ">", 0), ("p", "<", 0.05)))
    assert assess(c, {"a": 10.2, "p": 0.01}, "quick").verdict == "reproduced"
    assert assess(c, {"a": 10.2, "p": 0.2}, "quick").verdict == "not reproduced"
    assert assess(c, {"a": 10.2}, "quick").direction_holds is None


def test_bad_claims_file(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('[[claim]]\nid = "a"\nsource = "s"\ntext = "t"\npaper = "big"\nnotebook = "n"\nkey = "k"\ntol = 0.1\n')
    with pytest.raises(ValueError, match="field 'paper': expected a finite number"):
        load_claims(p)


def test_results_record_their_artefacts_and_go_stale_when_a_version_is_bumped(tmp_path, monkeypatch):
    import json

    from flair_lib.artifact.catalogue.inventory import stale_reasons
    from flair_lib.artifact.results import check_all
    from flair_lib.base import cache, provenance
    from flair_lib.rl import experts

    monkeypatch.setattr(provenance, "_USED", [])
    provenance.note_use("expert", "abc")
    run = Run("demo_nb", get_profile("quick"), root=tmp_path / "quick")
    run.log("v", 10.2)
    doc = json.loads(run.save().read_text())
    assert doc["artefacts"] == [{"kind": "expert", "key": "abc", "version": experts.EXPERT_VERSION}]
    assert stale_reasons(doc) == []
    c = _claim(notebook="demo_nb", key="v")
    assert ledger([c], results_root=tmp_path)[0].stale == ()
    monkeypatch.setitem(cache.KINDS, "expert", experts.EXPERT_VERSION + 1)  # the code now declares version 3
    (a,) = ledger([c], results_root=tmp_path)
    assert a.verdict == "reproduced" and a.stale and "made at version" in a.stale[0]
    md = render_markdown([a])
    assert "<small>(**stale**)</small>" in md and "results/quick/demo_nb.json" in md
    errors, stale = check_all(tmp_path)
    assert errors == [] and len(stale) == 1
    monkeypatch.undo()
    assert stale_reasons({**doc, "settings": {**doc["settings"], "seed": 1}})  # another profile setting
    assert stale_reasons({k: v for k, v in doc.items() if k != "artefacts"})  # made before keys were recorded
    (tmp_path / "quick" / "broken.json").write_text("{not json")
    errors, _ = check_all(tmp_path)
    assert len(errors) == 1 and "broken.json" in errors[0]


def test_a_result_goes_stale_only_when_a_profile_section_its_notebook_reads_changes(tmp_path, monkeypatch):
    import json
    from dataclasses import fields

    from flair_lib.base import provenance

    monkeypatch.setattr(provenance, "_USED", [])  # the artefacts earlier tests used are not this run's

    from flair_lib.artifact.catalogue.inventory import stale_reasons
    from flair_lib.artifact.catalogue.studies import declared
    from flair_lib.artifact.profiles import Profile
    from flair_lib.artifact.publish.notebooks import toc_notebooks

    sections = {f.name for f in fields(Profile)}
    for nb in toc_notebooks():
        assert declared(nb).reads is not None, f"{nb}: declare the profile sections it reads"
        assert set(declared(nb).reads) <= sections
    doc = json.loads(Run("kl_estimator_validation", get_profile("quick"), root=tmp_path).save().read_text())
    other = {**doc["settings"], "demos": {**doc["settings"]["demos"], "selection_episodes": -1}}
    assert stale_reasons({**doc, "settings": other}) == []
    mine = {**doc["settings"], "kl_validation": {**doc["settings"]["kl_validation"], "seeds": -1}}
    (why,) = stale_reasons({**doc, "settings": mine})
    assert "kl_validation" in why
    assert stale_reasons({**doc, "notebook": "unlisted_nb", "settings": other})  # unlisted: every section


def test_a_field_only_table6_reads_leaves_the_other_readers_of_its_section_current():
    from dataclasses import fields

    from flair_lib.artifact import profiles
    from flair_lib.artifact.catalogue import studies

    settings = profiles.get_profile("paper").to_dict()
    owners = studies.field_readers()
    assert owners[("lifelong", "table6_runs")] == ("table6_bcd_ablation",)
    assert owners[("lifelong", "check_iterations")] == ("table6_bcd_ablation", "table6_bcd_fall")
    for (section, name), readers in owners.items():
        assert name in {f.name for f in fields(type(getattr(profiles.get_profile("paper"), section)))}
        changed = {**settings, section: {**settings[section], name: "another value"}}
        for nb in ("figure9_threshold_roc", *readers):
            same = studies.settings_read_by(nb, changed) == studies.settings_read_by(nb, settings)
            assert same == (nb not in readers), (section, name, nb)


def test_a_keyed_field_leaves_settings_current_and_changes_its_domains_keys_only():
    """Bipedal Walker's diversity weight enters its skills' key: an IP result stays current, and a BW
    result is stale through its set's key, not through the settings every demos reader records."""
    from dataclasses import replace

    from flair_lib.artifact import demo_sets, profiles
    from flair_lib.artifact.catalogue import studies

    P = profiles.get_profile("quick")
    settings = P.to_dict()
    for section, name in profiles.KEYED_FIELDS:
        changed = {**settings, section: {**settings[section], name: {"bipedal_walker": "another value"}}}
        for nb in ("demonstrations", "table4_policy_metrics", "figure8_scalability"):
            assert studies.settings_read_by(nb, changed) == studies.settings_read_by(nb, settings), (name, nb)
    other = replace(P, demos=replace(P.demos, diversity_weight={**P.demos.diversity_weight, "bipedal_walker": 1.0}))
    for domain in demo_sets.CONTROL_DOMAINS:
        moved = demo_sets.set_key(domain, "diayn", P) != demo_sets.set_key(domain, "diayn", other)
        assert moved == (domain == "bipedal_walker"), domain


def test_claims_json_has_a_stale_field(tmp_path, monkeypatch, capsys):
    import json

    from flair_lib.artifact.cli import main

    monkeypatch.setenv("FLAIR_RESULTS", str(tmp_path))
    assert main(["claims", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert rows and all(r["stale"] is False and r["covers"] is None for r in rows)


def test_results_say_how_they_were_made_and_the_ledger_marks_interactive_ones(tmp_path, monkeypatch, capsys):
    import json

    from flair_lib.artifact.profiles import default_profile

    monkeypatch.delenv("FLAIR_EXECUTION", raising=False)
    run = Run("demo_nb", get_profile("smoke"), root=tmp_path / "smoke")
    assert "profile 'smoke'" in capsys.readouterr().out and "no readable results at smoke yet" in run.banner()
    run.log("v", 10.2)
    assert json.loads(run.save().read_text())["execution"] == "interactive"
    assert "took" in Run("demo_nb", get_profile("smoke"), root=tmp_path / "smoke").banner()
    (a,) = ledger([_claim(notebook="demo_nb", key="v")], results_root=tmp_path)
    assert a.execution == "interactive" and ", interactive)" in render_markdown([a])
    capsys.readouterr()
    monkeypatch.setenv("FLAIR_EXECUTION", "papermill")
    run = Run("demo_nb", get_profile("smoke"), root=tmp_path / "smoke")
    run.log("v", 10.2)
    run.save()
    assert capsys.readouterr().out == ""  # no banner under the runners
    (a,) = ledger([_claim(notebook="demo_nb", key="v")], results_root=tmp_path)
    assert a.execution == "papermill" and ", interactive)" not in render_markdown([a])
    monkeypatch.setenv("FLAIR_PROFILE", "smoke")
    assert default_profile() == "smoke"
    monkeypatch.setenv("FLAIR_PROFILE", "fast")
    with pytest.raises(ValueError, match="FLAIR_PROFILE='fast'"):
        default_profile()


def test_results_record_their_numerics_and_the_ledger_marks_unpinned_ones(tmp_path):
    import json

    run = Run("demo_nb", get_profile("quick"), root=tmp_path / "quick")
    run.log("v", 10.2)
    doc = json.loads(run.save().read_text())
    rec = doc["environment"]["numerics"]
    assert rec["mode"] == "pinned" and rec["kernels"]["torch_cpu_capability"] == "AVX2" and rec["cpu"]["simd"]
    assert {"numpy", "scipy", "torch", "mujoco"} <= set(rec["versions"])
    c = _claim(notebook="demo_nb", key="v")
    (a,) = ledger([c], results_root=tmp_path)

    def row(md: str) -> str:  # the claim's row (its verdict may also say stale: under xdist the worker's
        return next(line for line in md.splitlines() if "<small>`x`</small>" in line)  # other artefacts count)

    assert a.numerics == "pinned" and "numerics" not in row(render_markdown([a]))
    rec["mode"] = "native"  # as a FLAIR_NUMERICS=native run records itself
    (tmp_path / "quick" / "demo_nb.json").write_text(json.dumps(doc))
    (a,) = ledger([c], results_root=tmp_path)
    md = render_markdown([a])
    assert a.numerics == "native" and "native numerics)</small> |" in row(md)
    assert "results/quick/demo_nb.json` (native)" in md
    del doc["environment"]["numerics"]  # a file from before numerics were recorded: made with the pin's kernels
    (tmp_path / "quick" / "demo_nb.json").write_text(json.dumps(doc))
    assert ledger([c], results_root=tmp_path)[0].numerics == "pinned"


def _write(tmp_path, notebook: str, values: dict, profile: str = "quick") -> None:
    run = Run(notebook, get_profile(profile), root=tmp_path / profile)
    for k, v in values.items():
        run.log(k, v)
    run.save()


def test_competence_rules_make_a_verdict_underpowered_and_cause_rules_say_why(tmp_path):
    from flair_lib.artifact.claims import Cause, Competence

    _write(tmp_path, "demo_nb", {"v": 20.0, "ip.flair.return": -1400.0, "w": 20.0})
    _write(tmp_path, "demos_nb", {"inverted_pendulum.random_return": -1500.0, "inverted_pendulum.return_min": -2.0})
    falls = Competence(claims=("T4.*",), notebook="demo_nb", returns=("ip.flair.return",),
                       reference="demos_nb:inverted_pendulum", min_normalised=0.9, why="policies fall")
    told = Cause(claims=("T6.*",), cause="training", why="BCD's optimiser", evidence="table6_bcd_ablation")
    claims = [_claim(id="T4.a", notebook="demo_nb", key="v"), _claim(id="T6.a", notebook="demo_nb", key="w"),
              _claim(id="F9.a", notebook="demo_nb", key="w"), _claim(id="T4.b", notebook="demo_nb", key="v",
                                                                     paper=20.0)]
    under, trained, unexplained, lucky = ledger(claims, results_root=tmp_path, rules=([falls], [told]))
    assert under.verdict == "underpowered" and under.cause == "underpowered" and under.evidence == "demo_nb"
    assert "policies fall: normalised return of ip.flair.return 0.07 < 0.9" in under.why
    assert lucky.verdict == "underpowered"  # a value within tolerance from learners that do not work says nothing
    assert (trained.verdict, trained.cause, trained.why) == ("not reproduced", "training", "BCD's optimiser")
    assert (unexplained.cause, unexplained.why) == ("unexplained", None)
    md = render_markdown([under, trained, unexplained])
    assert "1 underpowered, 1 training, 1 unexplained" in md and "[training](notebooks/table6_bcd_ablation.ipynb)" in md
    _write(tmp_path, "demo_nb", {"v": 20.0, "ip.flair.return": -2.5, "w": 20.0})  # now they balance
    (a,) = ledger(claims[:1], results_root=tmp_path, rules=([falls], []))
    assert (a.verdict, a.cause) == ("not reproduced", "unexplained")


def test_a_share_rule_makes_a_verdict_underpowered_and_a_cause_names_measured_values(tmp_path):
    """A competence rule by share: most new strategies dropped for a mixture is a learner that does not work
    at this profile; a cause's ``{notebook:key}`` is that value at the claim's profile."""
    from flair_lib.artifact.claims import Cause, Competence

    _write(tmp_path, "demo_nb", {"v": 2.0, "bw.dropped": 6, "bw.trained": 7, "w": 1.0})
    _write(tmp_path, "demos_nb", {"bw.return_min": -71.4})
    dropped = Competence(claims=("F8.bw.s",), notebook="demo_nb", share=("bw.dropped", "bw.trained"), max_share=0.5,
                         why="new strategies dropped")
    scale = Cause(claims=("F8.bw.r",), cause="demonstrations", evidence="demos_nb",
                  why="ours return {demos_nb:bw.return_min}; theirs {demos_nb:bw.absent}")
    claims = [_claim(id="F8.bw.s", notebook="demo_nb", key="v", paper=5.0),
              _claim(id="F8.bw.r", notebook="demo_nb", key="w", paper=-7064.0)]
    s, r = ledger(claims, results_root=tmp_path, rules=([dropped], [scale]))
    assert (s.verdict, s.cause) == ("underpowered", "underpowered")
    assert s.why == "new strategies dropped: 6 of 7, more than a share of 0.5"
    assert (r.cause, r.why) == ("demonstrations", "ours return -71.4; theirs not measured")
    _write(tmp_path, "demo_nb", {"v": 2.0, "bw.dropped": 3, "bw.trained": 7, "w": 1.0})  # most kept now
    (s,) = ledger(claims[:1], results_root=tmp_path, rules=([dropped], []))
    assert (s.verdict, s.cause) == ("not reproduced", "unexplained")


def test_every_measured_value_a_cause_names_is_in_a_committed_result():
    from flair_lib.artifact.claims import MEASURED, load_rules
    from flair_lib.artifact.results import get_path, load_results

    named = [m.groups() for rule in load_rules().causes for m in MEASURED.finditer(rule.why)]
    assert named  # the check below has something to check
    for nb, key in named:
        docs = [d for p in ("quick", "paper") if (d := load_results(nb, p)) is not None]
        found = []
        for d in docs:
            try:
                found.append(get_path(d["values"], key))
            except KeyError:
                pass
        assert found, f"{{{nb}:{key}}}: in no committed result"


def test_a_variant_that_reproduces_the_paper_is_the_cause_and_its_value_stands_beside_ours(tmp_path):
    from flair_lib.artifact.claims import Cause, Variant

    _write(tmp_path, "demo_nb", {"w": 20.0, "u": 1.0, "variants.theirs.w": 10.5, "variants.theirs.u": 2.0,
                                 "variants.other.w": 30.0})
    theirs = Variant(claims=("T6.*",), name="their evaluation", prefix="variants.theirs.", cause="evaluation",
                     evidence="table6_bcd_ablation")
    other = Variant(claims=("T6.*",), name="another", prefix="variants.other.", cause="estimator", evidence="e")
    told = Cause(claims=("T6.*",), cause="training", why="BCD's optimiser", evidence="t")
    claims = [_claim(id="T6.a", notebook="demo_nb", key="w"),  # paper 10: theirs reproduces it
              _claim(id="T6.b", notebook="demo_nb", key="w", direction=("w", ">", "u")),  # theirs: 10.5 > 2
              _claim(id="T6.c", notebook="demo_nb", key="w", direction=("w", "<", "u")),  # theirs: direction fails
              _claim(id="F9.a", notebook="demo_nb", key="w")]  # no variant matches
    a, b, c, d = ledger(claims, results_root=tmp_path, rules=([], [told], [other, theirs]))
    assert (a.verdict, a.ours, a.cause, a.evidence) == ("not reproduced", 20.0, "evaluation", "table6_bcd_ablation")
    assert a.variants == (("another", 30.0, "not reproduced"), ("their evaluation", 10.5, "reproduced"))
    assert a.why.startswith("their evaluation gives 10.5, within the tolerance") and "another gives 30" in a.why
    assert b.cause == "evaluation"
    assert c.cause == "training" and "their evaluation gives 10.5 (not reproduced)" in c.why
    assert (d.cause, d.variants) == ("unexplained", ())
    _write(tmp_path, "demo_nb", {"w": 20.0})  # a results file without the variant's values: nothing to say
    (a,) = ledger(claims[:1], results_root=tmp_path, rules=([], [], [theirs]))
    assert (a.cause, a.variants, a.why) == ("unexplained", (), None)


def test_every_committed_verdict_short_of_reproduced_has_a_cause():
    rows = ledger()
    assert [a.claim.id for a in rows if a.verdict not in ("reproduced", "not yet run") and not a.cause] == []
    assert all(a.cause is None for a in rows if a.verdict == "reproduced")


def test_bad_rules_are_clear_errors(tmp_path):
    from flair_lib.artifact.claims import load_rules

    p = tmp_path / "c.toml"
    p.write_text('[[cause]]\nclaims = ["T6.*"]\ncause = "luck"\nwhy = "w"\nevidence = "e"\n')
    with pytest.raises(ValueError, match="cause #1: field 'cause': expected one of underpowered, estimator"):
        load_rules(p)
    p.write_text('[[competence]]\nclaims = ["T4.*"]\nnotebook = "n"\nreturns = ["a"]\nreference = "demos"\n'
                 'min_normalised = 0.9\nwhy = "w"\n')
    with pytest.raises(ValueError, match="competence #1: field 'reference': expected 'notebook:prefix'"):
        load_rules(p)
    p.write_text('[[competence]]\nclaims = ["F8.*"]\nnotebook = "n"\nshare = ["a", "b"]\nreturns = ["a"]\n'
                 'why = "w"\n')
    with pytest.raises(ValueError, match="competence #1: expected the fields returns, reference, min_normalised or "
                                         "the fields share, max_share, found returns, share"):
        load_rules(p)
    p.write_text('[[competence]]\nclaims = ["F8.*"]\nnotebook = "n"\nshare = ["a"]\nmax_share = 0.5\nwhy = "w"\n')
    with pytest.raises(ValueError, match="competence #1: field 'share': expected two keys"):
        load_rules(p)


def test_the_claims_page_groups_by_the_papers_tables_and_the_front_page_gives_the_verdict(tmp_path):
    from flair_lib.artifact.publish.ledger_pages import render_front

    _write(tmp_path, "table4_policy_metrics", {"summary.return_improvement_pct": 50.0})
    rows = ledger(results_root=tmp_path)
    md = render_markdown(rows)
    assert "## Table 2: which optimiser finds the best policy mixture?" in md
    assert "[Table 2](notebooks/table2_mixture_optimisers.ipynb)" in md
    assert md.index("## The abstract's headline results") < md.index("## Table 2")
    assert "| claim | paper | ours | verdict | why |" in md and "## `" not in md
    front = render_front(rows, results_root=tmp_path)
    assert "## The verdict so far" in front and "{doc}`claims`" in front
    assert "1 from `quick`" in front
    assert "| FLAIR's policy returns are on average 57% better than the baselines' | 57 | 50.0 at quick" in front
    assert "FLAIR needs on average 78% fewer episodes" in front and "not yet run |" in front


def test_the_table6_run_variants_name_runs_that_differ_from_ours_as_their_cause_says():
    # a [[variant]] reading another run's values (prefix "<run>.") is dead if no run has that name, and its cause
    # must be what that run changes: here its training alone
    from flair_lib.artifact.claims import load_rules
    from flair_lib.artifact.studies.table6_bcd_ablation import RUNS

    runs = {r.short: r for r in RUNS}
    seen = set()
    for rule in load_rules().variants:
        if rule.evidence != "table6_bcd_ablation" or rule.prefix.startswith("variants."):
            continue
        r = runs[rule.prefix.rstrip(".")]
        assert (r.domain, r.demos) == ("inverted_pendulum", "diayn")
        assert rule.cause == "training" and r.training != "ours" and r.kl == "ours"
        seen.add(r.short)
    assert seen == {"ip_training_authors"}


def test_a_variant_found_only_at_another_profile_is_shown_but_is_no_cause(tmp_path):
    from flair_lib.artifact.claims import Cause, Variant

    theirs = Variant(claims=("T6.*",), name="their training", prefix="theirs.", cause="training", evidence="e")
    told = Cause(claims=("T6.*",), cause="estimator", why="our KL", evidence="t")
    _write(tmp_path, "demo_nb", {"w": 20.0}, profile="paper")  # the ledger's profile: no variant value
    _write(tmp_path, "demo_nb", {"w": 30.0, "theirs.w": 10.5}, profile="quick")  # reproduced, at another budget
    (a,) = ledger([_claim(id="T6.a", notebook="demo_nb", key="w")], results_root=tmp_path, rules=([], [told], [theirs]))
    assert (a.profile, a.ours, a.variants) == ("paper", 20.0, ())
    assert a.elsewhere == (("their training", 10.5, "reproduced", "quick"),)
    assert a.cause == "estimator" and a.why == "our KL; at quick, their training gives 10.5 (reproduced)"
