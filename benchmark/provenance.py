"""Where a results section's figures came from, and whether they still describe the code.

When a benchmark writes its section, :func:`record` takes every module of the project's
packages (:data:`PACKAGES`) present in ``sys.modules`` — the code the run executed — and
the package data of those packages (the scenario presets, the controller's tables), hashes
each file's bytes, and notes the git commit and whether the working tree differed from
it in those files. A file modified after the run started may have run in either version:
it is recorded as :data:`CHANGED_IN_RUN`, so the section reads as stale until it is
measured again. :meth:`Provenance.comment` is the section's machine-readable line;
:func:`stale_sections` reads a results file back and names the sections whose files now
hash differently, or that carry no such line. Both ends use the functions here, and
nothing here imports more than the standard library, so ``python -m benchmark stale``
is instant.

Paths are repository-relative POSIX paths; every function takes the repository root, so
a copy of the tree can be checked as well as the tree itself. Code run in other
processes (pool or Ray workers, the pyrender peer) is covered when the measuring process
imported the same modules, which every benchmark here does.
"""

from __future__ import annotations

import hashlib
import re
import subprocess
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

#: The project's top-level packages; their modules and package data are recorded.
PACKAGES = ("scenes", "render", "sensors", "ipm_eval", "grainsim", "benchmark")
#: Package data read at run time (scenario presets, controller tables): every file with
#: one of these suffixes under a recorded package's directory.
DATA_SUFFIXES = (".yaml", ".json")
#: The repository this package sits in.
REPO_ROOT = Path(__file__).resolve().parents[1]
#: Hex digits of each file's sha256 kept in the line: enough to name a changed file; the
#: section's digest uses the whole hashes.
FILE_HASH_HEX = 12
#: Recorded instead of the hash of a file modified while the run was going (as many
#: characters as a recorded hash; never a hash, as it is not hexadecimal).
CHANGED_IN_RUN = "changedinrun"
#: Marker of the machine-readable line (an HTML comment: invisible in rendered markdown).
COMMENT_PREFIX = "<!-- provenance "
COMMENT_SUFFIX = " -->"
#: A section of a results file: a ``## name`` heading up to the next one (``###`` headings
#: stay inside).
_HEADING = re.compile(r"^## (?P<name>.+?)[ \t]*$", re.MULTILINE)
_COMMENT = re.compile(
    r"^<!-- provenance commit=(?P<commit>\S+) dirty=(?P<dirty>\S+) sha256=(?P<digest>[0-9a-f]{64})"
    r" files=(?P<files>\S*) -->[ \t]*$",
    re.MULTILINE,
)
_SAFE_PATH = re.compile(r"^[A-Za-z0-9_./-]+$")


@dataclass(frozen=True)
class Provenance:
    """What a section was measured on.

    commit: the 40-hex git commit checked out, or ``unknown`` (no git, not a repository).
    dirty: ``yes`` when the working tree differed from that commit in any of ``files``
    (modified, staged or untracked), ``no``, or ``unknown``. digest: sha256 hex of
    :func:`combined_digest` over ``files``. files: repository-relative path ->
    the first :data:`FILE_HASH_HEX` hex digits of the sha256 of its bytes (``missing``
    for a file that was not there, :data:`CHANGED_IN_RUN` for one modified during the
    run).
    """

    commit: str
    dirty: str
    digest: str
    files: Mapping[str, str]

    @property
    def changed_in_run(self) -> list[str]:
        """The files modified while the run was going, sorted."""
        return sorted(rel for rel, h in self.files.items() if h == CHANGED_IN_RUN)

    def comment(self) -> str:
        """The machine-readable line, one HTML comment, parsed back by :meth:`parse`."""
        for path in self.files:
            if not _SAFE_PATH.match(path):
                raise ValueError(
                    f"recorded path must match {_SAFE_PATH.pattern} to fit the provenance "
                    f"line, got {path!r}"
                )
        files = ",".join(f"{path}:{h}" for path, h in sorted(self.files.items()))
        return (
            f"{COMMENT_PREFIX}commit={self.commit} dirty={self.dirty} sha256={self.digest} "
            f"files={files}{COMMENT_SUFFIX}"
        )

    @classmethod
    def parse(cls, text: str) -> Provenance | None:
        """The provenance recorded in ``text`` (a section's body), None when it has none."""
        found = _COMMENT.search(text)
        if found is None:
            return None
        entries = found["files"].split(",") if found["files"] else []
        files = dict(entry.rsplit(":", 1) for entry in entries)
        return cls(found["commit"], found["dirty"], found["digest"], files)

    def summary(self) -> str:
        """One human-readable sentence: commit, tree state, digest, file count."""
        commit = self.commit[:12] if self.commit != "unknown" else "unknown"
        tree = {
            "no": "working tree clean in them",
            "yes": "working tree DIRTY in them: the commit alone does not reproduce them",
        }.get(self.dirty, "working tree state unknown")
        during = self.changed_in_run
        changed = (
            f" {len(during)} of them changed while it ran ({', '.join(during)}): the figures "
            "may mix two versions, and the section reads as stale until measured again."
            if during
            else ""
        )
        return (
            f"Sources: {len(self.files)} files at commit {commit} ({tree}), sha256 "
            f"{self.digest[:16]}; `python -m benchmark stale` tells whether they changed "
            f"since.{changed}"
        )


@dataclass(frozen=True)
class Finding:
    """A section whose figures may no longer describe the code: ``changed`` (since the
    run), ``during_run`` (while it ran) and ``gone`` list repository-relative paths;
    ``recorded`` is False for a section without provenance (then the lists are empty)."""

    section: str
    recorded: bool
    changed: tuple[str, ...] = ()
    gone: tuple[str, ...] = ()
    files: int = 0
    during_run: tuple[str, ...] = ()

    def line(self) -> str:
        """One line naming the section and why it is stale."""
        if not self.recorded:
            return f"{self.section}: no provenance recorded (measured before sections kept it)"
        parts = []
        if self.changed:
            parts.append(
                f"{len(self.changed)} of {self.files} files changed: {', '.join(self.changed)}"
            )
        if self.during_run:
            parts.append(
                f"{len(self.during_run)} changed while it ran: {', '.join(self.during_run)}"
            )
        if self.gone:
            parts.append(f"{len(self.gone)} gone: {', '.join(self.gone)}")
        if not parts:  # every short hash agrees, the whole digest does not
            parts.append("sources digest differs")
        return f"{self.section}: stale, " + "; ".join(parts)


def project_files(root: Path, modules: Mapping[str, ModuleType]) -> list[str]:
    """Sorted repository-relative paths of the source files of the project's modules in
    ``modules`` (name -> module, e.g. ``sys.modules``) that lie under ``root``, and of the
    package data (:data:`DATA_SUFFIXES`) of the packages they belong to."""
    root = root.resolve()
    files: set[str] = set()
    packages: set[str] = set()
    for name, module in list(modules.items()):
        spec = getattr(module, "__spec__", None)
        top = (spec.name if spec is not None and spec.name else name).partition(".")[0]
        source = getattr(module, "__file__", None)
        if top not in PACKAGES or not source:
            continue
        path = Path(source).resolve()
        if path.suffix != ".py" or not path.is_relative_to(root):
            continue
        files.add(path.relative_to(root).as_posix())
        packages.add(top)
    for top in packages:
        for path in (root / top).rglob("*"):
            if path.suffix in DATA_SUFFIXES and path.is_file() and "__pycache__" not in path.parts:
                files.add(path.relative_to(root).as_posix())
    return sorted(files)


def file_hashes(root: Path, files: Iterable[str]) -> dict[str, str | None]:
    """Path -> sha256 hex of the file's bytes under ``root``; None for a missing file."""
    out: dict[str, str | None] = {}
    for rel in files:
        path = root / rel
        out[rel] = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None
    return out


def combined_digest(hashes: Mapping[str, str | None]) -> str:
    """sha256 hex over the files in sorted path order: each path, then its bytes' sha256
    (a missing file hashes as the word ``missing``)."""
    h = hashlib.sha256()
    for rel in sorted(hashes):
        h.update(rel.encode("utf-8") + b"\0")
        h.update((hashes[rel] or "missing").encode("ascii") + b"\n")
    return h.hexdigest()


def git_state(root: Path, files: Iterable[str]) -> tuple[str, str]:
    """(commit, dirty) of the git work tree at ``root`` for ``files``; ``unknown`` for
    each when git or the repository is not available."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=False
        )
        if head.returncode != 0:
            return "unknown", "unknown"
        status = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=all", "--", *files],
            cwd=root,
            capture_output=True,
            text=True,
            check=False,
        )
    except OSError:  # no git executable
        return "unknown", "unknown"
    commit = head.stdout.strip()
    if status.returncode != 0:
        return commit, "unknown"
    return commit, "yes" if status.stdout.strip() else "no"


def record(
    root: Path, modules: Mapping[str, ModuleType], started_s: float | None = None
) -> Provenance:
    """The provenance of a run that has imported ``modules`` (``sys.modules`` at its
    end), for the repository at ``root``. ``started_s``: when the run started (Unix
    time, s); a file modified later is recorded as :data:`CHANGED_IN_RUN`."""
    files = project_files(root, modules)
    hashes = file_hashes(root, files)
    if started_s is not None:
        for rel, h in hashes.items():
            if h is not None and (root / rel).stat().st_mtime > started_s:
                hashes[rel] = CHANGED_IN_RUN
    commit, dirty = git_state(root, files)
    short = {rel: (h or "missing")[:FILE_HASH_HEX] for rel, h in hashes.items()}
    return Provenance(commit, dirty, combined_digest(hashes), short)


def changes(section: str, recorded: Provenance, root: Path) -> Finding | None:
    """How the files ``recorded`` names differ now under ``root``, as a finding about
    ``section``; None when they hash as they did."""
    hashes = file_hashes(root, recorded.files)
    if combined_digest(hashes) == recorded.digest:
        return None
    during = set(recorded.changed_in_run)
    gone = tuple(rel for rel, h in hashes.items() if h is None)
    changed = tuple(
        rel
        for rel, h in hashes.items()
        if h is not None and rel not in during and h[:FILE_HASH_HEX] != recorded.files[rel]
    )
    during_run = tuple(sorted(during - set(gone)))
    return Finding(section, True, changed, gone, len(recorded.files), during_run)


def sections(text: str) -> list[tuple[str, str]]:
    """(name, body) of every ``## name`` section of a markdown ``text``, in order; the
    body runs to the next ``## `` heading."""
    found = list(_HEADING.finditer(text))
    ends = [m.start() for m in found[1:]] + [len(text)]
    return [(m["name"], text[m.end() : end]) for m, end in zip(found, ends, strict=True)]


def replace_section(text: str, name: str, section: str) -> str:
    """``text`` with its ``## name`` section replaced by ``section`` (heading included),
    or with ``section`` appended when there is none; every other section unchanged."""
    heading = re.compile(rf"^## {re.escape(name)}[ \t]*$", re.MULTILINE)
    found = heading.search(text)
    if found is None:
        return text.rstrip("\n") + "\n\n" + section
    following = re.compile(r"^## ", re.MULTILINE).search(text, found.end())
    end = len(text) if following is None else following.start()
    rest = text[end:]
    return text[: found.start()] + section + ("\n" + rest if rest else "")


def stale_sections(text: str, root: Path) -> tuple[int, list[Finding]]:
    """(number of sections, the findings) of a results file's ``text``: every section
    without provenance, and every section whose recorded files now hash differently
    under ``root``."""
    found = sections(text)
    findings = []
    for name, body in found:
        recorded = Provenance.parse(body)
        if recorded is None:
            findings.append(Finding(name, False))
        elif (finding := changes(name, recorded, root)) is not None:
            findings.append(finding)
    return len(found), findings
