"""The progress of ``etswarm run`` on stderr, phase by phase.

Phases, in order: ``spawning`` (agent processes started) and ``joining`` (agents joined), from
the launcher's ``phase_progress(phase, done, total)``; ``steps``, from the coordinator's
``progress(t, broadcasts)`` (the virtual clock's at each step; the real-time coordinator's from
its watchdog, the sim time by its t0 and speed with the broadcasts unseen, and before its first
word the sim time estimated from the wall clock once every agent has joined, marked ``~``);
``figures``, while they are drawn. The callbacks only note what they are told, so a million
steps cost a million assignments; the display reads the notes when it draws.

On a terminal: one transient rich.progress display, at most 8 refreshes a second, gone before
the summary is printed. Elsewhere (a pipe, a log file): one plain line at most every
:data:`PLAIN_EVERY` seconds, the first after that long, so a short run prints none; never a
carriage return.
"""

from __future__ import annotations

import contextlib
import io
import threading
import time
from collections.abc import Callable, Iterable, Iterator

from rich.console import Console, RenderableType
from rich.progress import BarColumn, Progress, TaskID, TextColumn, TimeElapsedColumn

from etswarm.bus.streams import write_bounded

PLAIN_EVERY = 5.0  # seconds between two plain lines
REFRESH = 8.0  # terminal refreshes a second
NAMES = {"spawning": "starting agents", "joining": "agents joining", "steps": "sim time",
         "figures": "drawing figures"}  # fmt: skip


class RunProgress:
    """Progress of one run: ``phase``, ``step`` (also as ``progress(t, broadcasts)``),
    ``drawing()``; ``start()`` and ``stop()`` around it all (or ``with``).

    ``speed`` is given on the real-time clock; ``lead`` is how long after the last agent
    joined its sim time 0 falls (the coordinator's start lead). ``console`` is where it goes
    (default stderr): a terminal gets the rich display, anything else plain lines.
    """

    def __init__(
        self, t_end: float, *, speed: float | None = None, lead: float = 0.0, console: Console | None = None,
        every: float = PLAIN_EVERY, now: Callable[[], float] = time.monotonic,
    ) -> None:  # fmt: skip
        self.t_end = t_end
        self.speed = speed
        self.lead = lead
        self.console = console if console is not None else Console(stderr=True)
        self.terminal = self.console.is_terminal
        self.every = every
        self.now = now
        self._lock = threading.Lock()
        self._counts: dict[str, tuple[int, int]] = {}  # phase: (done, total)
        self._order: list[str] = []  # the phases seen, in order
        self._t: float | None = None
        self._broadcasts: int | None = None
        self._sim0: float | None = None  # when sim time 0 is estimated to fall (real-time clock)
        self._began = now()
        self._last_line = self._began
        self._display: _Display | None = None
        self._ticker: threading.Thread | None = None
        self._stop = threading.Event()

    # -- what the run says ----------------------------------------------------------------
    def phase(self, phase: str, done: int, total: int) -> None:
        """``phase_progress(phase, done, total)``: ``done`` of ``total`` processes started
        (spawning) or agents joined (joining)."""
        with self._lock:
            self._enter(phase)
            self._counts[phase] = (done, total)
            if phase == "joining" and done >= total and self.speed is not None and self._sim0 is None:
                self._sim0 = self.now() + self.lead

    def step(self, t: float, broadcasts: int) -> None:
        """``progress(t, broadcasts)``: the sim time reached and the broadcasts so far (negative:
        not known, ``etswarm.coordinator.spec.BROADCASTS_UNSEEN``)."""
        with self._lock:
            self._enter("steps")
            self._t, self._broadcasts = t, (broadcasts if broadcasts >= 0 else None)

    __call__ = step

    @contextlib.contextmanager
    def drawing(self) -> Iterator[None]:
        """The figures phase, for the ``with`` block's length."""
        with self._lock:
            self._enter("figures")
        yield

    def _enter(self, phase: str) -> None:
        if phase not in self._order:
            self._order.append(phase)

    # -- what is shown --------------------------------------------------------------------
    def sim_time(self) -> tuple[float | None, bool]:
        """The sim time reached and whether it is an estimate (the real-time clock's, from
        the wall clock), or (None, False) before the steps."""
        if self._t is not None:
            return self._t, False
        if self._sim0 is None or self.speed is None:
            return None, False
        return min(self.t_end, max(0.0, self.speed * (self.now() - self._sim0))), True

    def detail(self, phase: str) -> str:
        """What a phase has done so far, in words."""
        if phase in self._counts:
            done, total = self._counts[phase]
            return f"{done}/{total} " + ("processes started" if phase == "spawning" else "agents joined")
        if phase == "steps":
            t, estimate = self.sim_time()
            if t is None:
                return "starting"
            text = f"t {'~' if estimate else '='} {t:.3g} / {self.t_end:g} s"
            if self._broadcasts is not None:
                text += f", {self._broadcasts} broadcasts"
            return text + (f" (real time, speed {self.speed:g})" if self.speed is not None else "")
        return ""

    def current(self) -> str:
        """The phase under way, with its detail: one plain line's text."""
        with self._lock:
            if not self._order:
                return "setting up (router, recorder, agents)"
            if self._order[-1] == "joining" and self.speed is not None and self._sim0 is not None:
                self._enter("steps")  # every agent joined: the real-time run is under way
            phase = self._order[-1]
            return f"{NAMES.get(phase, phase)}: {self.detail(phase)}".rstrip(": ")

    def tick(self) -> None:
        """Off a terminal: the plain line, if one is due (the ticker calls this)."""
        now = self.now()
        if now - self._last_line < self.every:
            return
        self._last_line = now
        line = f"etswarm: [{now - self._began:.0f} s] {self.current()}\n"
        try:
            self.console.file.flush()
            fd = self.console.file.fileno()
        except (OSError, ValueError, AttributeError, io.UnsupportedOperation):
            fd = None
        try:
            if fd is None:
                self.console.file.write(line)
                self.console.file.flush()
            else:  # a paused `2>&1 | less` never holds the run up: a line it cannot take is dropped
                write_bounded(fd, line.encode("utf-8", "replace"))
        except (OSError, ValueError):  # stderr closed under us (`2>&-`, a reader gone): stop saying
            self.every = float("inf")

    def rows(self) -> list[tuple[str, float | None, float, str]]:
        """Each phase seen: (name, total or None for a pulse, done, detail)."""
        self.current()  # notes the real-time run's start
        out: list[tuple[str, float | None, float, str]] = []
        with self._lock:
            if not self._order:
                return [("setting up", None, 0.0, "router, recorder, agents")]
            for phase in self._order:
                name = NAMES.get(phase, phase)
                if phase in self._counts:
                    done, total = self._counts[phase]
                    out.append((name, float(total), float(done), self.detail(phase)))
                elif phase == "steps":
                    t, _ = self.sim_time()
                    out.append((name, self.t_end, t or 0.0, self.detail(phase)))
                else:
                    out.append((name, None, 0.0, self.detail(phase)))
        return out

    # -- on and off -----------------------------------------------------------------------
    def start(self) -> None:
        if self.terminal:
            self._display = _Display(self)
            self._display.start()
            return
        self._ticker = threading.Thread(target=self._tick_until_stopped, name="progress", daemon=True)
        self._ticker.start()

    def _tick_until_stopped(self) -> None:
        while not self._stop.wait(min(0.5, self.every)):
            self.tick()

    def stop(self) -> None:
        """Ends the display (a terminal's leaves nothing behind); safe to call twice."""
        self._stop.set()
        if self._ticker is not None:
            self._ticker.join(timeout=5.0)  # its writes are bounded; never wait for ever
            self._ticker = None
        if self._display is not None:
            self._display.stop()
            self._display = None

    def __enter__(self) -> RunProgress:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


class _Display(Progress):
    """rich.progress whose tasks are read from a :class:`RunProgress` each time it draws."""

    def __init__(self, source: RunProgress) -> None:
        self.source = source
        self._ids: list[TaskID] = []
        self._ready = False  # rich's own init draws once, before it can add a task
        self._drawing = False
        super().__init__(
            TextColumn("{task.description:<16}"), BarColumn(bar_width=28),
            TextColumn("{task.fields[detail]}"), TimeElapsedColumn(),
            console=source.console, transient=True, refresh_per_second=REFRESH,
            redirect_stdout=False,  # results go to stdout: never move them onto the display's stream
        )  # fmt: skip
        self._ready = True

    def get_renderables(self) -> Iterable[RenderableType]:
        self._drawing = True  # add_task refreshes, and this is the refresh
        try:
            for k, (name, total, done, detail) in enumerate(self.source.rows() if self._ready else []):
                if k == len(self._ids):
                    self._ids.append(self.add_task(name, total=total, detail=detail))
                self.update(self._ids[k], description=name, total=total, completed=done, detail=detail)
        finally:
            self._drawing = False
        yield from super().get_renderables()

    def refresh(self) -> None:
        if not self._drawing:
            super().refresh()
