"""A profile's cache, carried in the repository: ``flair cache pack`` and ``flair cache unpack``.

A paper-budget run takes longer than one sitting, and a new machine starts with an empty cache, so a
checkpoint that only lives in ``.cache/flair`` is lost at a stop. ``pack`` copies what a profile has
made or half made (the inventory's cache entries, finished or checkpointed, the demonstration sets held
in the cache and its lifelong runs' checkpoints), each item up to a size (``units``; the manifest lists
what is left out), into ``carry/<profile>/`` with the sha256 of every file; committed, it travels with
the repository. ``unpack`` puts those files back into the cache where the cache has nothing at their
place, so a run continues where the packed one stopped.

Nothing here is loaded: the files are copied, and are read later by the cache, which checks entries
against their ``meta.json`` and checkpoints against their sidecar as it does for files it wrote. A file
whose sha256 differs from the manifest, a link, or a path outside the cache is refused by name.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

from flair_lib.artifact.profiles import Profile
from flair_lib.base.files import sha256_file, write_json_atomic
from flair_lib.base.paths import cache_dir, repo_root
from flair_lib.base.provenance import git_commit

MANIFEST = "MANIFEST.json"
MAX_BYTES = 200 * 2**20  # a carry is for small artefacts and checkpoints; more than this is a mistake
# An item larger than this is left out. What is that large is recorded data or a fusion buffer of past
# trajectories: dear to keep in git's history and, mostly, cheap to make again. Measured at paper on IP: the
# test set (150 MiB) records in 83 s from the skills, the scalability set (11 MiB) in 4 s, a finished AIRL
# strategy (21 MiB, most of it its buffer) trains in about 6 min. A lifelong run's checkpoint holds a buffer
# per strategy (up to 36 MiB each at paper), so at paper it does not travel; the skills (8 MiB), a search's
# result or a case search's checkpoint (kilobytes, hours of candidates) do.
MAX_UNIT_BYTES = 10 * 2**20
# and no single file over this: the repository keeps tracked files small (a unit of many small files, such as
# the paper skills, still travels)
MAX_FILE_BYTES = 5 * 2**20


class CarryError(RuntimeError):
    """A carried folder that is not what its manifest says."""


def carry_dir(P: Profile) -> Path:
    return repo_root() / "carry" / P.name


def units(P: Profile) -> tuple[list[Path], dict[str, str]]:
    """What of profile ``P``'s cache is carried, as paths relative to the cache, and what is left out and why.

    Candidates: every entry the inventory names, made (its folder) or half built (its ``.work`` checkpoint
    folder), the profile's demonstration sets held in the cache, and every lifelong run's checkpoint with its
    sidecar. Each is carried when it holds at most ``MAX_UNIT_BYTES`` and no file over ``MAX_FILE_BYTES``,
    else left out."""
    root, found = cache_dir(), []
    for kind, places in _candidates(P):
        if kind == "lifelong":  # the checkpoint and its sidecar
            found += [[p for p in places if p.exists()]]
        elif kind.startswith("set-"):
            found += [places] if places[0].exists() else []
        else:  # the entry, else its build's checkpoint folder
            entry, work = places
            found += [[entry]] if (entry / "meta.json").exists() else [[work]] if work.is_dir() else []
    out, left = [], {}
    for group in (g for g in found if g):  # a checkpoint travels with its sidecar or not at all
        rels = [p.relative_to(root) for p in group]
        files = [f for rel in rels for f in _files(root, rel)]
        size = sum((root / f).stat().st_size for f in files)
        if not files:
            continue  # a build that has not checkpointed yet
        largest = max((root / f).stat().st_size for f in files)
        if size > MAX_UNIT_BYTES:
            left[str(rels[0])] = f"{size / 2**20:.0f} MiB, over {MAX_UNIT_BYTES // 2**20} MiB"
        elif largest > MAX_FILE_BYTES:
            left[str(rels[0])] = f"a file of {largest / 2**20:.0f} MiB, over {MAX_FILE_BYTES // 2**20} MiB a file"
        else:
            out += rels
    return out, left


def _candidates(P: Profile) -> list[tuple[str, list[Path]]]:
    """Every place in the cache where an artefact the inventory names for ``P`` lives, made or not, as
    ``(kind, [paths])``: a lifelong run's checkpoint and sidecar, a set held in the cache, an entry and its
    ``.work`` folder."""
    from flair_lib.artifact.catalogue.inventory import artefacts

    root, out = cache_dir(), []
    for r in artefacts(P):
        if r["key"] is None:
            continue
        if r["kind"] == "lifelong":
            pt = root / "lifelong" / f"{r['key']}.pt"
            out.append(("lifelong", [pt, pt.with_name(pt.name + ".sha256")]))
        elif r["kind"].startswith("set-"):
            p = Path(r["where"]) if Path(r["where"]).is_absolute() else repo_root() / r["where"]
            if p.is_relative_to(root):  # else under data/, committed
                out.append((r["kind"], [p]))
        else:
            p = root / r["kind"] / r["key"]
            out.append((r["kind"], [p, p.with_name(r["key"] + ".work")]))
    return out


def unnamed(P: Profile, units: list[str]) -> list[str]:
    """Those of the carried ``units`` that no artefact the code lists for ``P`` lives at (a carry packed before
    their keys changed): restoring them would only fill the cache with entries nothing reads."""
    root = cache_dir()
    named = {str(p.relative_to(root)) for _, places in _candidates(P) for p in places}
    return [u for u in units if u not in named]


def _files(root: Path, rel: Path) -> list[Path]:
    p = root / rel
    if p.is_symlink():
        raise CarryError(f"{p}: a symbolic link; only regular files are carried")
    if p.is_file():
        return [rel]
    return sorted(f.relative_to(root) for f in p.rglob("*") if f.is_file() and not f.is_symlink()
                  and "quarantine" not in f.relative_to(root).parts)


def pack(P: Profile) -> dict:
    """Write ``carry/<profile>/`` afresh from the cache (what ``units`` carries; what it leaves out is listed
    under ``left_out``); returns its manifest."""
    root, dest, profile = cache_dir(), carry_dir(P), P.name
    rels, left_out = units(P)
    files = [f for rel in rels for f in _files(root, rel)]
    size = sum((root / f).stat().st_size for f in files)
    if size > MAX_BYTES:
        raise CarryError(f"{profile}: {size / 2**20:.0f} MiB to carry, above the {MAX_BYTES // 2**20} MiB cap")
    tmp = dest.with_name(f".{profile}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    manifest = {"about": f"the {profile} profile's cache so far (flair cache pack); flair cache unpack restores it",
                "commit": git_commit(), "units": [str(r) for r in rels], "files": {},
                "left_out": left_out}
    for f in files:
        (tmp / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / f, tmp / f)
    for side in [f for f in files if f.name.endswith(".sha256")]:
        _copy_pair(root, tmp, side.with_name(side.name.removesuffix(".sha256")), side)
    for f in files:
        manifest["files"][str(f)] = sha256_file(tmp / f)
    write_json_atomic(tmp / MANIFEST, manifest)
    shutil.rmtree(dest, ignore_errors=True)
    tmp.rename(dest)
    return manifest


def _copy_pair(root: Path, tmp: Path, f: Path, side: Path, tries: int = 5) -> None:
    """A checkpoint and its sidecar that agree. A running job replaces the checkpoint, then the sidecar, so a
    copy taken between the two is taken again."""
    for _ in range(tries):
        if sha256_file(tmp / f) == (tmp / side).read_text().strip():
            return
        time.sleep(1.0)
        shutil.copy2(root / f, tmp / f)
        shutil.copy2(root / side, tmp / side)
    raise CarryError(f"{root / f}: does not match its sidecar {side.name} after {tries} copies")


def read_manifest(P: Profile) -> dict | None:
    """The carried manifest of profile ``P``, or None when nothing is carried; ``CarryError`` naming the field
    when it is malformed."""
    path = carry_dir(P) / MANIFEST
    if not path.exists():
        return None
    try:
        m = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise CarryError(f"{path}: not readable as JSON ({e})") from None
    units_, files = m.get("units") if isinstance(m, dict) else None, m.get("files") if isinstance(m, dict) else None
    if not isinstance(units_, list) or not all(isinstance(u, str) for u in units_):
        raise CarryError(f"{path}: field 'units': expected a list of paths, found {str(units_)[:80]}")
    if not isinstance(files, dict) or not all(isinstance(v, str) and len(v) == 64 for v in files.values()):
        raise CarryError(f"{path}: field 'files': expected an object of path: sha256, found {str(files)[:80]}")
    for rel in [*units_, *files]:
        if Path(rel).is_absolute() or ".." in Path(rel).parts:
            raise CarryError(f"{path}: path {rel!r}: expected a path inside the cache")
    return m


def unpack(P: Profile, skipped: list[str] | None = None) -> list[str]:
    """Copy each carried unit into the cache where the cache has nothing at its place (a unit the cache
    already has, made or further along, is left as it is, and so is one the code no longer names:
    ``unnamed``, appended to ``skipped`` when given). Every file is checked against the manifest before anything
    is copied. Returns the units copied."""
    m = read_manifest(P)
    if m is None:
        return []
    src, root = carry_dir(P), cache_dir()
    for rel, sha in m["files"].items():
        f = src / rel
        if f.is_symlink() or not f.is_file():
            raise CarryError(f"{src / MANIFEST}: file {rel!r}: expected a regular file in {src}, found none")
        if sha256_file(f) != sha:
            raise CarryError(f"{f}: its sha256 does not match {MANIFEST} (field 'files.{rel}')")
    absent = [u for u in m["units"] if not _present(root, Path(u))]
    stale = set(unnamed(P, absent)) if absent else set()  # listing the inventory only when needed
    if skipped is not None:
        skipped += [u for u in absent if u in stale]
    copied = []
    for unit in absent:
        if unit in stale:
            continue
        # built beside its place, then moved there in one rename: a reader never sees an entry half copied
        dest, rels = root / unit, [r for r in m["files"] if r == unit or Path(r).is_relative_to(unit)]
        if not rels:
            continue  # an empty folder (packed before this was skipped): nothing to restore
        tmp = dest.with_name(dest.name + ".carry-tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        for rel in rels:
            out = tmp if rel == unit else tmp / Path(rel).relative_to(unit)
            out.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src / rel, out)
        tmp.rename(dest)
        copied.append(unit)
    return copied


def _present(root: Path, unit: Path) -> bool:
    """The cache already has this unit, or the entry a ``.work`` unit was building."""
    p = root / unit
    if p.name.endswith(".work") and (p.with_name(p.name.removesuffix(".work")) / "meta.json").exists():
        return True
    return p.exists()
