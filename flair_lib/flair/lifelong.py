"""The lifelong loop of FLAIR (NOTES.md, "as the code runs it"), one demonstration at a time.

For each new demonstration:

1. no strategy yet: train AIRL on it; it becomes strategy 1;
2. else search mixture weights of the known strategies (``flair_lib.flair.mixture``), stopping early
   below ``epsilon``; accept the best mixture if its KL is below ``epsilon``;
3. else train a new AIRL policy on the demonstration alone and estimate its KL the same way; add it
   as a strategy only if its KL is lower than the best mixture's, else record the mixture;
4. when a strategy is added, every earlier weight vector gets a 0 appended and the new
   demonstration a one-hot vector; the strategy joins MSRD with what its AIRL trained (its reward
   as r_S, trained with MSRD's L2, shaping net, value baseline and fusion buffer);
5. from ``start_msrd`` strategies on, MSRD + BCD over all strategies after every demonstration.

Every decision is recorded with every candidate tried, the episodes spent and the wall time; the
learner checkpoints after each demonstration, and within one every ``MSRD_CHECKPOINT_EVERY`` MSRD
iterations (at paper an arrival's 400 IP iterations take about half an hour); it resumes from there.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from flair_lib.base.cache import arrays_sha256, artefact_key, declare_kind, keyed_asdict, variant
from flair_lib.base.resume import Checkpoint
from flair_lib.base.seeding import int_seed, rng
from flair_lib.data.domains import get_domain
from flair_lib.flair.divergence import OURS, KLEstimator
from flair_lib.flair.mixture import MixtureObjective, SearchConfig, make_optimiser, search
from flair_lib.irl import train as airl_train
from flair_lib.irl.airl import AIRLConfig
from flair_lib.irl.msrd import MSRD, MSRD_VERSION, MSRDConfig
from flair_lib.rl.policies import GaussianMLPPolicy

# Bump when the same config, seed, order and demonstrations would make another lifelong record;
# tests/test_fingerprints.py fails until it is bumped.
LIFELONG_VERSION = declare_kind("lifelong", 2)  # 2: strategies carry their AIRL into MSRD, which persists
MSRD_CHECKPOINT_EVERY = 25  # MSRD iterations between checkpoints inside one arrival


@dataclass(frozen=True)
class FlairConfig:
    airl: AIRLConfig  # a new strategy's AIRL (the paper: 600 / 1000 / 1800 iterations)
    msrd: MSRDConfig  # MSRD + BCD after each demonstration once there are start_msrd strategies
    search: SearchConfig  # batch, cap, epsilon
    rollouts: int = 1  # per candidate mixture (the paper: 1 for IP, 3 for LL / BW)
    optimiser: str = "random"
    start_msrd: int = 3
    # the KL of the decision: ours (forward, every recording) or the authors' IP form (``divergence``)
    kl: KLEstimator = variant(OURS)
    # when MSRD runs (from start_msrd strategies on): after "every" arrival (ours; the authors' IP code) or only
    # after a new strategy and at the last arrival, "new_or_last" (their LL/BW code, G src/airl/dmsrd.py 458)
    msrd_after: str = variant("every")
    # a mixture's weights in the MSRD round right after it arrived: the "chosen" ones, or all zero as the
    # authors' IP code has them ("zero_first_round": algos/dmsrd_algo.py builds the weights array at line 176,
    # before mixture_optimize writes the new row at 358-359), so BCD pushes every r_S_j down on its states
    new_mixture_weights: str = variant("chosen")

    def __post_init__(self):
        for name, allowed in (("msrd_after", ("every", "new_or_last")),
                              ("new_mixture_weights", ("chosen", "zero_first_round"))):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name}: expected one of {allowed}, got {getattr(self, name)!r}")


@dataclass
class Flair:
    """The learner's state: strategies, the demonstrations seen, their weights and the record."""

    domain: str
    cfg: FlairConfig
    seed: int
    strategies: list[GaussianMLPPolicy] = field(default_factory=list)
    demos: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)  # (states (N,H+1,d), actions)
    demo_ids: list[int] = field(default_factory=list)  # their indices in the arriving data set
    weights: list[np.ndarray] = field(default_factory=list)  # one per demonstration, length K
    pure: list[int] = field(default_factory=list)  # per strategy, its demonstration's position in demos
    records: list[dict] = field(default_factory=list)
    msrd: MSRD | None = None
    progress: bool = False  # bars for each arrival's mixture search and MSRD (``run`` sets it)

    @property
    def distilled(self) -> bool:
        """Whether MSRD + BCD has run (from ``start_msrd`` strategies on): the task and strategy
        rewards mean something only then."""
        return any("msrd_episodes" in r for r in self.records)

    def _kl_objective(self, states: np.ndarray, policies, tag) -> MixtureObjective:
        return MixtureObjective.for_trajectories(self.domain, policies, states, self.cfg.rollouts,
                                                 int_seed(self.seed, "flair-kl", *tag), self.cfg.kl)

    def _new_strategy(self, demo_id: int, states, actions):
        """A new strategy's AIRL model, trained on this demonstration alone (cached)."""
        model, _, _ = airl_train.train_airl(self.domain, states, actions, self.cfg.airl, self.seed,
                                         label=f"AIRL demo {demo_id}")
        return model

    def observe(self, demo_id: int, states: np.ndarray, actions: np.ndarray,
                save: Callable[[dict], None] | None = None, last: bool = False) -> dict:
        """Process one demonstration: ``states`` (N, H + 1, d), ``actions`` (N, H, a); ``save``: see
        ``_finish``; ``last``: the run's last arrival (``msrd_after="new_or_last"`` runs MSRD after it)."""
        cfg, t0 = self.cfg, time.perf_counter()
        rec = {"demo": int(demo_id), "strategies_before": len(self.strategies), "candidates": [], "kl": [],
               "mixture_episodes": 0, "airl_episodes": 0}
        if cfg.msrd_after != "every":  # kept in the record, which a resumed arrival finishes from
            rec["last"] = bool(last)
        self.demos.append((states, actions))
        self.demo_ids.append(int(demo_id))
        if not self.strategies:
            self._add(self._new_strategy(demo_id, states, actions))
            rec.update(decision="new strategy", reason="first demonstration", best_kl=None, new_kl=None,
                       airl_episodes=cfg.airl.iterations * cfg.airl.episodes_per_iteration)
        else:
            k = len(self.strategies)
            obj = self._kl_objective(states, self.strategies, ("mixture", demo_id))
            res = search(obj, make_optimiser(cfg.optimiser, k, int_seed(self.seed, "flair-opt", demo_id),
                                             batch=cfg.search.batch), cfg.search,
                         desc=f"mixtures for demo {demo_id}" if self.progress else None)
            rec.update(candidates=res.weights.tolist(), kl=res.kl.tolist(), best_kl=res.best_kl,
                       mixture_episodes=res.episodes)
            if res.best_kl < cfg.search.epsilon:
                self.weights.append(res.best_weights / res.best_weights.sum())
                rec.update(decision="mixture", reason=f"best KL {res.best_kl:.3g} < epsilon {cfg.search.epsilon:g}",
                           new_kl=None)
            else:
                model = self._new_strategy(demo_id, states, actions)
                new_kl = float(self._kl_objective(states, [model.policy], ("new", demo_id))(np.ones((1, 1)))[0])
                rec.update(new_kl=new_kl, airl_episodes=cfg.airl.iterations * cfg.airl.episodes_per_iteration,
                           mixture_episodes=res.episodes + cfg.rollouts)
                if new_kl < res.best_kl:
                    self._add(model)
                    rec.update(decision="new strategy",
                               reason=f"best mixture KL {res.best_kl:.3g} >= epsilon; new policy's {new_kl:.3g} lower")
                else:
                    self.weights.append(res.best_weights / res.best_weights.sum())
                    rec.update(decision="mixture",
                               reason=f"best mixture KL {res.best_kl:.3g} >= epsilon but new policy's {new_kl:.3g} "
                                      "is no lower")
        return self._finish(rec, t0, 0, save)

    def resume(self, pending: dict, save: Callable[[dict], None] | None = None) -> dict:
        """Finish the arrival a checkpoint left in MSRD (``pending``: its record so far, the MSRD
        iterations done and the seconds spent)."""
        return self._finish(dict(pending["rec"]), time.perf_counter() - pending["wall_s"], pending["msrd_done"], save)

    def _finish(self, rec: dict, t0: float, done: int, save) -> dict:
        """MSRD + BCD from iteration ``done`` (after every ``MSRD_CHECKPOINT_EVERY``, ``save`` gets
        what ``resume`` needs), then the arrival's record."""
        cfg = self.cfg
        scheduled = cfg.msrd_after == "every" or rec["decision"] == "new strategy" or rec.get("last", False)
        if len(self.strategies) >= cfg.start_msrd and scheduled:
            def chunk(d):
                if save is not None:
                    save({"rec": rec, "msrd_done": d, "wall_s": time.perf_counter() - t0})

            weights = np.stack(self.weights)
            if cfg.new_mixture_weights == "zero_first_round" and rec["decision"] == "mixture":
                weights[-1] = 0.0
            self.msrd.set_demonstrations(self.demos, weights, self.pure)
            self.msrd.train(tag=rec["demo"], start=done, after=chunk, every=MSRD_CHECKPOINT_EVERY,
                            desc=f"MSRD after demo {rec['demo']} (K={len(self.strategies)})" if self.progress else None)
            rec["msrd_episodes"] = cfg.msrd.iterations * cfg.msrd.episodes_per_iteration * len(self.strategies)
        rec.update(weights=self.weights[-1].tolist(), strategies_after=len(self.strategies),
                   wall_s=time.perf_counter() - t0, horizon=get_domain(self.domain).horizon)
        self.records.append(rec)
        return rec

    def _add(self, model) -> None:
        """Strategy K from a trained ``AIRL`` model: its policy, and its nets into MSRD."""
        if self.msrd is None:
            d = get_domain(self.domain)
            self.msrd = MSRD(self.domain, d.obs_dim, d.act_dim, self.cfg.msrd, int_seed(self.seed, "flair-msrd"))
        self.weights = [np.append(w, 0.0) for w in self.weights]  # earlier demonstrations: weight 0 on it
        self.strategies.append(model.policy)
        self.msrd.add_strategy(model.policy, model)
        self.pure.append(len(self.demos) - 1)
        self.weights.append(np.eye(len(self.strategies))[-1])

    # -- checkpoints: tensors and plain containers only (read back with weights_only=True) --
    def state(self) -> dict:
        return {"strategies": [p.state_dict() for p in self.strategies], "demo_ids": self.demo_ids,
                "weights": [w.tolist() for w in self.weights], "pure": self.pure, "records": self.records,
                "msrd": None if self.msrd is None else self.msrd.state()}

    def load_state(self, st: dict, demos: list[tuple[np.ndarray, np.ndarray]]) -> None:
        s = get_domain(self.domain)
        hidden = self.cfg.airl.policy_hidden
        self.strategies = [GaussianMLPPolicy.from_weights(sd, s.obs_dim, s.act_dim, hidden) for sd in st["strategies"]]
        self.demo_ids, self.pure, self.records = list(st["demo_ids"]), list(st["pure"]), list(st["records"])
        self.weights = [np.asarray(w) for w in st["weights"]]
        self.demos = demos
        if st["msrd"] is not None:
            self.msrd = MSRD(self.domain, s.obs_dim, s.act_dim, self.cfg.msrd, int_seed(self.seed, "flair-msrd"))
            self.msrd.load_state(st["msrd"], self.strategies)
            self.msrd.set_demonstrations(self.demos, np.stack(self.weights), self.pure)


def lifelong_key(domain: str, ds, order: list[int], cfg: FlairConfig, seed: int) -> str:
    """The key of a lifelong run: its version (and MSRD's and AIRL's), configuration, order, seed
    and the content of the demonstrations it sees."""
    arrays = [ds.transitions(i) for i in order]
    return artefact_key("lifelong", LIFELONG_VERSION,
                        {"domain": get_domain(domain), "config": cfg, "order": [int(i) for i in order], "seed": seed,
                         "msrd_version": MSRD_VERSION, "airl_version": airl_train.AIRL_VERSION},
                        [arrays_sha256(*[a for pair in arrays for a in pair])])


def run(domain: str, ds, order: list[int], cfg: FlairConfig, seed: int, checkpoint: Path | str | None = None,
        progress: bool = True) -> Flair:
    """FLAIR over the demonstrations of ``ds`` in ``order``, checkpointing after each one and
    resuming from ``checkpoint`` if it exists (with the same data, order and configuration)."""
    from flair_lib.base.progress import tqdm

    learner = Flair(domain, cfg, seed, progress=progress)
    meta = {"order": [int(i) for i in order], "config": repr(keyed_asdict(cfg)), "seed": seed,
            "torch_threads": torch.get_num_threads(), "version": LIFELONG_VERSION, "msrd_version": MSRD_VERSION}
    ck = Checkpoint(checkpoint, meta, f"FLAIR lifelong run ({domain})")
    if (saved := ck.load()) is not None:
        learner.load_state(saved["learner"], [ds.transitions(i) for i in saved["learner"]["demo_ids"]])
    pending = None if saved is None else saved["learner"].get("pending")

    def save(p: dict | None = None) -> None:
        ck.save({"learner": {**learner.state(), "pending": p}})

    bar = tqdm(order, desc=f"FLAIR {domain}", disable=not progress, initial=len(learner.records), total=len(order))

    def done(rec: dict) -> None:
        # the postfix before the update, which draws the bar: set after it, the line showed the arrival before
        bar.set_postfix({"K": len(learner.strategies), "last": rec["decision"]}, refresh=False)
        bar.update(1)

    if pending is not None:  # an arrival interrupted in its MSRD
        rec = learner.resume(pending, save)
        save()
        done(rec)
    for pos in range(len(learner.records), len(order)):
        i = order[pos]
        done(learner.observe(i, *ds.transitions(i), save, last=pos == len(order) - 1))
        save()
    bar.close()
    return learner


def arrival_order(n: int, seed: int) -> list[int]:
    """The seeded order in which the demonstrations arrive."""
    return [int(i) for i in rng(seed, "arrival-order").permutation(n)]
