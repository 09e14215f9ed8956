"""AIRL from scratch on the simulated table-tennis robot, under the user study's budget.

The supplementary (§1.4) says the authors also tried to learn a participant's strike with AIRL within
the same 20 robot episodes as the warm-start baseline, and got no usable policy. This runs that
attempt with the project's AIRL (``flair_lib.irl.airl``: state-only reward and shaping nets, the
discriminator logit f - log pi of the current policy, the fusion buffer, TRPO on the learned reward
r(s_t)); only the rollouts differ, since the robot is one MuJoCo scene and not a batched engine.

Explicit, as for every AIRL here: gamma_D = ``cfg.gamma_d``; a demonstration's last next-state is
its last observed state repeated (``strikes.play`` records the 100 observations that precede
the 100 actions; the episode has a fixed horizon, so no terminal state is implied); the policy sees
only the learned reward (the robot gives none).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from types import SimpleNamespace

import numpy as np

from flair_lib.base.cache import declare_kind
from flair_lib.base.seeding import rng, torch_generator
from flair_lib.irl.airl import AIRL, AIRLConfig
from flair_lib.tabletennis.environment import TableTennisEnv

# Bump when the same budget, seed and demonstrations would train another robot AIRL policy (AIRL,
# TRPO or the strike environment included); tests/test_fingerprints.py fails until it is bumped.
TT_AIRL_VERSION = declare_kind("tt_airl", 1)


@dataclass(frozen=True)
class ScratchAIRL:
    """The budget (the profile's ``UserStudy`` sets it) and the robot-specific settings; everything
    else is ``AIRLConfig``'s."""

    episodes: int = 20  # robot episodes in all (the user study's budget)
    episodes_per_iteration: int = 5
    # the action is a change of joint targets bounded by 0.2 rad a step: AIRLConfig's initial std of
    # exp(-0.5) = 0.61 rad would saturate every joint on every step; 0.05 rad is a quarter of the bound
    init_log_std: float = float(np.log(0.05))
    airl: AIRLConfig = field(default_factory=lambda: AIRLConfig(fusion_size=50, policy_hidden=(64, 64)))

    def __post_init__(self):
        if self.episodes < self.episodes_per_iteration or self.episodes_per_iteration < 1:
            raise ValueError(f"episodes: expected at least episodes_per_iteration "
                             f"({self.episodes_per_iteration}, itself >= 1), got {self.episodes}")

    def config(self) -> AIRLConfig:
        """AIRL's settings: ``episodes // episodes_per_iteration`` iterations."""
        return replace(self.airl, iterations=self.episodes // self.episodes_per_iteration,
                       episodes_per_iteration=self.episodes_per_iteration, init_log_std=self.init_log_std)


def episode_arrays(episodes: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """States ``(N, 101, 17)`` (the last repeated as the final next-state) and actions ``(N, 100, 7)``
    (the executed Equation 1 actions) of replayed demonstrations."""
    states = np.stack([np.concatenate([e["obs"], e["obs"][-1:]]) for e in episodes])
    return states, np.stack([e["actions"] for e in episodes])


class TableTennisAIRL(AIRL):
    """AIRL whose rollouts are episodes of ``TableTennisEnv`` on fresh launches (``launches(k)``)."""

    def __init__(self, env: TableTennisEnv, demos: list[dict], launches: Callable[[int], int], cfg: AIRLConfig,
                 seed: int):
        if cfg.policy_reward != "r":
            raise ValueError(f"policy_reward: only 'r' is implemented on the robot, got {cfg.policy_reward!r}")
        states, actions = episode_arrays(demos)
        super().__init__("table_tennis", states, actions, cfg, seed)
        self.env, self.launches, self.k = env, launches, 0

    def rollouts(self, n: int, i: int) -> SimpleNamespace:
        """``n`` episodes of the current (sampled) policy; states (n, H + 1, 17), actions (n, H, 7)."""
        g = torch_generator(self.seed, "tt-airl-actions", i)
        states, actions, outcomes = [], [], []
        for _ in range(n):
            obs, _ = self.env.reset(seed=self.launches(self.k))
            self.k += 1
            s, a = [obs], []
            for _t in range(self.env.robot.horizon):
                a.append(self.policy.act(obs, g))
                obs, *_ = self.env.step(a[-1])
                s.append(obs)
            states.append(s), actions.append(a), outcomes.append(self.env.outcome())
        st = np.array(states, dtype=np.float32)
        return SimpleNamespace(states=st, actions=np.array(actions, dtype=np.float32), n=n, outcomes=outcomes)

    def iteration(self, i: int) -> dict[str, float]:
        """``AIRL.iteration`` with the robot's rollouts in place of the batched engine's."""
        cfg = self.cfg
        traj = self.rollouts(cfg.episodes_per_iteration, i)
        r = rng(self.seed, "tt-airl-disc", i)
        losses, accs = zip(*(self._disc_step(traj, r) for _ in range(cfg.disc_updates)), strict=True)
        self.fusion.add(traj.states, traj.actions, r)
        learned = self.reward(traj.states[:, :-1])
        self.trpo.update(traj.states, traj.actions, learned, generator=torch_generator(self.seed, "tt-airl-v", i))
        return {"iteration": i, "episodes": self.k, "disc_acc": float(np.mean(accs)),
                "disc_loss": float(np.mean(losses)), "learned_return": float(learned.sum(1).mean()),
                "contact": float(np.mean([o["contact"] for o in traj.outcomes])),
                "landed": float(np.mean([o["landed"] for o in traj.outcomes]))}

    def fit(self) -> list[dict]:
        """All iterations of the budget; one history row each."""
        return [self.iteration(i) for i in range(self.cfg.iterations)]


def airl_from_scratch(env: TableTennisEnv, episodes: list[dict], index: int, budget: ScratchAIRL, seed: int):
    """Participant ``index``'s AIRL policy trained on all of their replayed demonstrations within
    ``budget``, on the launches of the stream ``("airl", index)``; cached by configuration, seed, the
    demonstrations and the code. Returns ``(act, history)``: ``act`` is the policy's mean action."""
    from flair_lib.base import cache
    from flair_lib.rl import policies
    from flair_lib.tabletennis import environment, strike_policies, user_study

    key = cache.artefact_key("tt_airl", TT_AIRL_VERSION, {"participant": index, "budget": budget, "seed": seed},
                             [user_study.demos_digest(episodes), environment.scene_sha256()])
    cfg = budget.config()

    def build(work):
        model = TableTennisAIRL(env, episodes, lambda j: strike_policies.launch_seed(seed, "airl", index, j), cfg,
                                seed + index)
        hist = model.fit()
        return {"policy": model.policy.state_dict()}, {"history": hist}

    tensors, meta, _ = cache.load_or_build(cache.Entry("tt_airl", key), build)
    policy = policies.GaussianMLPPolicy(env.observation_space.shape[0], env.action_space.shape[0], cfg.policy_hidden,
                                        init_log_std=cfg.init_log_std)
    policy.load_state_dict(tensors["policy"])
    return (lambda obs: policy.act(obs, deterministic=True)), meta["history"]
