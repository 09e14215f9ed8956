"""Table 1 from simulated participants (supplementary §1.3.2-1.4). Everything here is simulated:
the participants, their demonstrations and their questionnaire answers.

- A **participant** prefers a personal strike: a blend of the four prototypes (Dirichlet weights on
  their paddle direction, speed, blade tilt and path length) with a personal variation on top. They
  give five kinesthetic demonstrations of it, each planned for the ball of its own launch.
- **FLAIR's side**: 20 policy mixtures of the four strike policies, drawn once and shared by all
  participants; the best and worst for a participant are those with the smallest and largest
  ``kl_knn`` between the participant's demonstration states and the mixture's rollout states.
- **Learning from scratch**: the three warm-start phases on the participant's best demonstration,
  under a budget of 20 episodes on the robot.
- **The questionnaire**: the ten items of §1.3.2, answered after each of 12 strikes by the
  respondent model below.

The respondent model (parameters fixed from first principles, never tuned to the outcome):
a participant sees whether the robot touched the ball, got it over the net, landed it, and how far
from the target spot it landed; and how the paddle moved compared with their own demonstrations.
- task quality u_task in [0, 1]: a quarter each for contact, over the net, landed, and closeness
  (1 at the spot, 0 at ``far`` = 0.75 m, half the far side's length, or when it did not land);
- style similarity u_style = exp(-D / ``style_scale``), D the RMS distance (m) between the paddle
  path and the nearest of the participant's own demonstrated paths; ``style_scale`` = 0.10 m, a
  paddle's width: a path within a paddle's width of one's own reads as one's own motion;
- or, the **descriptor respondent** (``style="descriptors"``, a variant of the sensitivity table):
  the participant judges the intended strike from what a player sees of it, not from the path:
  at the paddle's fastest step the direction and speed of its motion and the blade's tilt, and the
  ball's exit spin and apex (``descriptors``). D is the RMS of each descriptor's difference from
  the mean of their own demonstrations, in units of the four prototypes' spread of that descriptor
  (a strike one prototype-spread away reads as e^-1 one's own); the spin and apex count only when
  the robot touched the ball. A participant also perceives jerk (the paper's participants called
  the from-scratch policies jerky): u_style is multiplied by min(1, J_own / J), J the paddle path's
  dimensionless jerk (speed and size do not count, only smoothness), so a strike twice as jerky as
  their own reads as half their style;
- a positively worded item is answered round(1 + 4 u + b + e), clipped to 1-5, with a per-person
  bias b ~ N(0, ``bias_sd`` = 0.5) (a half-point leniency spread) and e ~ N(0, ``noise_sd`` = 0.6)
  per answer (a little more than half a scale point); a negatively worded item (4, 5, 6, 9, 10) is
  answered 6 minus that, and reverse-coded back when scored.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from flair_lib.base.cache import declare_kind
from flair_lib.tabletennis.strikes import DEMO_NOISE, STRIKES, Strike

# Bump when the same config, seed and demonstrations would train another learn-from-scratch policy;
# tests/test_fingerprints.py fails until it is bumped.
SCRATCH_VERSION = declare_kind("scratch", 1)

# (text, component, negatively worded), as in the supplementary
ITEMS = [
    ("The robot did a good job performing the task using the style I demonstrated.", "strategy", False),
    ("The robot understands my style in performing the task.", "strategy", False),
    ("The robot paid attention to the style I demonstrated.", "strategy", False),
    ("The robot failed to imitate the style I demonstrated for the task.", "strategy", True),
    ("The robot tried to perform the task using its own style.", "strategy", True),
    ("The robot ignored my preferences for how to do the task.", "strategy", True),
    ("The robot attempted to accomplish the task.", "task", False),
    ("The robot knows how to hit the targeted spot.", "task", False),
    ("The robot did not work on assigned task.", "task", True),
    ("The robot performed the task poorly.", "task", True),
]
PROTOTYPES = list(STRIKES)


@dataclass(frozen=True)
class Respondent:
    bias_sd: float = 0.5
    noise_sd: float = 0.6
    far: float = 0.75  # m from the target spot at which closeness reaches 0
    style_scale: float = 0.10  # m
    style: str = "path"  # "path" (the paddle path's distance) or "descriptors" (the strike's descriptors, jerk)
    # the descriptor respondent's unit per descriptor: the four prototypes' spread (``descriptor_scales``)
    descriptor_scales: tuple[tuple[str, float], ...] | None = None

    def __post_init__(self):
        if self.style not in ("path", "descriptors"):
            raise ValueError(f"style: expected 'path' or 'descriptors', got {self.style!r}")
        if self.style == "descriptors" and self.descriptor_scales is None:
            raise ValueError("style='descriptors' needs descriptor_scales (user_study.descriptor_scales)")


@dataclass(frozen=True)
class Participant:
    index: int
    weights: tuple[float, ...]  # over PROTOTYPES
    strike: Strike
    bias: float  # questionnaire leniency


def blend(weights: np.ndarray, r: np.random.Generator, variation: float = 0.1) -> Strike:
    """A personal strike: the weighted mean of the prototypes' shape, varied by ``variation``
    (relative on speed and length, absolute radians on the direction's angle and the tilt)."""
    protos = [STRIKES[p] for p in PROTOTYPES]
    ang = np.array([np.arctan2(s.direction[1], s.direction[0]) for s in protos]) @ weights
    ang += r.normal(0, variation)
    speed = float(np.array([s.speed for s in protos]) @ weights) * (1 + r.normal(0, variation))
    tilt = float(np.array([s.tilt for s in protos]) @ weights) + r.normal(0, variation)
    length = float(np.array([s.length for s in protos]) @ weights) * (1 + r.normal(0, variation))
    return Strike("personal", (float(np.cos(ang)), float(np.sin(ang))), max(speed, 0.3), tilt, max(length, 0.1))


def participants(n: int, r: np.random.Generator, respondent: Respondent = Respondent()) -> list[Participant]:
    """``n`` simulated participants, each a Dirichlet(1/2) blend of the four prototypes (mostly near
    one or two of them, as people are) plus variation."""
    out = []
    for i in range(n):
        w = r.dirichlet(np.full(len(PROTOTYPES), 0.5))
        out.append(Participant(i, tuple(w.tolist()), blend(w, r), float(r.normal(0, respondent.bias_sd))))
    return out


def demonstrate(env, person: Participant, launches: list[int], ik, r: np.random.Generator,
                noise: tuple[float, float, float] = DEMO_NOISE) -> list[dict]:
    """The participant's kinesthetic demonstrations, one per launch, each replayed on the robot:
    episodes as ``strikes.play`` returns them, plus the demonstration (``demo``). ``noise``: the
    demonstrator's timing (s), position (m) and tilt (rad) spread."""
    from flair_lib.tabletennis.strikes import plan, play

    eps = []
    for launch in launches:
        env.reset(seed=launch)
        demo = plan(env, person.strike, r, ik, noise)
        eps.append({**play(env, None, launch, demo, beta=1.0), "demo": demo})
    return eps


def practised_participant(index: int, draw_rng, env, launches: list[int], ik, demo_rng: np.random.Generator,
                          noise: tuple[float, float, float] = DEMO_NOISE, max_draws: int = 10,
                          respondent: Respondent = Respondent()) -> tuple[Participant, list[dict], int]:
    """A practised player: they keep a personal strike only if more than half of its demonstrations
    land, else they try another (``draw_rng(k)``: the generator of the k-th try, at most
    ``max_draws``; the last is kept if none lands). Returns the participant, their demonstrations
    and the number of strikes they tried."""
    for k in range(max_draws):
        r = draw_rng(k)
        w = r.dirichlet(np.full(len(PROTOTYPES), 0.5))
        person = Participant(index, tuple(w.tolist()), blend(w, r), float(r.normal(0, respondent.bias_sd)))
        eps = demonstrate(env, person, launches, ik, demo_rng, noise)
        if sum(e["outcome"]["landed"] for e in eps) > len(eps) / 2:
            break
    return person, eps, k + 1


def path_distance(paddle: np.ndarray, own: list[np.ndarray]) -> float:
    """RMS distance (m) between a paddle path (T + 1, 3) and the nearest of ``own``, every 10 steps."""
    return float(min(np.sqrt(((paddle[::10] - p[::10]) ** 2).sum(1).mean()) for p in own))


DT = 0.01  # s between recorded paddle positions (the policy's 100 Hz)
DESCRIPTORS = ("direction", "speed", "tilt", "spin", "apex")


def descriptors(ep: dict) -> dict:
    """What a player sees of a strike (an episode of ``strikes.play``): at the paddle's fastest step,
    the unit ``direction`` (3,) and ``speed`` (m/s) of its motion and the blade's ``tilt`` above
    horizontal (rad, the face toward the far side); the ball's exit ``spin`` (rad/s) and ``apex``
    above the table (m), NaN without contact; and ``jerk``, the paddle path's dimensionless jerk."""
    path = np.asarray(ep["paddle"], dtype=float)
    v = np.diff(path, axis=0) / DT
    k = int(np.argmax(np.linalg.norm(v, axis=1)))
    speed = float(np.linalg.norm(v[k]))
    n = np.asarray(ep["blade_normal"][k + 1], dtype=float)
    n = n if n[0] >= 0 else -n
    # dimensionless jerk (Hogan & Sternad 2009), sqrt(T^5 / L^2 * integral |jerk|^2 dt): smoothness alone, the
    # same for a swing and the same swing made faster or longer
    j = np.diff(path, n=3, axis=0) / DT**3
    duration, length = DT * (len(path) - 1), float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    jerk = np.sqrt(duration**5 / max(length, 1e-9) ** 2 * float((j**2).sum()) * DT)
    o = ep["outcome"]
    return {"direction": v[k] / max(speed, 1e-9), "speed": speed, "tilt": float(np.arcsin(np.clip(n[2], -1, 1))),
            "spin": float(o["spin"]), "apex": float(o["apex"]),
            "jerk": float(jerk)}


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.arccos(np.clip(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)), -1.0, 1.0)))


def descriptor_scales(prototype_episodes: list[dict]) -> tuple[tuple[str, float], ...]:
    """Each descriptor's spread over the prototypes' own replays (one episode each): the standard
    deviation, and for the direction the RMS angle to the prototypes' mean direction."""
    ds = [descriptors(e) for e in prototype_episodes]
    mean_dir = np.mean([d["direction"] for d in ds], axis=0)
    out = [("direction", float(np.sqrt(np.mean([_angle(d["direction"], mean_dir) ** 2 for d in ds]))))]
    out += [(k, float(np.nanstd([d[k] for d in ds]))) for k in DESCRIPTORS[1:]]
    bad = [k for k, v in out if not np.isfinite(v) or v <= 0]
    if bad:
        raise ValueError(f"prototype replays: descriptors {bad} have no spread (did every prototype touch the ball?)")
    return tuple(out)


def descriptor_distance(ep: dict, own: list[dict], scales: tuple[tuple[str, float], ...]) -> float:
    """RMS over the descriptors of the strike's difference from the mean of ``own`` (episodes), each
    in units of ``scales``; spin and apex only where both the strike and one's own touched the ball."""
    d, mine, unit = descriptors(ep), [descriptors(e) for e in own], dict(scales)
    terms = [_angle(d["direction"], np.mean([m["direction"] for m in mine], axis=0)) / unit["direction"]]
    for k in DESCRIPTORS[1:]:
        ref = np.array([m[k] for m in mine], dtype=float)
        if np.isfinite(d[k]) and np.isfinite(ref).any():
            terms.append((d[k] - np.nanmean(ref)) / unit[k])
    return float(np.sqrt(np.mean(np.square(terms))))


def observe(ep: dict, own: list[dict], respondent: Respondent = Respondent()) -> dict:
    """What the participant perceives of one strike: ``u_task`` and ``u_style`` in [0, 1]. ``own``:
    the episodes of their own demonstrations' replays."""
    o = ep["outcome"]
    d = o["target_distance"]
    close = max(0.0, 1.0 - d / respondent.far) if o["landed"] and np.isfinite(d) else 0.0
    u_task = 0.25 * (o["contact"] + o["over_net"] + o["landed"] + close)
    dist = path_distance(ep["paddle"], [e["paddle"] for e in own])
    if respondent.style == "path":
        u_style = float(np.exp(-dist / respondent.style_scale))
    else:
        jerk_own = float(np.mean([descriptors(e)["jerk"] for e in own]))
        u_style = float(np.exp(-descriptor_distance(ep, own, respondent.descriptor_scales))
                        * min(1.0, jerk_own / max(descriptors(ep)["jerk"], 1e-12)))
    return {"u_task": float(u_task), "u_style": u_style, "path_distance": dist, "landed": bool(o["landed"])}


def respond(u_task: float, u_style: float, bias: float, r: np.random.Generator,
            respondent: Respondent = Respondent()) -> np.ndarray:
    """Raw answers to the ten items (1-5), before reverse coding."""
    out = []
    for _, component, negative in ITEMS:
        u = u_style if component == "strategy" else u_task
        x = int(np.clip(np.rint(1 + 4 * u + bias + r.normal(0, respondent.noise_sd)), 1, 5))
        out.append(6 - x if negative else x)
    return np.array(out)


def score(raw: np.ndarray) -> tuple[int, int]:
    """(strategy, task) of one questionnaire after reverse-coding the negative items: 6-30 and 4-20
    per strike; summed over four strikes they give the paper's 24-120 and 16-80."""
    raw = np.asarray(raw)
    if raw.shape != (len(ITEMS),) or raw.min() < 1 or raw.max() > 5:
        raise ValueError(f"answers: expected {len(ITEMS)} integers in 1-5, got {raw.tolist()}")
    coded = np.array([6 - x if neg else x for x, (_, _, neg) in zip(raw, ITEMS, strict=True)])
    strat = int(sum(x for x, (_, c, _) in zip(coded, ITEMS, strict=True) if c == "strategy"))
    return strat, int(coded.sum() - strat)


def administer(env, person: Participant, acts: dict, own: list[dict], repeats: int, launch,
               r: np.random.Generator, respondent: Respondent = Respondent()) -> tuple[list[dict], list[dict]]:
    """The questionnaire protocol for one participant: each policy of ``acts`` (name -> action
    function) strikes ``repeats`` times in an order shuffled by ``r``, strike j on feeder launch
    ``launch(j)``; after each strike the participant answers the ten items. ``own``: the episodes
    of their own demonstrations' replays. Returns ``(answers, seen)``: one row per strike with the
    strategy and task scores and the raw items, and one with what the participant perceived."""
    from flair_lib.tabletennis.strikes import play

    answers, seen = [], []
    order = r.permutation([name for name in acts for _ in range(repeats)])
    for j, name in enumerate(order):
        ep = play(env, acts[name], launch(j))
        saw = observe(ep, own, respondent)
        raw = respond(saw["u_task"], saw["u_style"], person.bias, r, respondent)
        strategy, task = score(raw)
        seen.append({"participant": person.index, "policy": str(name), "order": j, **saw})
        answers.append({"participant": person.index, "policy": str(name), "strategy": strategy, "task": task,
                        **{f"item {i + 1}": int(x) for i, x in enumerate(raw)}})
    return answers, seen


def demos_digest(episodes: list[dict]) -> str:
    """sha256 of a participant's demonstrations (their joint trajectories): the input of their
    cached policies."""
    h = hashlib.sha256()
    for e in episodes:
        h.update(np.ascontiguousarray(e["demo"].q, dtype=np.float64).tobytes())
    return h.hexdigest()


def learn_from_scratch(env, episodes: list[dict], index: int, cfg, seed: int):
    """Participant ``index``'s learning-from-scratch policy: the three warm-start phases
    (``strike_policies.warm_start`` with ``cfg``) on the demonstration whose own replay did best,
    on the launches of the stream ``("scratch", index)``; cached by configuration, seed, the
    demonstrations and the code. Returns ``(StrikePolicy, history)``."""
    from flair_lib.base import cache
    from flair_lib.base.seeding import torch_generator
    from flair_lib.tabletennis import environment, strike_policies, strikes

    k = max(range(len(episodes)), key=lambda i: strikes.score(episodes[i]["outcome"]))
    key = cache.artefact_key("scratch", SCRATCH_VERSION, {"participant": index, "warm_start": cfg, "seed": seed,
                                                          "demo": k},
                             [demos_digest(episodes), environment.scene_sha256()])

    def build(work):
        policy, hist, _ = strike_policies.warm_start(
            env, episodes[k]["demo"], strike_policies.launch_seed(seed, "participant", index, k),
            lambda j: strike_policies.launch_seed(seed, "scratch", index, j), cfg, seed + index, progress=False)
        return {"policy": policy.state_dict()}, {"history": hist}

    tensors, meta, _ = cache.load_or_build(cache.Entry("scratch", key), build)
    policy = strike_policies.StrikePolicy(cfg.hidden, torch_generator(seed, "scratch-policy", index))
    policy.load_state_dict(tensors["policy"])
    return policy, meta["history"]
