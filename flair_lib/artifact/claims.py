"""The claims ledger: every quantitative claim of the supplementary beside our number and a verdict.

The claims live in ``claims.toml`` (this folder). Our values are read from the results files the
notebooks write; nothing here computes or stores a result. A claim's verdict:

- ``reproduced``: our value is within tolerance of the paper's (and its direction holds, if it has one);
- ``same direction``: the value is off, but the qualitative claim (``direction``) holds;
- ``not reproduced``: neither;
- ``never reached``: the method never reached the claim's target within its budget, so a results file
  holds only a lower bound on our value (the claim's ``lower_bound`` key), and the bound does not decide
  the verdict (a bound already beyond the tolerance does: ``same direction`` or ``not reproduced``);
- ``not yet run``: no results file (at any profile) holds the value.

The value comes from the most faithful profile that has it: ``paper``, then ``quick``, then ``smoke``.
Smoke numbers only show that the wiring works, and the ledger says so.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import math
import operator
import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from flair_lib.artifact.results import doc_numerics, get_path, load_results
from flair_lib.base import safe_read

CLAIMS_FILE = Path(__file__).with_name("claims.toml")
PROFILE_PREFERENCE = ("paper", "quick", "smoke")
VERDICTS = ("reproduced", "same direction", "not reproduced", "never reached", "underpowered", "not yet run")
# why a verdict is not "reproduced" (claims.toml's [[competence]] and [[cause]] rules; "unexplained" otherwise)
CAUSES = ("underpowered", "estimator", "evaluation", "training", "optimiser", "authors' code", "demonstrations",
          "unexplained")
_OPS = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge}


@dataclass(frozen=True)
class Claim:
    id: str
    source: str
    text: str
    paper: float
    notebook: str
    key: str
    tol: float | None = None
    abs_tol: float | None = None
    direction: tuple | None = None
    origin: str = "supplementary"
    lower_bound: str | None = None  # key of a lower bound on ``key``'s value, for when the value is missing
    scope: str | None = None  # key of the domains ``key``'s value averages (a list of domain names)
    paper_scope: tuple[str, ...] | None = None  # the domains the paper's value averages; None: its comparison's


@dataclass(frozen=True)
class Assessment:
    claim: Claim
    ours: float | None
    profile: str | None
    verdict: str
    direction_holds: bool | None
    stale: tuple[str, ...] = ()  # why the results file no longer matches what the code makes
    execution: str | None = None  # how the results file was made (results.EXECUTIONS)
    bound: bool = False  # ``ours`` is only a lower bound (``Claim.lower_bound``)
    numerics: str = "pinned"  # the kernels its results file was made with (results.doc_numerics)
    cause: str | None = None  # why the verdict is not "reproduced" (CAUSES); None when it is, or not yet run
    why: str | None = None  # the cause's evidence, one sentence
    evidence: str | None = None  # the notebook page that shows it
    variants: tuple[tuple[str, float, str], ...] = ()  # (variant, its value, its verdict): claims.toml's [[variant]]
    # a variant this profile has no value for, found at another: (variant, value, verdict, profile); shown in
    # ``why``, never a cause (a value at another budget does not explain this one)
    elsewhere: tuple[tuple[str, float, str, str], ...] = ()
    covers: str | None = None  # "Inverted Pendulum only": where ours covers fewer domains than the paper's value


@dataclass(frozen=True)
class Competence:
    """A claim is tested at a profile only if its learners work there, judged on ``notebook``'s results at
    the claim's profile in one of two ways:

    - by returns: every ``returns`` key normalised against ``reference`` ("notebook:prefix" whose
      ``random_return`` and ``return_min`` are the random policy's and the weakest demonstration's) reaches
      ``min_normalised``;
    - by a share: ``share`` is (part, whole), two keys whose ratio must not exceed ``max_share`` (new
      strategies dropped for a mixture, of those trained: an AIRL that imitates its own demonstration worse
      than a mixture of the strategies already there).

    Otherwise the claim's verdict is ``underpowered``."""

    claims: tuple[str, ...]
    notebook: str
    why: str
    returns: tuple[str, ...] = ()
    reference: str = ""
    min_normalised: float | None = None
    share: tuple[str, ...] = ()
    max_share: float | None = None


@dataclass(frozen=True)
class Cause:
    """Why the matching claims are not reproduced (at ``profiles``, or at any), with its evidence. ``why`` may
    name measured values as ``{notebook:key}``, filled from that notebook's results at the claim's profile."""

    claims: tuple[str, ...]
    cause: str
    why: str
    evidence: str
    profiles: tuple[str, ...] = ()


@dataclass(frozen=True)
class Variant:
    """An authors' computation the matching claims are also assessed under: the value at ``prefix`` + the
    claim's key (its direction's and lower bound's keys likewise) in the same results file. Where the
    variant reproduces the paper and ours does not, the verdict's cause is ``cause``."""

    claims: tuple[str, ...]
    name: str
    prefix: str
    cause: str
    evidence: str


class Rules(NamedTuple):
    competence: list[Competence]
    causes: list[Cause]
    variants: Sequence[Variant] = ()


class ClaimsError(ValueError):
    """A claims file that does not parse or check; the message names the file, the claim and the field."""


_TEXT_FIELDS = ("id", "source", "text", "notebook", "key", "origin", "lower_bound", "scope")


def load_claims(path: Path = CLAIMS_FILE) -> list[Claim]:
    """Parse and check the claims file; errors (``ClaimsError``) name the claim and the field."""
    path = Path(path)
    doc = _read_toml(path)
    table = doc.get("claim", [])
    if not isinstance(table, list) or not all(isinstance(r, dict) for r in table):
        raise ClaimsError(f"{path}: field 'claim': expected an array of tables ([[claim]])")
    claims, seen = [], set()
    for i, raw in enumerate(table):
        where = f"{path}: claim #{i + 1} ({str(raw.get('id', '?'))[:40]})"
        for req in ("id", "source", "text", "paper", "notebook", "key"):
            if req not in raw:
                raise ClaimsError(f"{where}: field '{req}' is missing")
        for f in _TEXT_FIELDS:
            if f in raw and not isinstance(raw[f], str):
                raise ClaimsError(f"{where}: field '{f}': expected a string, found {type(raw[f]).__name__}")
        if raw["id"] in seen:
            raise ClaimsError(f"{where}: field 'id' is a duplicate")
        seen.add(raw["id"])
        for f in ("paper", "tol", "abs_tol"):
            if f in raw and (not isinstance(raw[f], (int, float)) or isinstance(raw[f], bool)
                             or not math.isfinite(raw[f])):
                raise ClaimsError(f"{where}: field '{f}': expected a finite number, found {raw[f]!r}"[:300])
        if "tol" not in raw and "abs_tol" not in raw:
            raise ClaimsError(f"{where}: expected 'tol' or 'abs_tol'")
        d = raw.get("direction")
        if d is not None and not (_is_condition(d) or (isinstance(d, list) and d and all(map(_is_condition, d)))):
            raise ClaimsError(f"{where}: field 'direction': expected [a, op, b] with op in {sorted(_OPS)}, or a "
                              "list of them (all must hold)")
        ps = raw.get("paper_scope")
        if ps is not None and not (isinstance(ps, list) and ps and all(isinstance(x, str) for x in ps)):
            raise ClaimsError(f"{where}: field 'paper_scope': expected a list of domain names")
        if ps is not None and "scope" not in raw:
            raise ClaimsError(f"{where}: field 'paper_scope' needs 'scope' (the key of the domains ours averages)")
        unknown = set(raw) - set(Claim.__dataclass_fields__)
        if unknown:
            raise ClaimsError(f"{where}: unknown fields {sorted(unknown)}")
        claims.append(Claim(**{**raw, "direction": (tuple(d) if _is_condition(d) else tuple(map(tuple, d))) if d
                               else None, "paper_scope": tuple(ps) if ps else None}))
    return claims


def _read_toml(path: Path) -> dict:
    data = safe_read.read_capped(path, ClaimsError)
    try:
        return tomllib.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError, RecursionError) as e:
        raise ClaimsError(f"{path}: not valid TOML ({type(e).__name__}: {e})") from None


def load_rules(path: Path = CLAIMS_FILE) -> Rules:
    """The claims file's ``[[competence]]``, ``[[cause]]`` and ``[[variant]]`` rules; errors name the rule and
    the field."""
    path = Path(path)
    doc = _read_toml(path)
    out: dict[str, list] = {"competence": [], "cause": [], "variant": []}
    fields = {"competence": ({"claims": list, "notebook": str, "why": str},
                             {"returns": list, "reference": str, "min_normalised": (int, float), "share": list,
                              "max_share": (int, float)}),
              "cause": ({"claims": list, "cause": str, "why": str, "evidence": str}, {"profiles": list}),
              "variant": ({"claims": list, "name": str, "prefix": str, "cause": str, "evidence": str}, {})}
    kinds = {"competence": Competence, "cause": Cause, "variant": Variant}
    for kind, (need, optional) in fields.items():
        table = doc.get(kind, [])
        if not isinstance(table, list) or not all(isinstance(r, dict) for r in table):
            raise ClaimsError(f"{path}: field '{kind}': expected an array of tables ([[{kind}]])")
        for i, raw in enumerate(table):
            where = f"{path}: {kind} #{i + 1}"
            for f, typ in {**need, **optional}.items():
                if f not in raw:
                    if f in need:
                        raise ClaimsError(f"{where}: field '{f}' is missing")
                    continue
                if not isinstance(raw[f], typ) or isinstance(raw[f], bool):
                    raise ClaimsError(f"{where}: field '{f}': expected {getattr(typ, '__name__', 'a number')}, "
                                      f"found {type(raw[f]).__name__}")
                if typ is list and not all(isinstance(x, str) for x in raw[f]):
                    raise ClaimsError(f"{where}: field '{f}': expected a list of strings")
            if unknown := set(raw) - set(need) - set(optional):
                raise ClaimsError(f"{where}: unknown fields {sorted(unknown)}")
            if kind in ("cause", "variant") and raw["cause"] not in CAUSES:
                raise ClaimsError(f"{where}: field 'cause': expected one of {', '.join(CAUSES)}, found "
                                  f"{raw['cause']!r}")
            if kind == "competence":
                _check_competence(raw, where)
            vals = {k: tuple(v) if isinstance(v, list) else v for k, v in raw.items()}
            out[kind].append(kinds[kind](**vals))
    return Rules(out["competence"], out["cause"], out["variant"])


def _check_competence(raw: dict, where: str) -> None:
    """A competence rule judges by returns or by a share, with every field of its way and none of the other's."""
    by_returns, by_share = ("returns", "reference", "min_normalised"), ("share", "max_share")
    has = [f for f in (*by_returns, *by_share) if f in raw]
    if sorted(has) not in (sorted(by_returns), sorted(by_share)):
        raise ClaimsError(f"{where}: expected the fields {', '.join(by_returns)} or the fields "
                          f"{', '.join(by_share)}, found {', '.join(has) or 'neither'}")
    if "reference" in raw and ":" not in raw["reference"]:
        raise ClaimsError(f"{where}: field 'reference': expected 'notebook:prefix', found {raw['reference']!r}")
    if "share" in raw and len(raw["share"]) != 2:
        raise ClaimsError(f"{where}: field 'share': expected two keys (part, whole), found {len(raw['share'])}")


def _matches(claim_id: str, patterns: tuple[str, ...]) -> bool:
    return any(fnmatch.fnmatchcase(claim_id, p) for p in patterns)


def _value(values: dict, ref: Any) -> float | None:
    if isinstance(ref, (int, float)):
        return float(ref)
    try:
        v = get_path(values, ref)
    except KeyError:
        return None
    return float(v) if isinstance(v, (int, float)) and v is not None and math.isfinite(v) else None


def _is_condition(d) -> bool:
    return (isinstance(d, (list, tuple)) and len(d) == 3 and d[1] in _OPS
            and all(isinstance(x, (str, int, float)) and not isinstance(x, bool) for x in d))


def conditions(claim: Claim) -> list[tuple]:
    """The claim's direction as a list of [a, op, b] conditions, all of which must hold."""
    d = claim.direction
    return [] if not d else [tuple(d)] if _is_condition(d) else [tuple(c) for c in d]


def _holds(claim: Claim, values: dict, ours: float, bound: bool) -> bool | None:
    """Whether every condition of the direction holds: False when one fails, None when one is unknown."""
    if not claim.direction:
        return None
    verdicts = []
    for a, op, b in conditions(claim):
        va, vb = _value(values, a), _value(values, b)
        if bound and a == claim.key:
            # a lower bound on the claim's own value proves "value > b" once it exceeds b, and nothing else
            verdicts.append(True if op in (">", ">=") and vb is not None and _OPS[op](ours, vb) else None)
        else:
            verdicts.append(None if va is None or vb is None else bool(_OPS[op](va, vb)))
    return False if False in verdicts else None if None in verdicts else True


def assess(claim: Claim, values: dict, profile: str) -> Assessment:
    """The verdict on ``claim`` given one results file's ``values``."""
    ours, bound = _value(values, claim.key), False
    if ours is None and claim.lower_bound:
        ours, bound = _value(values, claim.lower_bound), True
    if ours is None:
        return Assessment(claim, None, None, "not yet run", None)
    holds = _holds(claim, values, ours, bound)
    tol = claim.abs_tol if claim.abs_tol is not None else claim.tol * abs(claim.paper)
    close = abs(ours - claim.paper) <= tol
    if bound and ours <= claim.paper + tol:
        verdict = "never reached"  # the true value lies somewhere above the bound: inside the tolerance or not
    elif close and holds is not False:
        verdict = "reproduced"
    elif holds:
        verdict = "same direction"
    else:
        verdict = "not reproduced"
    return Assessment(claim, ours, profile, verdict, holds, bound=bound, covers=_covers(claim, values))


def _covers(claim: Claim, values: dict) -> str | None:
    """"Inverted Pendulum only" when the results say (at ``claim.scope``) that ours averages fewer domains
    than the paper's value (``claim.paper_scope``, else the paper's comparison: ``Comparison``'s default
    domains, all three; the paper profile itself compares fewer); None when it covers them all or does not say."""
    from flair_lib.artifact.pipeline.names import title
    from flair_lib.artifact.profiles import Comparison

    try:
        got = get_path(values, claim.scope) if claim.scope else None
    except KeyError:
        return None  # a file made before the study logged its domains
    every = claim.paper_scope or Comparison().domains
    if not isinstance(got, list) or set(every) <= set(got):
        return None
    names = [title(d) for d in every if d in got]
    return (" and ".join(names) if names else "no domain") + " only"


def ledger(claims: list[Claim] | None = None, results_root: Path | None = None,
           rules: Rules | tuple | None = None) -> list[Assessment]:
    """Assess every claim against the most faithful profile whose results file holds its value, and give
    each verdict short of "reproduced" its cause (``rules``: the claims file's by default)."""
    claims = claims if claims is not None else load_claims()
    competence, causes, variants = Rules(*rules) if rules is not None else load_rules()
    cache: dict[tuple[str, str], dict | None] = {}
    stale: dict[tuple[str, str], tuple[str, ...]] = {}

    def doc_of(notebook: str, prof: str) -> dict | None:
        ck = (notebook, prof)
        if ck not in cache:
            root = results_root / prof if results_root else None
            cache[ck] = load_results(notebook, prof, root=root)
            if cache[ck] is not None:
                from flair_lib.artifact.catalogue.inventory import stale_reasons

                stale[ck] = tuple(stale_reasons(cache[ck]))
        return cache[ck]

    out = []
    for claim in claims:
        best = Assessment(claim, None, None, "not yet run", None)
        for prof in PROFILE_PREFERENCE:
            doc = doc_of(claim.notebook, prof)
            if doc is None:
                continue
            a = assess(claim, doc.get("values", {}), prof)
            if a.verdict != "not yet run":
                best = dataclasses.replace(a, stale=stale[(claim.notebook, prof)], execution=doc.get("execution"),
                                           numerics=doc_numerics(doc))
                break
        if best.profile is not None:
            best = _with_variants(best, variants, doc_of(claim.notebook, best.profile).get("values", {}))
            best = _variants_elsewhere(best, variants, doc_of)
        out.append(_attribute(best, competence, causes, doc_of, variants))
    return out


def _prefixed(claim: Claim, prefix: str) -> Claim:
    """``claim`` with its key, its direction's keys and its lower bound read under ``prefix``."""
    def key(x):
        return prefix + x if isinstance(x, str) else x

    direction = None if not claim.direction else tuple((key(a), op, key(b)) for a, op, b in conditions(claim))
    return dataclasses.replace(claim, key=key(claim.key), direction=direction,
                               lower_bound=claim.lower_bound and key(claim.lower_bound))


def assess_under(claim: Claim, values: dict, profile: str, prefix: str) -> Assessment:
    """The verdict on ``claim`` with its values read under ``prefix`` (a ``[[variant]]``'s)."""
    return assess(_prefixed(claim, prefix), values, profile)


def _with_variants(a: Assessment, variants: list[Variant], values: dict) -> Assessment:
    """``a`` with the value and verdict of every matching variant found in its own results file."""
    found = []
    for rule in variants:
        if _matches(a.claim.id, rule.claims):
            v = assess_under(a.claim, values, a.profile, rule.prefix)
            if v.ours is not None:
                found.append((rule.name, v.ours, v.verdict))
    return dataclasses.replace(a, variants=tuple(found))


def _variants_elsewhere(a: Assessment, variants: list[Variant], doc_of) -> Assessment:
    """``a`` with the matching variants its own profile has no value for, from the next profile that has one."""
    have, found = {v[0] for v in a.variants}, []
    for rule in variants:
        if rule.name in have or not _matches(a.claim.id, rule.claims):
            continue
        for prof in PROFILE_PREFERENCE:
            doc = doc_of(a.claim.notebook, prof) if prof != a.profile else None
            v = assess_under(a.claim, doc.get("values", {}), prof, rule.prefix) if doc else None
            if v is not None and v.ours is not None:
                found.append((rule.name, v.ours, v.verdict, prof))
                break
    return dataclasses.replace(a, elsewhere=tuple(found))


def _attribute(a: Assessment, competence: list[Competence], causes: list[Cause], doc_of,
               variants: list[Variant] = ()) -> Assessment:
    """``a`` with its cause: ``underpowered`` (verdict too) where a competence rule fails at its profile,
    else, unless reproduced, the first matching cause rule's, else ``unexplained``."""
    if a.verdict == "not yet run":
        return a
    for rule in competence:
        if _matches(a.claim.id, rule.claims) and (failed := _incompetent(rule, a.profile, doc_of)) is not None:
            return dataclasses.replace(a, verdict="underpowered", cause="underpowered", evidence=rule.notebook,
                                       why=f"{rule.why}: {failed}")
    if a.verdict == "reproduced":
        return a
    beside = "; ".join([f"{name} gives {_fmt(v)} ({verdict})" for name, v, verdict in a.variants]
                       + [f"at {prof}, {name} gives {_fmt(v)} ({verdict})" for name, v, verdict, prof in a.elsewhere])
    for rule in variants:
        hit = next((v for v in a.variants if v[0] == rule.name and v[2] == "reproduced"), None)
        if hit and _matches(a.claim.id, rule.claims):
            return dataclasses.replace(a, cause=rule.cause, evidence=rule.evidence,
                                       why=f"{rule.name} gives {_fmt(hit[1])}, within the tolerance" +
                                           (f" ({beside})" if len(a.variants) + len(a.elsewhere) > 1 else ""))
    for rule in causes:
        if _matches(a.claim.id, rule.claims) and (not rule.profiles or a.profile in rule.profiles):
            return dataclasses.replace(a, cause=rule.cause, evidence=rule.evidence,
                                       why=_fill(rule.why, a.profile, doc_of) + (f"; {beside}" if beside else ""))
    return dataclasses.replace(a, cause="unexplained", evidence=a.claim.notebook, why=beside or None)


MEASURED = re.compile(r"\{([a-z0-9_]+):([^{}]+)\}")  # {notebook:key} in a cause's why


def _fill(why: str, profile: str, doc_of) -> str:
    """``why`` with each ``{notebook:key}`` replaced by that value at ``profile`` ("not measured" where absent)."""
    def value(m: re.Match) -> str:
        doc = doc_of(m.group(1), profile)
        v = None if doc is None else _value(doc.get("values", {}), m.group(2))
        return "not measured" if v is None else _fmt(v)

    return MEASURED.sub(value, why)


def _incompetent(rule: Competence, profile: str, doc_of) -> str | None:
    """What fails ``rule`` at ``profile`` (None: it holds, or cannot be judged there for want of results)."""
    docs = doc_of(rule.notebook, profile)
    if docs is None:
        return None
    values = docs.get("values", {})
    if rule.share:
        part, whole = (_value(values, k) for k in rule.share)  # counts: shown as whole numbers
        part, whole = (round(x) if x is not None and float(x).is_integer() else x for x in (part, whole))
        if part is None or not whole or part / whole <= rule.max_share:
            return None
        return f"{_fmt(part)} of {_fmt(whole)}, more than a share of {rule.max_share:g}"
    ref_nb, prefix = rule.reference.split(":", 1)
    if (ref := doc_of(ref_nb, profile)) is None:
        return None
    rnd = _value(ref.get("values", {}), f"{prefix}.random_return")
    demo = _value(ref.get("values", {}), f"{prefix}.return_min")
    if rnd is None or demo is None or demo == rnd:
        return None
    norm = {k: (v - rnd) / (demo - rnd) for k in rule.returns if (v := _value(values, k)) is not None}
    if not norm or min(norm.values()) >= rule.min_normalised:
        return None
    k = min(norm, key=norm.get)
    return (f"normalised return of {k} {norm[k]:.2f} < {rule.min_normalised:g} (0: random policy, 1: the weakest "
            "demonstration)")


def _fmt(x: float | None) -> str:
    """A ledger number: three significant figures in one format (``display.sig``)."""
    from flair_lib.artifact.display import sig

    return sig(x)
