"""Every artefact a profile makes, its key and whether it is there (``flair cache keys``).

Keys are computed from declared versions, configurations and inputs, never by training: an
artefact whose inputs are themselves still to be made (the participants' policies, made from their
simulated demonstrations) is listed with the inputs it waits for instead of a key.
"""

from __future__ import annotations

import functools
import pkgutil
from importlib import import_module

from flair_lib.artifact import demo_sets, experiments
from flair_lib.artifact.catalogue.studies import STUDIES, study
from flair_lib.artifact.demo_sets import StaleDataset
from flair_lib.artifact.profiles import Profile, get_profile
from flair_lib.base.cache import KINDS, Entry, load_checkpoint
from flair_lib.base.paths import cache_dir, repo_root
from flair_lib.base.resume import META
from flair_lib.data import DataFormatError
from flair_lib.rl.experts import expert_key
from flair_lib.tabletennis import mixing
from flair_lib.tabletennis.strike_policies import strike_key
from flair_lib.tabletennis.strikes import STRIKES


@functools.cache
def _import_producers() -> None:
    import flair_lib

    for m in pkgutil.walk_packages(flair_lib.__path__, "flair_lib."):
        if not m.name.startswith("flair_lib.artifact") and not m.name.endswith("__main__"):
            import_module(m.name)
    for nb in STUDIES:
        study(nb)


def declared_kinds() -> dict[str, int]:
    """Every artefact kind the code makes and its version. Each producer declares its own where it makes
    it (``cache.declare_kind``), so every module below the artifact layer and every study is imported first."""
    _import_producers()
    return dict(KINDS)


def current_version(kind: str) -> int:
    """The version the code declares for artefacts of ``kind``."""
    versions = declared_kinds()
    if kind not in versions:
        raise KeyError(f"unknown artefact kind {kind!r}; expected one of {sorted(versions)}")
    return versions[kind]


def stale_reasons(doc: dict) -> list[str]:
    """Why a results document no longer matches what the code makes (empty: current). A document
    is stale when an artefact it used was made at another version than the code declares, when a
    dataset it used is not the one the code would make now, or when its profile's settings differ."""
    from flair_lib.artifact.catalogue.studies import settings_read_by
    from flair_lib.artifact.profiles import PROFILE_NAMES

    if "artefacts" not in doc:
        return ["it predates results that record their artefacts"]
    reasons = []
    profile = doc.get("profile")
    if profile in PROFILE_NAMES:
        nb, had = doc.get("notebook", ""), doc.get("settings")
        now = settings_read_by(nb, _jsonable_settings(profile))
        if not isinstance(had, dict) or settings_read_by(nb, had) != now:
            changed = sorted(k for k in now if not isinstance(had, dict) or had.get(k) != now[k])
            reasons.append(f"the {profile} profile's settings this notebook reads changed since ({', '.join(changed)})")
    from flair_lib.artifact.catalogue.studies import study_version

    nb_name = doc.get("notebook", "")
    made, now_v = doc.get("study_version", 1), study_version(nb_name)
    if made != now_v:  # results from before study versions count as version 1
        reasons.append(f"study {nb_name}: made at version {made}, the code declares {now_v}")
    sets = None
    for a in doc["artefacts"]:
        kind, key, version = a.get("kind"), a.get("key"), a.get("version")
        try:
            now = current_version(kind)
        except KeyError:
            reasons.append(f"{kind} {key}: a kind the code no longer makes")
            continue
        if version != now:
            reasons.append(f"{kind} {key}: made at version {version}, the code declares {now}")
        elif kind.startswith("set-") and profile in PROFILE_NAMES:
            if sets is None:
                sets = {r["key"] for r in artefacts_of_sets(get_profile(profile))}
            if key not in sets:
                reasons.append(f"{kind} {key}: not a set the code makes at {profile} now")
    return reasons


def _jsonable_settings(profile: str) -> dict:
    import json

    from flair_lib.base.files import to_jsonable

    return json.loads(json.dumps(to_jsonable(get_profile(profile).to_dict())))


def artefacts_of_sets(P: Profile) -> list[dict]:
    return [{"name": f"{d}_{w}", "key": demo_sets.set_key(d, w, P)} for d in demo_sets.CONTROL_DOMAINS
            for w in demo_sets.SETS]


def _row(kind: str, name: str, key: str | None, state: str, where: str = "") -> dict:
    return {"kind": kind, "name": name, "key": key, "state": state, "where": where}


def _entry(kind: str, name: str, key: str) -> dict:
    e = Entry(kind, key)
    return _row(kind, name, key, "cached" if e.exists() else "missing", str(e.path))


def _where(path) -> str:
    return str(path.relative_to(repo_root())) if path.is_relative_to(repo_root()) else str(path)


def artefacts(p: Profile) -> list[dict]:
    """One row per artefact of profile ``p``: kind, name, key (or None), state
    (cached / missing / current / stale / waits for ...) and where it lives."""
    rows = []
    for domain in demo_sets.CONTROL_DOMAINS:
        rows.append(_entry("expert", domain, expert_key(domain, demo_sets.expert_config(domain, p), p.seed)))
        rows.append(_entry("skills", domain, demo_sets.skills_key(domain, p)))
        rows.append(_entry("selection", domain, demo_sets.selection_key(domain, p)))
        for which in demo_sets.SETS:
            path = demo_sets.set_path(domain, which, p)
            state = "missing" if not path.exists() else "stale" if demo_sets.is_stale(domain, which, p) \
                else "current"
            rows.append(_row(f"set-{which}", f"{domain}_{which}", demo_sets.set_key(domain, which, p), state,
                             _where(path)))
        for bcd in (True, False):
            rows.append(_lifelong(domain, p, bcd, "diayn"))
    rows.append(_lifelong("lunar_lander", p, True, "reference"))
    t = p.table_tennis
    keys = [strike_key(strike, t.warm_start(), p.seed, t.demos_per_strike, replays=t.demo_replays)
            for strike in STRIKES.values()]
    rows += [_entry("strike", name, key) for name, key in zip(STRIKES, keys, strict=True)]
    rows.append(_entry("strike_mix", "all four, mixing phase",
                       mixing.mixing_key(keys, t.warm_start(), t.mixing(), p.seed)))
    seen = {(r["kind"], r["key"]) for r in rows if r["key"] is not None}
    for nb in STUDIES:  # what each study makes of its own (its module's ``artefacts``), each artefact once
        for a in getattr(study(nb), "artefacts", lambda _: [])(p):
            if a.key is None:
                rows.append(_row(a.kind, a.name, None, f"waits for {a.waits}"))
            elif (a.kind, a.key) not in seen:
                seen.add((a.kind, a.key))
                rows.append(_lifelong_row(a.name, a.key) if a.kind == "lifelong" else _entry(a.kind, a.name, a.key))
    waits = {"scratch": ("per participant", "the participants' demonstrations"),
             "tt_airl": ("per participant", "the participants' demonstrations"),
             "baseline": ("AIRL / MSRD at FLAIR's budget", "FLAIR's runs (their episode count)"),
             "infogail": ("InfoGAIL at FLAIR's budget", "FLAIR's runs (their episode count)")}
    for kind, (name, what) in waits.items():
        n = len([d for d in (cache_dir() / kind).glob("*") if (d / "meta.json").exists()])
        rows.append(_row(kind, name, None, f"waits for {what} ({n} entries of this kind cached)",
                         _where(cache_dir() / kind)))
    return rows


def _lifelong(domain: str, P: Profile, bcd: bool, demos: str) -> dict:
    spec = experiments.LifelongSpec(domain, demos, bcd=bcd)
    name = spec.tag
    try:
        key, _ = experiments.lifelong_checkpoint(P, spec)
    except StaleDataset:
        return _row("lifelong", name, None, f"waits for current demonstrations (make data PROFILE={P.name})")
    except DataFormatError:
        return _row("lifelong", name, None, f"waits for its demonstrations (make data PROFILE={P.name})")
    return _lifelong_row(name, key)


def _lifelong_row(name: str, key: str) -> dict:
    path = experiments.checkpoint_path(key)
    return _row("lifelong", name, key, _lifelong_state(path) if path.exists() else "missing", _where(path))


def lifelong_progress(path) -> tuple[int, int | None] | None:
    """(arrivals done, arrivals in all, None where the checkpoint predates its order) from a lifelong run's
    checkpoint at ``path``, read and never moved (the run may be writing it); None when it cannot be read."""
    state = load_checkpoint(path, owner=False)
    if state is None:
        return None
    order = state.get(META, {}).get("order")
    return len(state["learner"]["records"]), None if order is None else len(order)


def _lifelong_state(path) -> str:
    """``checkpointed: k of n arrivals`` from the run's checkpoint."""
    if (got := lifelong_progress(path)) is None:
        return "checkpointed (being written, or unreadable)"
    done, total = got
    return f"checkpointed: {done} of {'?' if total is None else total} arrivals"
