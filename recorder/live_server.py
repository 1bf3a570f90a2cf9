"""`etswarm live`: the live view of a running swarm, served over the Foxglove WebSocket protocol.

The shell around :class:`etswarm.recorder.live.LiveView`. It joins the run like the recorder (the run
description from the coordinator's ``run`` queryable), listens to every agent's state, fault and
summary keys, and logs each frame to a Foxglove channel of the same topic, at sim time, with a
JSON schema (foxglove-sdk's server; subprotocol ``foxglove.sdk.v1``): the recording's topics and
schemas (:mod:`etswarm.recorder.topics`, :mod:`etswarm.recorder.schemas`), so one layout serves both. A player
connects to ``ws://HOST:PORT`` (Foxglove: "Open connection", Foxglove WebSocket). It serves until the run is
done or its coordinator has gone, then ``linger`` seconds more (so a player can still look),
and stops; every wait is bounded. ``python -m etswarm.recorder.live_server`` is its entry point.

It listens only once every channel of the run exists: a client connected while channels were
still being made could have one advertised that the server then did not know ("attempted to
subscribe to unknown channel", seen once in the suite), and never get its frames. A port given
that is already taken is refused at once, before the wait for the run.
"""

from __future__ import annotations

import argparse
import json
import socket
import sys
import threading
from collections.abc import Callable
from typing import Any

from etswarm.bus.clock import Clock, SystemClock
from etswarm.bus.keys import RunKeys
from etswarm.bus.messages import BadMessage, FaultMsg, SummaryMsg
from etswarm.bus.options import MAX_WAIT_S, add_member_options, error_line, in_range, member_of, wait_seconds
from etswarm.bus.shutdown import shielded
from etswarm.bus.transport import Bus
from etswarm.bus.wire import State, decode_control
from etswarm.recorder.decoding import DECODERS
from etswarm.recorder.live import Frame, LiveView, schema_of
from etswarm.recorder.node import RecorderSetupError, fetch_run

_KINDS = ("state", "fault", "summary")  # of agent/<id>/<kind>, decoded as the recorder does


class CannotServe(Exception):
    """The live view cannot listen where it was told (the port is taken, the host not ours)."""


# foxglove-sdk's WebSocket server has TLS for the transport but no way to authenticate a client:
# whoever reaches its port gets every channel. So a secure run is never served (issue 29).
NOT_SECURE = (
    "the live view does not serve a secure run: foxglove-sdk's WebSocket server authenticates no "
    "client, so it would hand every state of the run to anyone who reaches its port (a member's "
    "credentials never make a reader of the whole run); watch the run's recording instead"
)


def check_free(host: str, port: int) -> None:
    """CannotServe at once if ``host:port`` cannot be bound now (0: any port, nothing to check)."""
    if port == 0:
        return
    try:
        with socket.create_server((host, port)):
            pass
    except OSError as exc:
        raise CannotServe(exc.strerror or str(exc)) from None


class LiveServer:
    """Serves one run's live view (module docstring). ``port`` 0: a free one (see :attr:`port`,
    set once it listens)."""

    def __init__(
        self, bus: Bus, run_id: str, *, host: str = "127.0.0.1", port: int = 8765,
        run_timeout: float = 10.0, max_wait: float = 3600.0, linger: float = 0.0,
        clock: Clock | None = None,
    ) -> None:  # fmt: skip
        import foxglove

        self.bus = bus
        self.keys = RunKeys(run_id)
        self.run_timeout = run_timeout
        self.max_wait = max_wait
        self.linger = linger
        self.clock = clock or SystemClock()
        self._foxglove = foxglove
        self._context = foxglove.Context()
        self._server: Any = None
        self.host = host
        self.port: int = port
        self._channels: dict[str, Any] = {}
        self._lock = threading.Lock()
        self._over = threading.Event()
        self._coordinator_seen = False
        self.frames = 0
        self.view: LiveView | None = None

    def run(self, listening: Callable[[int], None] | None = None) -> int:
        """Serve until the run is over (and ``linger`` after); the frames served. ``listening``
        is told the port once the server listens, with every channel made."""
        from etswarm.topology.load import topology_from_document

        try:
            run = fetch_run(self.bus, self.keys, self.run_timeout)
            if run.get("security", "off") != "off":
                raise CannotServe(NOT_SECURE)
            document, t_end = run["topology"], run["t_end"]
            if not isinstance(document, dict) or not isinstance(t_end, int | float):
                run_id = self.keys.run_id
                raise RecorderSetupError(f"bad run description from the coordinator of run '{run_id}'")
            self.view = LiveView(topology_from_document(document, "the run's topology"), float(t_end))
            for topic in self.view.topics():  # advertised before the first frame: none is lost
                self._channel(topic)
            self._listen()
            if listening is not None:
                listening(self.port)
            root = self.keys.root
            for kind in _KINDS:
                self.bus.subscribe(f"{root}/agent/*/{kind}", self._on_message)
            self.bus.subscribe(self.keys.control, self._on_control)
            self.bus.watch_tokens(self.keys.alive("coordinator", "*"), self._on_coordinator)
            self.bus.declare_token(self.keys.alive("live", self.keys.run_id))  # listening: `run --live` waits
            self.clock.wait(self._over, self.max_wait)
            done = threading.Event()
            self.clock.wait(done, self.linger)  # nothing sets it: a bounded pause for the player
            return self.frames
        finally:
            if self._server is not None:
                self._server.stop()

    def _listen(self) -> None:
        try:
            self._server = self._foxglove.start_server(
                name=f"etswarm {self.keys.run_id}", host=self.host, port=self.port, context=self._context
            )
        except RuntimeError as exc:  # foxglove: the port is taken (since check_free), the host not ours
            raise CannotServe(str(exc)) from None
        self.port = self._server.port

    def _on_message(self, key: str, payload: bytes) -> None:
        where = self.keys.parse(key)
        view = self.view
        if where is None or where.agent is None or view is None or where.kind not in _KINDS:
            return
        with self._lock:
            try:
                msg = DECODERS[where.kind](payload)
            except BadMessage:
                view.rejected += 1
                return
            if isinstance(msg, State):
                frames = view.on_state(where.agent, msg)
            elif isinstance(msg, FaultMsg):
                frames = view.on_fault(where.agent, msg)
            elif isinstance(msg, SummaryMsg):
                frames = view.on_summary(where.agent, msg)
            else:  # not one of _KINDS: never subscribed to
                return
            for frame in frames:
                self._log(frame)

    def _channel(self, topic: str) -> Any:
        channel = self._channels.get(topic)
        if channel is None:
            channel = self._foxglove.Channel(
                topic, schema=schema_of(topic), message_encoding="json", context=self._context
            )
            self._channels[topic] = channel
        return channel

    def _log(self, frame: Frame) -> None:
        self._channel(frame.topic).log(json.dumps(frame.message), log_time=frame.log_ns)
        self.frames += 1

    def _on_control(self, key: str, payload: bytes) -> None:
        try:
            ctl = decode_control(payload)
        except BadMessage:
            return
        if ctl.kind == "done":
            self._over.set()

    def _on_coordinator(self, key: str, alive: bool) -> None:
        if alive:
            self._coordinator_seen = True
        elif self._coordinator_seen:
            self._over.set()


def add_live_options(p: argparse.ArgumentParser) -> None:
    """The options of ``etswarm live`` (and of this module's entry point)."""
    p.add_argument("--host", default="127.0.0.1", metavar="HOST", help="address to serve on (127.0.0.1)")
    port = in_range(int, lambda v: 0 <= v <= 65535, "a port from 0 to 65535")
    linger = in_range(float, lambda v: 0 <= v <= MAX_WAIT_S, f"a number of seconds from 0 to {MAX_WAIT_S:g}")
    p.add_argument("--port", type=port, default=8765, metavar="PORT", help="WebSocket port (8765; 0: any)")
    p.add_argument("--linger", type=linger, default=0.0, metavar="S", help="serve S s more after the run (0)")
    p.add_argument(
        "--max-wait", type=wait_seconds, default=3600.0, metavar="S",
        help="longest time to serve a run (default 3600 s)",
    )  # fmt: skip
    add_member_options(p)


def live_main(args: argparse.Namespace) -> int:
    from etswarm.security.member import join_as

    m = member_of(args)
    if not 0 <= args.port <= 65535:
        print(error_line(f"--port {args.port}: must be from 0 to 65535"), file=sys.stderr)
        return 2
    if m.credentials is not None:
        print(error_line(f"--credentials {m.credentials}:", NOT_SECURE), file=sys.stderr)
        return 2
    bus = join_as("live view", m.connect, m.timeout, {"run id": m.run_id}, m.credentials)
    if bus is None:
        return 2
    server = LiveServer(
        bus, m.run_id, host=args.host, port=args.port, run_timeout=m.timeout, max_wait=args.max_wait,
        linger=args.linger,
    )  # fmt: skip

    def listening(port: int) -> None:
        print(f"live view of run {m.run_id} on ws://{args.host}:{port}", file=sys.stderr, flush=True)

    try:
        check_free(args.host, args.port)
        frames = server.run(listening)
    except CannotServe as exc:
        where = "" if str(exc) == NOT_SECURE else f" cannot serve on {args.host}:{args.port}:"
        print(error_line(f"live view:{where}", exc), file=sys.stderr)
        return 2
    except RecorderSetupError as exc:
        print(error_line("live view:", exc), file=sys.stderr)
        return 2
    finally:
        shielded(bus.close, "the live view's zenoh session")
    print(f"live view: {frames} frames served", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="etswarm live")
    add_live_options(parser)
    return live_main(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
