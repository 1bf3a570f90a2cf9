"""An attacker on a router of a secure chain, run in a namespace of its own by
tests/test_netns_secure.py: ``python -m tests.netns_attacker FAR OTHER RUN CREDS FOREIGN [--forge]``.

FAR is the far router's endpoint and OTHER another router's (neither the coordinator's);
CREDS the run's credentials folder, FOREIGN one of another CA. With ``--forge`` it waits for
the run to step, then, at FAR, holding agent 3's valid certificate publishes a forged state on
agent 2's key, and with the recorder's certificate grants and stops (tests/test_security.py's
attacks); it watches agent 2's states there for a second. Then it tries to join at FAR and at
OTHER with no certificate and with a certificate of another CA (trusting the run's CA, so that
only the router can refuse it). One JSON line on stdout says what happened.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

import msgpack

from etswarm.bus.keys import RunKeys
from etswarm.bus.messages import ControlMsg, GrantMsg, encode
from etswarm.bus.session import RouterUnreachable, connect_bus
from etswarm.security.credentials import read_member
from tests.test_security import FORGED, _started


def _refused(endpoint: str, credentials: dict[str, Any] | None) -> bool:
    try:
        connect_bus(endpoint, 1.0, credentials).close()
    except RouterUnreachable:
        return True
    return False


def _forge(far: str, run_id: str, creds: Path) -> dict[str, Any]:
    keys = RunKeys(run_id)
    watcher = _started(far, run_id, read_member(creds / "recorder.json5"))
    agent2: list[int] = []
    one: list[float] = []
    try:
        watcher.subscribe(keys.state("2"), lambda k, p: agent2.append(msgpack.unpackb(p)["seq"]))
        watcher.subscribe(keys.state("1"), lambda k, p: one.append(msgpack.unpackb(p)["t"]))
        time.sleep(0.2)  # the subscriptions declared along the chain
        agent3 = connect_bus(far, 5.0, read_member(creds / "agent-3.json5"))
        t_at_forgery = max(one, default=0.0)
        agent3.publish(keys.state("2"), encode(FORGED))  # agent 3 on agent 2's key
        grant = GrantMsg(step=1, agent="1", kind="fire", t=0.1, seq=2, wall=0.0)
        watcher.publish(keys.clock("1"), encode(grant))  # the recorder granting and stopping
        watcher.publish(keys.control, encode(ControlMsg(kind="stop", t_end=30.0, wall=0.0)))
        seen_before = len(one)
        time.sleep(1.0)
        agent3.close()
        return {
            "t_at_forgery": t_at_forgery,
            "agent2_seqs": agent2,
            "agent1_after": len(one) - seen_before,  # the run went on after the forgery
        }
    finally:
        watcher.close()


def main(argv: list[str]) -> int:
    far, other, run_id, creds, foreign = argv[:5]
    out: dict[str, Any] = {}
    if "--forge" in argv[5:]:
        out.update(_forge(far, run_id, Path(creds)))
    wrong = read_member(Path(foreign) / "agent-3.json5")  # another CA's agent 3, trusting ours
    wrong["transport"]["link"]["tls"]["root_ca_certificate"] = str(Path(creds) / "ca.pem")
    out["refused"] = {
        f"{where}-{what}": _refused(endpoint, doc)
        for where, endpoint in (("far", far), ("other", other))
        for what, doc in (("none", None), ("foreign", wrong))
    }
    out["own_certificate_joins"] = not _refused(far, read_member(Path(creds) / "agent-3.json5"))
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
