"""The recorder's proof of the message count: recorded broadcasts against each agent's own."""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from bus.data import JSONObject


def verify_counts(
    agents: Iterable[str], recorded_seqs: Mapping[str, list[int]], sent: Mapping[str, int]
) -> JSONObject:
    """Per agent: recorded == sent and the seqs are exactly 1..sent (no gap, no repeat)."""
    per: JSONObject = {}
    for a in agents:
        seqs = recorded_seqs.get(a, [])
        n_sent = sent.get(a)
        missing = sorted(set(range(1, (n_sent or 0) + 1)) - set(seqs))
        repeated = len(seqs) - len(set(seqs))
        ok = n_sent is not None and len(seqs) == n_sent and not missing and repeated == 0
        per[a] = {
            "recorded": len(seqs),
            "sent": n_sent,
            "missing_seqs": missing[:20],
            "repeated": repeated,
            "ok": ok,
        }
    return {
        "ok": all(v["ok"] for v in per.values()),
        "recorded_broadcasts": sum(v["recorded"] for v in per.values()),
        "sent_broadcasts": sum(v["sent"] or 0 for v in per.values()),
        "agents": per,
    }
