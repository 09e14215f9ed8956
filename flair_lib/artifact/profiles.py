"""The three run profiles, in one place. Notebooks read their budgets from here, never from literals.

- ``smoke``: CI; checks the wiring in seconds to a couple of minutes per notebook. Its numbers
  are not evidence of anything.
- ``quick``: the default of ``make book``; meaningful results on a 2-core laptop.
- ``paper``: the paper's own budgets (supplementary Table 3 and NOTES.md).

Each experiment has a frozen dataclass; a profile is one instance of each.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, is_dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from flair_lib.irl.airl import AIRLConfig

PROFILE_NAMES = ("smoke", "quick", "paper")
ABBREVIATION = {"inverted_pendulum": "IP", "lunar_lander": "LL", "bipedal_walker": "BW"}


def setting_text(v) -> str:
    """A setting as a reader reads it: ``{"inverted_pendulum": 400, "lunar_lander": 200}`` -> ``IP 400, LL 200``."""
    if isinstance(v, dict):
        return ", ".join(f"{ABBREVIATION.get(k, k)} {setting_text(x)}" for k, x in v.items())
    if isinstance(v, (tuple, list)):
        return ", ".join(setting_text(x) for x in v) or "none"
    if is_dataclass(v):
        return "; ".join(f"{f.name} {setting_text(getattr(v, f.name))}" for f in fields(v))
    return f"{v:g}" if isinstance(v, float) else str(v)


class Settings:
    """A profile section printed for a reader: a line per setting, per-domain values as "IP 400, LL 200"."""

    def __str__(self) -> str:
        return "\n".join(f"{f.name}: {setting_text(getattr(self, f.name))}" for f in fields(self))


@dataclass(frozen=True)
class KLValidation(Settings):
    """``kl_estimator_validation``: the k-NN KL estimate against closed-form Gaussian KLs."""

    sample_sizes: tuple[int, ...]
    dims: tuple[int, ...]
    seeds: int
    k: int = 3
    # Mean shift and scale of q relative to p = N(0, I); chosen so that the true KL is O(1) per dim.
    shift: float = 0.5
    scale: float = 1.3


@dataclass(frozen=True)
class ReferenceDemos(Settings):
    """``reference_demonstrations``: summary of the original authors' Lunar Lander demonstrations."""

    trajectories_plotted: int  # per strategy


@dataclass(frozen=True)
class Throughput(Settings):
    """``rollout_throughput``: engine vs gymnasium, per domain (episodes rolled out together)."""

    ip_episodes: int
    box2d_episodes: int
    baseline_episodes: int  # copies in gymnasium's SyncVectorEnv baseline
    horizon_fraction: float  # share of each domain's fixed horizon that is timed
    strategies: int = 5  # K of the mixture rollouts (64 x 64 MLPs)
    # the units the Reproducing page's estimates count in (flair_lib.artifact.pipeline.costs): AIRL iterations
    # and batches of mixture candidates (the domain's Lifelong batch and rollouts) timed per domain
    cost_iterations: int = 3
    cost_batches: int = 2


@dataclass(frozen=True)
class Learning(Settings):
    """``airl_learning_curves``: TRPO experts on the true reward, and AIRL from their demonstrations.

    Per-domain budgets are in iterations of ``episodes`` fixed-horizon episodes each."""

    expert_iterations: dict  # domain -> TRPO iterations on the true reward
    airl_iterations: dict  # domain -> AIRL iterations (the paper: 600 / 1000 / 1800)
    episodes: int = 10  # per iteration: the paper's 10 episodes (10,000 IP steps)
    demos: int = 4  # expert demonstrations (half stochastic, half deterministic)
    trajectories_per_demo: int = 3
    eval_episodes: int = 10
    fusion_size: int = 10000  # trajectories (the paper's fusion size)
    # Inverted Pendulum AIRL Single and Batch are also trained from the profile's seed + 0 .. seeds - 1 (the
    # notebook's seed-robustness table): one seed meeting the 0.9 bar says little on its own
    seeds: int = 4
    # Discriminator Adam step per domain; None: IP and LL 1e-4, BW 1e-3 (the original code's). Why, and
    # the AIRL variants tried on the IP demonstrator's chatter: book/settings.md.
    disc_lr: dict | None = None

    def __post_init__(self):
        object.__setattr__(self, "disc_lr", self.disc_lr or _per_domain(1e-4, 1e-4, 1e-3))

    def airl_config(self, domain: str, iterations: int | None = None) -> AIRLConfig:
        """AIRL's settings for ``domain`` (``iterations``: default ``airl_iterations[domain]``)."""
        from flair_lib.irl.airl import AIRLConfig

        its = self.airl_iterations[domain] if iterations is None else iterations
        return AIRLConfig(iterations=its, episodes_per_iteration=self.episodes, fusion_size=self.fusion_size,
                          disc_lr=self.disc_lr[domain])


@dataclass(frozen=True)
class Demos(Settings):
    """``make data`` and ``demonstrations``: DIAYN + environment-reward skills (``flair_lib.demos.diayn``)
    and the sets recorded from them. Per-domain values are dicts keyed by domain."""

    skill_iterations: dict  # domain -> skill-training iterations (after the warm start)
    diversity_weight: dict  # domain -> lambda on log q(z|s') - log p(z), per step
    max_kl: dict  # domain -> the skills' TRPO trust region (see _SKILL_MAX_KL)
    skills: int = 10  # the paper's ten demonstrations per domain
    episodes_per_skill: int = 4  # per iteration
    trajectories: int = 3  # per demonstration (the original Lunar Lander file: 3 x 500 steps)
    snapshot_every: int = 10  # iterations between the skills' snapshots
    # the task-reward test set: this many policies of a run learning the task from scratch (log-spaced
    # in iteration) and as many skill snapshots, ``test_trajectories`` each (the paper: 10 per policy)
    test_snapshots: int = 25
    test_trajectories: int = 10
    scalability_base: int = 5
    scalability_mixtures: int = 95
    scalability_trajectories: int = 3
    # per domain, the normalised return (random 0, expert 1) a snapshot needs in every one of
    # ``selection_episodes`` rollouts to count as solving the task; None: IP and BW 0.99 (0.9 let fallen
    # pendulums through), LL 0.9 (a lander resting 30 steps later than the expert scores 0.96;
    # book/settings.md)
    success_threshold: dict | None = None
    selection_episodes: int = 20  # 5 let through LL skills that fly off in one episode of 30
    # a recorded trajectory below ``success_threshold`` is re-rolled from its own skill, at most this many
    # rounds: a demonstration is its demonstrator's successful attempts (book/settings.md)
    retry_rounds: int = 20
    # per domain, the step reward that marks a fall (None: the domain has none): a recorded trajectory
    # holding it fails whatever its return, so that no demonstration holds a fallen walker. Bipedal
    # Walker's -100 when the hull touches the ground let through a walker that fell late, its
    # normalised return still above 0.99 (book/settings.md)
    fall_reward: dict | None = None

    def __post_init__(self):
        object.__setattr__(self, "success_threshold", self.success_threshold or _per_domain(0.99, 0.9, 0.99))
        object.__setattr__(self, "fall_reward", self.fall_reward or _per_domain(None, None, -100.0))


@dataclass(frozen=True)
class MixtureOptimisers(Settings):
    """``table2_mixture_optimisers``: the four optimisers on Inverted Pendulum (supplementary Table 2)."""

    cap: int  # candidates per search (the paper's random-search cap: 2000)
    seeds: int  # independent searches per optimiser and demonstration (the paper: one trial)
    batch: int = 30  # the paper's IP batch
    rollouts: int = 1  # per candidate (IP: 1)
    epsilon: float = 1.0  # IP's threshold: a search stops at the first batch with a candidate below it
    mixtures: int = 4  # demonstrations that are mixtures of the pool (from the scalability set)
    novel: int = 4  # demonstrations of skills outside the pool
    bootstrap: int = 2000  # resamples for the confidence intervals


@dataclass(frozen=True)
class Lifelong(Settings):
    """The lifelong loop (``flair_lib.flair``) per domain; the paper's values are NOTES.md's table."""

    airl_iterations: dict  # a new strategy's AIRL
    msrd_iterations: dict  # MSRD + BCD after each demonstration (from 3 strategies on)
    cap: dict  # mixture candidates at most
    epsilon: dict | None = None  # FLAIR's KL threshold; None: flair_lib.data.domains.EPSILON (the paper's)
    rollouts: dict | None = None  # per candidate; None: the paper's (IP 1, LL/BW 3)
    batch: dict | None = None  # candidates rolled out together; None: the paper's (IP 30, LL/BW 9)
    start_msrd: int = 3  # MSRD + BCD from this many strategies on (the code's 3)
    max_demos: int | None = None  # only the first arrivals (smoke: the reference set has ten)
    eval_episodes: int = 10  # rollouts per demonstration when scoring a finished run (flair_lib.flair.metrics)
    roc_pools: int = 4  # Figure 9: random pools of other demonstrations' strategies per demonstration
    roc_max_pool: int = 4  # Figure 9: strategies in a pool at most
    floor_nets: int = 20  # untrained reward nets whose task-reward correlation is the floor beside a learned one
    # Table 6's known-weights check (IP): the scalability set's 5 base skills as strategies, their
    # pure demonstrations and this many mixtures, MSRD for this many iterations per arm
    check_mixtures: int = 10
    check_iterations: int = 100
    # the lifelong runs Table 6 scores in both arms (short names of table6_bcd_ablation.RUNS): every
    # profile the paper's (Inverted Pendulum); smoke and quick also the same loop deciding by the authors'
    # IP KL, quick Lunar Lander on our demonstrations and on the authors'; the notebook's ``runs`` parameter
    # sets others (paper keeps Inverted Pendulum alone until its hours-long runs are redone)
    table6_runs: tuple[str, ...] = ("ip", "ll", "bw", "ll_reference")

    def __post_init__(self):
        from flair_lib.data.domains import EPSILON

        object.__setattr__(self, "epsilon", self.epsilon or dict(EPSILON))
        object.__setattr__(self, "rollouts", self.rollouts or _per_domain(1, 3, 3))
        object.__setattr__(self, "batch", self.batch or _per_domain(30, 9, 9))


@dataclass(frozen=True)
class Comparison(Settings):
    """``table4_policy_metrics`` (and the notebooks that read its runs): FLAIR's lifelong loop, AIRL per
    demonstration and MSRD with the ground-truth labels on each domain's demonstrations, AIRL and
    MSRD trained to the episodes FLAIR used (supplementary §3.4). FLAIR's settings are ``Lifelong``'s."""

    domains: tuple[str, ...] = ("inverted_pendulum", "lunar_lander", "bipedal_walker")
    demonstrations: int | None = None  # arrivals (None: all ten; the paper's)
    # FLAIR's loop settings in the comparison (None: the profile's ``Lifelong``; its arrivals are
    # ``demonstrations`` above, its Table 6 / Figure 9 fields unused). The baselines' budgets are counted
    # from FLAIR's episodes, so this one section sets the cost of the whole comparison.
    lifelong: Lifelong | None = None
    seeds: int = 3  # whole comparisons on ``seed_domains``: seed 0 is the profile's, the rest derived from it
    seed_domains: tuple[str, ...] = ("inverted_pendulum",)
    eval_episodes: int = 10  # rollouts per demonstration and method (return and KL)
    bootstrap: int = 2000  # resamples of the demonstrations for each cell's interval
    steiger_trials: int = 2000  # simulated samples per condition of the Steiger's-test check
    # independent trainings side by side on the machine's cores (flair_lib.artifact.pipeline.parallel), here and in
    # airl_learning_curves; smoke's take seconds, less than starting the processes that would run them
    parallel: bool = True


@dataclass(frozen=True)
class Scalability(Settings):
    """``figure8_scalability``: FLAIR's loop over each domain's scalability set (``Demos.scalability_*``:
    base skills, then mixtures of them with known weights), with ``lifelong`` (below) or ``Lifelong``'s settings."""

    domains: tuple[str, ...] = ("inverted_pendulum", "lunar_lander", "bipedal_walker")
    max_demos: int | None = None  # arrivals (None: the whole set; the paper's 100)
    # a demonstration counts as explainable by the strategies known when it arrives if some convex
    # combination of their true weights lies within this L1 distance of its own (then "mixture" is right)
    representable_l1: float = 0.1
    # FLAIR's loop settings here (None: the profile's ``Lifelong``; its arrivals are ``max_demos`` above).
    # Figure 8's reference lines are the comparison's FLAIR, so a profile that gives the comparison its
    # own settings gives them here too.
    lifelong: Lifelong | None = None


@dataclass(frozen=True)
class TableTennis(Settings):
    """The simulated table-tennis robot (``flair_lib.tabletennis.environment``)."""

    vision_launches: int = 30  # feeder launches per condition in ``table_tennis_vision``
    demos_per_strike: int = 5  # noisy kinesthetic demonstrations, the best kept (the paper's five)
    demo_replays: int = 8  # balls each is replayed on to pick the best (its own and 7 new ones)
    augment_episodes: int = 10  # warm-start phase 2 replays (the paper's 10)
    dagger_iterations: int = 8  # warm-start phase 3, at most
    dagger_episodes: int = 4  # rollouts per DAgger iteration
    fit_epochs: int = 500  # full-batch Adam steps per fit
    eval_episodes: int = 4  # policy rollouts after each fit (the warm-start learning curve)
    strike_launches: int = 20  # fresh launches scoring each finished policy and the 90/10 mixture
    # the mixing phase (flair_lib.tabletennis.mixing): rounds of Dirichlet(1) mixture rollouts, every
    # visited state relabelled with each prototype's own Equation 1 target
    mixing_rounds: int = 3
    mixing_rollouts: int = 24
    mixing_eval_episodes: int = 4  # each prototype alone after each refit
    mixing_epochs: int = 1500  # per refit: the data grow to several times the warm start's
    blend_mixtures: int = 20  # mixtures whose stray from the joint-space blend the notebook measures
    blend_launches: int = 5  # fresh launches per mixture in that measurement

    def warm_start(self):
        from flair_lib.tabletennis.strike_policies import WarmStart

        return WarmStart(epochs=self.fit_epochs, augment_episodes=self.augment_episodes,
                         dagger_iterations=self.dagger_iterations, dagger_episodes=self.dagger_episodes,
                         eval_episodes=self.eval_episodes)

    def mixing(self):
        from flair_lib.tabletennis.mixing import Mixing

        return Mixing(rounds=self.mixing_rounds, rollouts=self.mixing_rollouts, eval_episodes=self.mixing_eval_episodes,
                      epochs=self.mixing_epochs)


@dataclass(frozen=True)
class UserStudy(Settings):
    """``table1_user_study``: simulated participants (``flair_lib.tabletennis.user_study``); the paper's design."""

    participants: int = 28
    mixtures: int = 20  # FLAIR's policy mixtures of the four strike policies, shared by all
    demos_per_participant: int = 5
    mixture_rollouts: int = 5  # per mixture, for its state distribution
    repeats: int = 4  # strikes of each policy a participant rates (3 policies: 12 strikes)
    scratch_episodes: int = 20  # the learning-from-scratch budget on the robot (the paper's 20)
    # how the budget is spent: phase 2 replays, DAgger iterations x rollouts, one evaluation per fit
    # (5 + 3 x 2 + 5 = 16 episodes; the notebook checks the count the training records)
    scratch_augment: int = 5
    scratch_dagger_iterations: int = 3
    scratch_dagger_episodes: int = 2
    validation_studies: int = 500  # simulated studies per validation condition
    # AIRL from scratch within the same 20 episodes (the paper: no usable policy), for the first
    # this many participants (about 40 s each here)
    airl_participants: int = 6
    airl_episodes: int = 20  # the same budget as learning from scratch
    airl_episodes_per_iteration: int = 5
    practised_draws: int = 10  # the "practised" variant: personal strikes a participant tries at most
    variant_participants: int | None = None  # participants of each sensitivity variant (None: ``participants``)

    def __post_init__(self):
        # the repeated-measures ANOVA's sphericity test needs two residual degrees of freedom
        for name in ("participants", "variant_participants"):
            n = getattr(self, name)
            if n is not None and n < 3:
                raise ValueError(f"UserStudy.{name}: expected at least 3 participants, got {n}")


@dataclass(frozen=True)
class Profile:
    name: str
    seed: int
    kl_validation: KLValidation
    reference_demos: ReferenceDemos
    throughput: Throughput
    learning: Learning
    demos: Demos
    mixture_optimisers: MixtureOptimisers
    lifelong: Lifelong
    comparison: Comparison = Comparison()
    scalability: Scalability = Scalability()
    table_tennis: TableTennis = TableTennis()
    user_study: UserStudy = UserStudy()

    def to_dict(self) -> dict:
        return asdict(self)


class PerDomain(dict):
    """A setting's value per domain: a plain dict (JSON, cache keys and comparisons see one) that a page
    prints as "IP 400, LL 200, BW 200" rather than as a Python dict."""

    def __str__(self) -> str:
        return setting_text(dict(self))


def _per_domain(ip: int, ll: int, bw: int) -> dict:
    return PerDomain(inverted_pendulum=ip, lunar_lander=ll, bipedal_walker=bw)


# DIAYN's diversity weight per domain: small beside each domain's penalty for failing, so that skills
# differ while solving the task. Bipedal Walker's 0.5 left 18 of 45 demonstration pairs above epsilon by
# the standard forward KL; 4 gives the paper's spread (the values tried: book/settings.md).
_DIVERSITY = _per_domain(0.02, 1.0, 4.0)

# Settings that enter the keys of the artefacts they make, per domain (a set's, its skills'): a
# change to one domain's value re-keys that domain's artefacts, so staleness follows the keys and
# the results of the other domains stay current.
KEYED_FIELDS = frozenset({("demos", "diversity_weight"), ("demos", "fall_reward")})

# the skills' TRPO trust region: IP needs 10x less than the paper's 0.01 to stay balanced, LL and BW
# need 0.01 to diverge at all (book/settings.md).
_SKILL_MAX_KL = _per_domain(0.001, 0.01, 0.01)

_SEED = 20221214  # one seed for every profile: the CoRL 2022 presentation date

# quick's FLAIR in the comparison and in Figure 8 (whose reference lines are the comparison's): short AIRL
# and MSRD, 2 batches of candidates. A best KL above epsilon trains a new strategy, so a run costs about
# arrivals x AIRL iterations plus MSRD's iterations x strategies (IP and LL ~1 s an iteration here, BW ~5 s)
_QUICK_SHORT = Lifelong(airl_iterations=_per_domain(80, 80, 30), msrd_iterations=_per_domain(5, 5, 5),
                        cap=_per_domain(60, 18, 18), start_msrd=2)

PROFILES: dict[str, Profile] = {
    "smoke": Profile(
        name="smoke",
        seed=_SEED,
        kl_validation=KLValidation(sample_sizes=(100, 1000), dims=(2, 8), seeds=2),
        reference_demos=ReferenceDemos(trajectories_plotted=1),
        throughput=Throughput(ip_episodes=8, box2d_episodes=4, baseline_episodes=2, horizon_fraction=0.05,
                              cost_iterations=1, cost_batches=1),
        learning=Learning(expert_iterations=_per_domain(2, 2, 2), airl_iterations=_per_domain(2, 2, 2), episodes=2,
                          demos=2, trajectories_per_demo=1, eval_episodes=2, fusion_size=100, seeds=2),
        demos=Demos(skill_iterations=_per_domain(2, 2, 2), diversity_weight=_DIVERSITY, max_kl=_SKILL_MAX_KL,
                    skills=3, episodes_per_skill=1, trajectories=1, snapshot_every=1, test_trajectories=1,
                    scalability_base=2, scalability_mixtures=3, scalability_trajectories=1, selection_episodes=2,
                    retry_rounds=2),
        mixture_optimisers=MixtureOptimisers(cap=6, seeds=1, batch=3, mixtures=1, novel=1, bootstrap=100),
        lifelong=Lifelong(airl_iterations=_per_domain(2, 2, 2), msrd_iterations=_per_domain(1, 1, 1),
                          cap=_per_domain(6, 6, 6), rollouts=_per_domain(1, 1, 1), batch=_per_domain(3, 3, 3),
                          eval_episodes=2, roc_pools=1, roc_max_pool=2, start_msrd=2, max_demos=3,
                          epsilon=_per_domain(-1e9, -1e9, -1e9),  # smoke: always try a new strategy
                          floor_nets=2, check_mixtures=1, check_iterations=1,
                          table6_runs=("ip", "ip_kl_authors", "ip_training_authors")),
        # the wiring of every domain is the same; one keeps make test short
        comparison=Comparison(domains=("inverted_pendulum",), seeds=2, eval_episodes=2, bootstrap=100,
                              steiger_trials=40, parallel=False),
        table_tennis=TableTennis(vision_launches=3, demos_per_strike=2, demo_replays=1, augment_episodes=2,
                                 dagger_iterations=1, dagger_episodes=1, fit_epochs=100, eval_episodes=1,
                                 strike_launches=2, mixing_rounds=1, mixing_rollouts=2, mixing_eval_episodes=1,
                                 mixing_epochs=100, blend_mixtures=2, blend_launches=1),
        user_study=UserStudy(participants=4, mixtures=3, demos_per_participant=2, mixture_rollouts=1, repeats=1,
                             scratch_augment=1, scratch_dagger_iterations=1, scratch_dagger_episodes=1,
                             validation_studies=40, airl_participants=1, airl_episodes=2,
                             airl_episodes_per_iteration=1, practised_draws=2, variant_participants=3),
    ),
    "quick": Profile(
        name="quick",
        seed=_SEED,
        kl_validation=KLValidation(sample_sizes=(100, 300, 1000, 3000, 10000), dims=(2, 4, 8, 17, 24), seeds=10),
        reference_demos=ReferenceDemos(trajectories_plotted=3),
        throughput=Throughput(ip_episodes=500, box2d_episodes=16, baseline_episodes=4, horizon_fraction=0.5),
        # Lunar Lander's expert: 8 DAgger + 5 value-only + 17 TRPO iterations; over 300, TRPO wore its landing
        # down and the best training batch was a lucky one (book/settings.md)
        learning=Learning(expert_iterations=_per_domain(250, 30, 300), airl_iterations=_per_domain(400, 200, 200)),
        demos=Demos(skill_iterations=_per_domain(100, 100, 100), diversity_weight=_DIVERSITY, max_kl=_SKILL_MAX_KL,
                    test_trajectories=4),
        mixture_optimisers=MixtureOptimisers(cap=300, seeds=3),
        # Table 6 at quick: Inverted Pendulum (the paper's table) and Lunar Lander, their first six arrivals: a new
        # strategy's 400 AIRL iterations took 17 minutes here beside other jobs, and MSRD runs over all strategies.
        # MSRD from 2 strategies (the code's 3): at this AIRL budget the first six IP arrivals made 2, so with 3
        # MSRD never ran and both BCD arms were one run (book/settings.md). The IP loop also trained as the
        # authors' Table 6 script (issue 42): its AIRL strategies are its own, so it costs a second IP loop
        lifelong=Lifelong(airl_iterations=_per_domain(400, 200, 200), msrd_iterations=_per_domain(20, 10, 10),
                          cap=_per_domain(300, 90, 90), max_demos=6, start_msrd=2,
                          table6_runs=("ip", "ip_kl_authors", "ll", "ll_reference", "ip_training_authors")),
        # Figure 8 at quick: the 5 base skills and 15 mixtures per domain, with the comparison's short FLAIR
        # (BW's 30 AIRL iterations keep its run near the comparison's hour); all 100 arrivals are the paper
        # profile's (book/settings.md)
        scalability=Scalability(max_demos=20, lifelong=_QUICK_SHORT),
        # Tables 4-5 at quick: the first 5 arrivals, FLAIR with short AIRL and MSRD. The baselines get FLAIR's
        # episodes, and a best KL above epsilon trains a new strategy, so the comparison costs some
        # 3-4 x (arrivals x AIRL iterations) iterations (IP and LL ~1 s here, BW ~5 s): BW's 30 keep it near
        # an hour, and test only the wiring (book/settings.md, README timings).
        comparison=Comparison(demonstrations=5, lifelong=_QUICK_SHORT),
    ),
    "paper": Profile(
        name="paper",
        seed=_SEED,
        kl_validation=KLValidation(sample_sizes=(100, 300, 1000, 3000, 10000), dims=(2, 4, 8, 17, 24), seeds=30),
        reference_demos=ReferenceDemos(trajectories_plotted=3),
        # the paper's batches: 2000 IP candidates (the random-search cap), 9 x 3 rollouts for LL/BW
        throughput=Throughput(ip_episodes=2000, box2d_episodes=27, baseline_episodes=4, horizon_fraction=1.0),
        # expert budgets are ours (the paper gives AIRL's): IP keeps quick's 250, its 600th iterate lies in one
        # of its dips; LL quick's 30, DAgger from the heuristic pilot and a short TRPO (book/settings.md).
        learning=Learning(expert_iterations=_per_domain(250, 30, 1800), airl_iterations=_per_domain(600, 1000, 1800),
                          seeds=5),
        # (500 from scratch + 500 skill snapshots) x 10 trajectories: the paper's 10,000 test trajectories
        demos=Demos(skill_iterations=_per_domain(1000, 1000, 1000), diversity_weight=_DIVERSITY, max_kl=_SKILL_MAX_KL,
                    test_snapshots=500),
        mixture_optimisers=MixtureOptimisers(cap=2000, seeds=5),
        lifelong=Lifelong(airl_iterations=_per_domain(600, 1000, 1800), msrd_iterations=_per_domain(400, 100, 100),
                          cap=_per_domain(2000, 900, 900), check_iterations=400,
                          # ours and the loop deciding by the authors' IP KL (issue 41); both arms of each
                          table6_runs=("ip", "ip_kl_authors")),
        # 3 whole comparisons on IP (issue 44's minimum): the cost model puts IP's at about 17 CPU-h each here.
        # IP only, as Table 6: Lunar Lander's and Bipedal Walker's paper budgets do not fit on 2 cores
        comparison=Comparison(domains=("inverted_pendulum",), seeds=3),
        table_tennis=TableTennis(vision_launches=100, dagger_iterations=20, dagger_episodes=10, eval_episodes=10,
                                 strike_launches=100),
        user_study=UserStudy(airl_participants=28),
    ),
}


def get_profile(name: str) -> Profile:
    """The profile called ``name``; a clear error lists the valid names."""
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError(f"unknown profile {name!r}; expected one of {list(PROFILE_NAMES)}") from None


def as_profile(profile: Profile | str) -> Profile:
    """``profile`` itself, or the profile of that name (where a name is what a caller has: a notebook's parameter)."""
    return get_profile(profile) if isinstance(profile, str) else profile


def default_profile() -> str:
    """The profile a notebook opened interactively runs: ``FLAIR_PROFILE`` when set, else ``quick``
    (papermill and ``make book`` pass their own)."""
    import os

    name = os.environ.get("FLAIR_PROFILE", "quick")
    if name not in PROFILE_NAMES:
        raise ValueError(f"environment variable FLAIR_PROFILE={name!r}: expected one of {list(PROFILE_NAMES)}")
    return name
