"""A profile turned into the typed settings of each experiment, and the runs made from them.

The layers below take configs, never profile names; this module (and the rest of
``flair_lib.artifact``) is where a name like ``quick`` becomes numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from flair_lib.artifact.profiles import Profile, as_profile
from flair_lib.base.cache import load_checkpoint, locked
from flair_lib.base.paths import cache_dir, repo_root
from flair_lib.base.provenance import note_use
from flair_lib.data import load_demoset
from flair_lib.flair.lifelong import Flair, FlairConfig, arrival_order, lifelong_key, run
from flair_lib.flair.mixture import SearchConfig
from flair_lib.irl.msrd import MSRDConfig


def load_demos(domain: str, demos: str, profile: Profile | str, make: bool = False):
    """The demonstrations FLAIR learns from: ``diayn`` (our ten, at ``profile``; recorded first only
    when ``make``), ``scalability`` (base skills and mixtures of them with their true weights,
    Figure 8) or ``reference`` (the original authors' Lunar Lander strategies, ``data/reference``).
    ``profile``: a Profile, or its name where a name is what one has (a notebook's parameter)."""
    from flair_lib.artifact import demo_sets

    P = as_profile(profile)
    if demos == "diayn":
        return demo_sets.load(domain, "diayn", P, make=make)
    if demos == "scalability":
        return demo_sets.load(domain, "scalability", P, make=make)
    if demos == "reference" and domain == "lunar_lander":
        return load_demoset(repo_root() / "data" / "reference" / "lunar_lander_flair_original")
    raise ValueError(f"demos: expected 'diayn', 'scalability' or, for lunar_lander only, 'reference'; got {demos!r} "
                     f"for {domain}")


def run_tag(domain: str, bcd: bool = True, demos: str = "diayn", kl: str = "ours", training: str = "ours") -> str:
    """The name of a lifelong run: its checkpoint and its results file ``lifelong_<tag>.json``."""
    tag = f"{domain}{'' if demos == 'diayn' else '_' + demos}{'' if bcd else '_no_bcd'}"
    tag = tag if kl == "ours" else f"{tag}_kl_{kl}"
    return tag if training == "ours" else f"{tag}_training_{training}"


def config_from_profile(domain: str, profile: Profile | str, bcd: bool = True, comparison: bool = False,
                        scalability: bool = False, kl: str = "ours", training: str = "ours") -> FlairConfig:
    """The loop's settings for ``domain`` at ``profile`` (``flair_lib.artifact.profiles.Lifelong``; with
    ``comparison``, ``Comparison.lifelong``, with ``scalability``, ``Scalability.lifelong``, where the
    profile sets one); ``kl``: the decision's estimator, a name of ``divergence.ESTIMATORS``; ``training``: a
    name of ``TRAININGS``. ``profile``: a Profile, or its name where a name is what one has (a notebook's
    parameter)."""
    from flair_lib.flair.divergence import ESTIMATORS

    if kl not in ESTIMATORS:
        raise ValueError(f"kl: expected one of {', '.join(ESTIMATORS)}, got {kl!r}")
    p = as_profile(profile)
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


PROFILE = "profile"  # LifelongSpec(max_demos=PROFILE): the profile's Lifelong.max_demos (Scalability's for that set)


@dataclass(frozen=True)
class LifelongSpec:
    """One lifelong run a study asks for: FLAIR on ``domain``'s ``demos`` (``load_demos``) in the seeded order
    (``seed``: default the profile's; it also seeds every strategy's AIRL), its first ``max_demos`` arrivals
    (None: all; default the profile's ``Lifelong.max_demos``, ``Scalability.max_demos`` for that set), with
    BCD or without, with the comparison's loop settings when ``comparison`` (``config_from_profile``; the
    scalability set's own when ``demos`` is ``scalability``), deciding by the ``kl`` estimator and trained
    as ``training`` names."""

    domain: str
    demos: str = "diayn"
    bcd: bool = True
    comparison: bool = False
    max_demos: int | None | str = PROFILE
    seed: int | None = None
    kl: str = "ours"
    training: str = "ours"

    @property
    def tag(self) -> str:
        return run_tag(self.domain, self.bcd, self.demos, self.kl, self.training)


def _lifelong_run(P: Profile, spec: LifelongSpec):
    seed = P.seed if spec.seed is None else spec.seed
    ds = load_demos(spec.domain, spec.demos, P)
    max_demos = spec.max_demos
    if max_demos == PROFILE:
        max_demos = P.scalability.max_demos if spec.demos == "scalability" else P.lifelong.max_demos
    order = arrival_order(ds.n_demonstrations, seed)[:max_demos]
    cfg = config_from_profile(spec.domain, P, spec.bcd, spec.comparison, scalability=spec.demos == "scalability",
                              kl=spec.kl, training=spec.training)
    key = lifelong_key(spec.domain, ds, order, cfg, seed)
    return ds, order, cfg, seed, key, checkpoint_path(key)


def checkpoint_path(key: str):
    """Where the lifelong run of ``key`` keeps its checkpoint (and, beside it, its lock)."""
    return cache_dir() / "lifelong" / f"{key}.pt"


def lifelong(P: Profile, spec: LifelongSpec, progress: bool = True) -> Flair:
    """The run ``spec`` names at profile ``P``, checkpointed under ``FLAIR_CACHE/lifelong/<key>.pt``
    (``lifelong_key``; a finished run loads at once). The run holds the lock ``<key>.lock`` as a cache
    entry's build does: a second process asking for the same run waits, then resumes or loads it, and two
    never write one checkpoint."""
    ds, order, cfg, seed, key, ck = _lifelong_run(P, spec)
    note_use("lifelong", key)
    with locked(ck.with_suffix(".lock")):
        return run(spec.domain, ds, order, cfg, seed, checkpoint=ck, progress=progress)


def lifelong_checkpoint(P: Profile, spec: LifelongSpec):
    """The cache key of ``lifelong(P, spec)`` and the path of its checkpoint."""
    *_, key, ck = _lifelong_run(P, spec)
    return key, ck


def arrivals(P: Profile, spec: LifelongSpec) -> int:
    """How many demonstrations arrive in ``lifelong(P, spec)`` (known before the run: its order is seeded)."""
    return len(_lifelong_run(P, spec)[1])


def lifelong_finished(P: Profile, spec: LifelongSpec) -> bool:
    """Whether ``lifelong(P, spec)`` would only load (its checkpoint holds every arrival)."""
    _, order, _, _, _, ck = _lifelong_run(P, spec)
    state = load_checkpoint(ck, owner=False)  # a run may be writing it
    return state is not None and len(state["learner"]["records"]) == len(order)
