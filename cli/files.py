"""What the CLI writes, and where: checked output folders, and files that appear whole.

- An output folder is checked before anything is computed or started (:func:`check_out_dir`):
  not a symbolic link, not a file, writable (a read-only file system is named), and, for
  ``run`` and ``simulate``, not already holding a run's files unless ``--force`` (which
  removes them, and only them, just before the new run writes: :func:`clear_run`). A folder
  never holds a mix of two runs.
- Outputs written together (a summary, its event log and its figures) are written into a
  hidden staging folder inside the output folder and moved into place together once all are
  written (:class:`Staging`); on any failure (a full disk) none of them is left, and a folder
  the command made is removed again.
- A single file (``generate --out``) is written to a fresh temporary name beside it, then
  renamed over it: a symbolic link at the name is replaced, never followed.
- No output replaces a device, a FIFO or a socket (:mod:`etswarm.bus.files`): one at any name
  about to be written is refused before anything is, even with ``--force``.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, TypedDict

if TYPE_CHECKING:
    from etswarm.coordinator.summary import Summary


from etswarm.bus.files import not_a_file
from etswarm.cli.options import UsageError

# The files and folders a run leaves in its output folder (docs/design.md, Run summary).
RUN_FILES = ("summary.json", "events.jsonl", "recording.mcap", "trajectories.png", "inputs.png",
             "triggers.png", "timing.png")  # fmt: skip
RUN_FOLDERS = ("logs", "credentials")
FIGURES = tuple(n for n in RUN_FILES if n.endswith(".png"))


class EventLine(TypedDict):
    """A line of events.jsonl: one broadcast (docs/design.md, Run summary)."""

    t: float
    agent: str
    seq: int
    x_hat: list[float]


def why_os(exc: OSError) -> str:
    return exc.strerror or exc.__class__.__name__


def _nearest_existing(path: Path) -> Path:
    for p in (path, *path.parents):
        if os.path.lexists(p):
            return p
    return Path(".")


def _writable(folder: Path) -> str | None:
    """Why nothing can be written in ``folder`` (an existing folder), or None."""
    try:
        if os.statvfs(folder).f_flag & os.ST_RDONLY:
            return "Read-only file system"
    except OSError as exc:
        return why_os(exc)
    if not os.access(folder, os.W_OK | os.X_OK):
        return "Permission denied"
    return None


def held_run(out: Path, keep: Path | None = None) -> list[str]:
    """The names of a run's files and folders in ``out`` (``keep``: a folder that is not one)."""
    found = [n for n in (*RUN_FILES, *RUN_FOLDERS) if os.path.lexists(out / n)]
    if keep is not None and "credentials" in found and _same(out / "credentials", keep):
        found.remove("credentials")
    return found


def _same(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def check_out_dir(
    out: Path | None, *, option: str = "--out", runs: bool = False, force: bool = False,
    keep: Path | None = None,
) -> None:  # fmt: skip
    """Refuse an output folder before anything is computed or written (module docstring).

    ``runs``: the command writes a run (``run``, ``simulate``), so a folder already holding
    one is refused unless ``force``. ``keep``: the ``--credentials`` folder, never a leftover.
    """
    if out is None:
        return
    where = f"{option} {out}"
    if out.is_symlink():
        raise UsageError(f"{where}: is a symbolic link (give the folder itself, not a link to it)")
    if os.path.lexists(out) and not out.is_dir():
        raise UsageError(f"{where}: exists and is not a directory")
    why = _writable(_nearest_existing(out))
    if why is not None:
        raise UsageError(f"{where}: cannot write ({why})")
    if not (runs and out.is_dir()):
        return
    for name in RUN_FILES:
        refuse_special(out / name, where)
    held = held_run(out, keep)
    folders = [n for n in held if n in RUN_FILES and (out / n).is_dir() and not (out / n).is_symlink()]
    if folders:
        raise UsageError(f"{where}: {folders[0]} is a folder, where a run writes a file")
    if held and not force:
        raise UsageError(
            f"{where}: already holds a run ({', '.join(held)}); give a new folder, or --force to "
            "replace that run"
        )


def refuse_special(path: Path, where: str) -> None:
    """UsageError if a device, a FIFO, a socket (or a folder) stands where a file is to go."""
    kind = not_a_file(path)
    if kind is not None:
        raise UsageError(f"{where}: {path.name} is {kind}, where a file goes; nothing was written")


def check_out_files(out: Path, names: tuple[str, ...], option: str = "--out") -> None:
    """``check_out_dir`` for a folder the command writes ``names`` in (``report``'s figures)."""
    check_out_dir(out, option=option)
    for name in names:
        refuse_special(out / name, f"{option} {out}")


def clear_run(out: Path, keep: Path | None = None) -> None:
    """With ``--force``: remove the previous run's files and folders from ``out`` (only those)."""
    for name in held_run(out, keep):
        path = out / name
        try:
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            else:
                path.unlink()
        except OSError as exc:
            why = why_os(exc)
            raise UsageError(f"--out {out}: cannot remove the previous run's {name} ({why})") from None


def make_dirs(folder: Path) -> list[Path]:
    """``mkdir -p folder``; the folders it made, deepest first (to remove them on failure)."""
    made = [p for p in (folder, *folder.parents) if not os.path.lexists(p)]
    folder.mkdir(parents=True, exist_ok=True)
    return made


def remove_dirs(made: list[Path]) -> None:
    for p in made:
        with contextlib.suppress(OSError):
            p.rmdir()  # only if still empty


class Staging:
    """Files written into a hidden folder inside ``out``, moved into place together on
    :meth:`commit`; on a failure nothing is left (``with Staging(out) as stage: ...``).

    An OSError inside the block, or on commit, is a :class:`UsageError` naming the folder and
    the cause (``No space left on device``).
    """

    def __init__(self, out: Path, option: str = "--out") -> None:
        self.out = out
        self.option = option
        self.dir: Path | None = None
        self._made: list[Path] = []

    def __enter__(self) -> Staging:
        try:
            self._made = make_dirs(self.out)
            self.dir = Path(tempfile.mkdtemp(prefix=".etswarm-staging-", dir=self.out))
        except OSError as exc:
            self._fail()
            raise UsageError(f"{self.option} {self.out}: cannot write ({why_os(exc)})") from None
        return self

    @property
    def folder(self) -> Path:
        """Where the staged files go (draw figures here)."""
        assert self.dir is not None, "used outside its with block"
        return self.dir

    def write_text(self, name: str, text: str) -> None:
        path = self.folder / name
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
        with os.fdopen(fd, "w") as f:
            f.write(text)

    def commit(self) -> None:
        """Move every staged file into ``out`` (each a rename: it replaces, never follows, a
        link), then remove the staging folder."""
        staged = sorted(self.folder.iterdir())
        for path in staged:  # every target first: nothing is moved unless all can be
            refuse_special(self.out / path.name, f"{self.option} {self.out}")
        name = ""
        try:
            for path in staged:
                name = path.name
                os.replace(path, self.out / name)
        except OSError as exc:
            raise UsageError(f"{self.option} {self.out}: cannot write {name} ({why_os(exc)})") from None
        self.folder.rmdir()
        self.dir = None
        self._made = []

    def _fail(self) -> None:
        if self.dir is not None:
            shutil.rmtree(self.dir, ignore_errors=True)
            self.dir = None
        remove_dirs(self._made)

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc is None and self.dir is not None:
            self._fail()  # left without a commit: nothing was meant to stay
            return
        if exc is None:
            return
        self._fail()
        if isinstance(exc, OSError):
            raise UsageError(f"{self.option} {self.out}: cannot write ({why_os(exc)})") from None


def write_atomic(path: Path, text: str) -> None:
    """Write ``path`` whole (a fresh temporary name beside it, then a rename), or leave nothing
    and raise a UsageError."""
    kind = not_a_file(path)
    if kind is not None:
        raise UsageError(f"{path}: is {kind}, not a regular file; nothing was written")
    tmp: str | None = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name[:80]}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except OSError as exc:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        raise UsageError(f"{path}: cannot write ({why_os(exc)})") from None


def stage_run_outputs(stage: Staging, summary: Summary, events: list[EventLine] | None) -> None:
    """summary.json (and events.jsonl), staged."""
    stage.write_text("summary.json", json.dumps(summary, indent=2) + "\n")
    if events is not None:
        stage.write_text("events.jsonl", "".join(json.dumps(e) + "\n" for e in events))
