"""A profile turned into the typed settings of each experiment, and the runs made from them.

The layers below take configs, never profile names; this module (and the rest of
``flair_lib.artifact``) is where a name like ``quick`` becomes numbers.
"""

from __future__ import annotations

from dataclasses import replace

from flair_lib.artifact.profiles import get_profile
from flair_lib.base.cache import load_checkpoint
from flair_lib.base.paths import cache_dir, repo_root
from flair_lib.base.provenance import note_use
from flair_lib.data import load_demoset
from flair_lib.flair.lifelong import Flair, FlairConfig, arrival_order, lifelong_key, run
from flair_lib.flair.mixture import SearchConfig
from flair_lib.irl.msrd import MSRDConfig


def load_demos(domain: str, demos: str, profile: str, make: bool = False):
    """The demonstrations FLAIR learns from: ``diayn`` (our ten, at ``profile``; recorded first only
    when ``make``), ``scalability`` (base skills and mixtures of them with their true weights,
    Figure 8) or ``reference`` (the original authors' Lunar Lander strategies, ``data/reference``)."""
    from flair_lib.artifact import demo_sets

    if demos == "diayn":
        return demo_sets.load(domain, "diayn", profile, make=make)
    if demos == "scalability":
        return demo_sets.load(domain, "scalability", profile, make=make)
    if demos == "reference" and domain == "lunar_lander":
        return load_demoset(repo_root() / "data" / "reference" / "lunar_lander_flair_original")
    raise ValueError(f"demos: expected 'diayn', 'scalability' or, for lunar_lander only, 'reference'; got {demos!r} "
                     f"for {domain}")


def run_tag(domain: str, bcd: bool = True, demos: str = "diayn", kl: str = "ours", training: str = "ours") -> str:
    """The name of a lifelong run: its checkpoint and its results file ``lifelong_<tag>.json``."""
    tag = f"{domain}{'' if demos == 'diayn' else '_' + demos}{'' if bcd else '_no_bcd'}"
    tag = tag if kl == "ours" else f"{tag}_kl_{kl}"
    return tag if training == "ours" else f"{tag}_training_{training}"


def config_from_profile(domain: str, profile: str, bcd: bool = True, comparison: bool = False,
                        scalability: bool = False, kl: str = "ours", training: str = "ours") -> FlairConfig:
    """The loop's settings for ``domain`` at ``profile`` (``flair_lib.artifact.profiles.Lifelong``; with
    ``comparison``, ``Comparison.lifelong``, with ``scalability``, ``Scalability.lifelong``, where the
    profile sets one); ``kl``: the decision's estimator, a name of ``divergence.ESTIMATORS``; ``training``: a
    name of ``TRAININGS``."""
    from flair_lib.flair.divergence import ESTIMATORS

    if kl not in ESTIMATORS:
        raise ValueError(f"kl: expected one of {', '.join(ESTIMATORS)}, got {kl!r}")
    p = get_profile(profile)
    own = p.comparison.lifelong if comparison else p.scalability.lifelong if scalability else None
    lf, lr = own or p.lifelong, p.learning
    msrd = MSRDConfig(iterations=lf.msrd_iterations[domain], episodes_per_iteration=lr.episodes, bcd=bcd,
                      fusion_size=lr.fusion_size)
    # a new strategy's AIRL trains its strategy reward with MSRD's L2 (the authors' code)
    airl = replace(lr.airl_config(domain, lf.airl_iterations[domain]), reward_l2=msrd.strategy_l2)
    cfg = FlairConfig(airl=airl, msrd=msrd, search=SearchConfig(batch=lf.batch[domain], cap=lf.cap[domain],
                                                                epsilon=lf.epsilon[domain]),
                      rollouts=lf.rollouts[domain], start_msrd=lf.start_msrd, kl=ESTIMATORS[kl])
    return with_training(cfg, training, domain)


def _authors(cfg: FlairConfig, domain: str, table6: bool) -> FlairConfig:
    """``cfg`` with the authors' training (``AIRLConfig.as_authors``, ``MSRDConfig.as_authors``), its budgets and
    sizes kept: on Inverted Pendulum their IP code's zero weights for a new mixture's first MSRD round, on Lunar
    Lander and Bipedal Walker their Garage code's MSRD only after a new strategy and at the last arrival;
    ``table6``: with the Table 6 script's BCD loss."""
    msrd = cfg.msrd.as_authors()
    ip = domain == "inverted_pendulum"
    return replace(cfg, airl=cfg.airl.as_authors(), msrd=replace(msrd, bcd_loss="with_task") if table6 else msrd,
                   new_mixture_weights="zero_first_round" if ip else cfg.new_mixture_weights,
                   msrd_after=cfg.msrd_after if ip else "new_or_last")


# How a lifelong run trains (issue 42), ``(cfg, domain) -> cfg``: ours, one of the authors' choices at a time for
# MSRD + BCD, an experiment that keeps BCD's strategy rewards out of the policies, and the authors' whole training
TRAININGS = {
    "ours": lambda cfg, domain: cfg,
    "bcd_shared_adam": lambda cfg, domain: replace(cfg, msrd=replace(cfg.msrd, bcd_optimiser="shared",
                                                                     adam_state="per_round")),
    "bcd_with_task": lambda cfg, domain: replace(cfg, msrd=replace(cfg.msrd, bcd_loss="with_task")),
    "policy_on_task": lambda cfg, domain: replace(cfg, msrd=replace(cfg.msrd, policy_reward="task")),
    "zero_new_mixture": lambda cfg, domain: replace(cfg, new_mixture_weights="zero_first_round"),
    "authors": lambda cfg, domain: _authors(cfg, domain, table6=False),
    "authors_table6": lambda cfg, domain: _authors(cfg, domain, table6=True),
}


def with_training(cfg: FlairConfig, training: str, domain: str) -> FlairConfig:
    """``cfg`` (of ``domain``) trained as ``training`` names (a key of ``TRAININGS``)."""
    if training not in TRAININGS:
        raise ValueError(f"training: expected one of {', '.join(TRAININGS)}, got {training!r}")
    return TRAININGS[training](cfg, domain)


PROFILE = "profile"  # lifelong(max_demos=PROFILE): the profile's Lifelong.max_demos (Scalability's for that set)


def _lifelong_run(domain: str, profile: str, bcd: bool, demos: str, max_demos: int | None | str, seed: int | None,
                  comparison: bool = False, kl: str = "ours", training: str = "ours"):
    p = get_profile(profile)
    seed = p.seed if seed is None else seed
    ds = load_demos(domain, demos, profile)
    if max_demos == PROFILE:
        max_demos = p.scalability.max_demos if demos == "scalability" else p.lifelong.max_demos
    order = arrival_order(ds.n_demonstrations, seed)[:max_demos]
    cfg = config_from_profile(domain, profile, bcd, comparison, scalability=demos == "scalability", kl=kl,
                              training=training)
    key = lifelong_key(domain, ds, order, cfg, seed)
    return ds, order, cfg, seed, key, cache_dir() / "lifelong" / f"{key}.pt"


def lifelong(domain: str, profile: str, bcd: bool = True, demos: str = "diayn", progress: bool = True,
             max_demos: int | None | str = PROFILE, seed: int | None = None, comparison: bool = False,
             kl: str = "ours", training: str = "ours") -> Flair:
    """FLAIR at ``profile`` on a domain's demonstrations in the seeded order (``seed``: default the
    profile's; it also seeds every strategy's AIRL), its first ``max_demos`` arrivals (None: all;
    default the profile's ``Lifelong.max_demos``), with the comparison's settings when ``comparison``
    (``config_from_profile``), checkpointed under ``FLAIR_CACHE/lifelong/<key>.pt`` (``lifelong_key``;
    a finished run loads at once); ``kl``: the decision's estimator, ``training`` how it trains
    (``config_from_profile``)."""
    ds, order, cfg, seed, key, ck = _lifelong_run(domain, profile, bcd, demos, max_demos, seed, comparison, kl,
                                                  training)
    note_use("lifelong", key)
    return run(domain, ds, order, cfg, seed, checkpoint=ck, progress=progress)


def lifelong_checkpoint(domain: str, profile: str, bcd: bool = True, demos: str = "diayn",
                        max_demos: int | None | str = PROFILE, seed: int | None = None, comparison: bool = False,
                        kl: str = "ours", training: str = "ours"):
    """The cache key of ``lifelong`` with these arguments and the path of its checkpoint."""
    *_, key, ck = _lifelong_run(domain, profile, bcd, demos, max_demos, seed, comparison, kl, training)
    return key, ck


def lifelong_finished(domain: str, profile: str, bcd: bool = True, demos: str = "diayn",
                      max_demos: int | None | str = PROFILE, seed: int | None = None, comparison: bool = False,
                      kl: str = "ours", training: str = "ours") -> bool:
    """Whether ``lifelong`` with these arguments would only load (its checkpoint holds every arrival)."""
    _, order, _, _, _, ck = _lifelong_run(domain, profile, bcd, demos, max_demos, seed, comparison, kl, training)
    state = load_checkpoint(ck)
    return state is not None and len(state["learner"]["records"]) == len(order)
