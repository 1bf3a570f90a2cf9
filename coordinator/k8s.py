"""`etswarm deploy k8s`: a swarm's Kubernetes manifests, built as data (issue 28).

One YAML stream of six objects, in the order `kubectl apply -f` needs them:

1. ``Service`` and ``Deployment`` ``<run>-router``: a plain zenoh router (the ``eclipse/zenoh``
   image, as in docker-compose.yml: no multicast scouting, no shared memory, room for more than
   zenoh's 1000 sessions). Members reach it by the Service's DNS name
   (``tcp/<run>-router:7447``); gossip scouting rides on those ``connect`` links, no multicast.
2. ``PersistentVolumeClaim`` ``<run>-out``: where the summary and the recording land.
3. ``Job`` ``<run>-control``: one pod with the coordinator (``etswarm run ... --external``) and
   the recorder (``etswarm record``) as two containers, the claim mounted at ``/out``.
4. ``Job`` ``<run>-agents``: an Indexed Job (``completionMode: Indexed``) of ``m`` pods, pod k
   (``JOB_COMPLETION_INDEX`` k - 1) running ``etswarm agents --ids k/m``: the k-th of m
   contiguous blocks of the topology's agents (``--agents-per-pod`` of them, the last fewer), so
   the pods cover every agent once and one pod's agents are one process group.
5. A topology given as a file goes in a ``ConfigMap`` ``<run>-topology`` mounted at
   ``/topologies`` in the coordinator (the agents get their rows from it over zenoh).

Every command is the one ``etswarm run`` starts locally; tests/test_k8s.py validates the stream
against the Kubernetes schemas (kubernetes-validate) and runs each container's command here.
"""

from __future__ import annotations

import math

from etswarm.security.compose import ROUTER_IMAGE

Manifest = dict[str, object]  # one Kubernetes object, as plain data
IMAGE = "etswarm:latest"  # the Dockerfile's image, as docker-compose.yml names it
PORT = 7447
TOPOLOGY_MOUNT = "/topologies"


def shards(n: int, per_pod: int) -> int:
    """How many pods carry ``n`` agents at most ``per_pod`` each (the ``k/m`` shards' m)."""
    return max(1, math.ceil(n / per_pod))


def manifests(
    topology: str, n: int, run_id: str, per_pod: int, image: str = IMAGE, topology_file: str | None = None,
    topology_text: str | None = None,
) -> list[Manifest]:  # fmt: skip
    """The objects of a run of ``topology`` (a built-in name, or with ``topology_file`` the file's
    name and ``topology_text`` its text) with ``n`` agents, ``per_pod`` to a pod."""
    router = f"{run_id}-router"
    endpoint = f"tcp/{router}:{PORT}"
    labels = {"app.kubernetes.io/name": "etswarm", "app.kubernetes.io/instance": run_id}
    given = topology if topology_file is None else f"{TOPOLOGY_MOUNT}/{topology_file}"
    m = shards(n, per_pod)
    out: list[Manifest] = [
        {"apiVersion": "v1", "kind": "Service",
         "metadata": {"name": router, "labels": labels},
         "spec": {"selector": {**labels, "etswarm/role": "router"},
                  "ports": [{"name": "zenoh", "port": PORT, "targetPort": PORT, "protocol": "TCP"}]}},
        {"apiVersion": "apps/v1", "kind": "Deployment",
         "metadata": {"name": router, "labels": labels},
         "spec": {"replicas": 1, "selector": {"matchLabels": {**labels, "etswarm/role": "router"}},
                  "template": {"metadata": {"labels": {**labels, "etswarm/role": "router"}},
                               "spec": {"containers": [{
                                   "name": "router", "image": ROUTER_IMAGE,
                                   "args": ["--listen", f"tcp/0.0.0.0:{PORT}", "--no-multicast-scouting",
                                            "--cfg=transport/shared_memory/enabled:false",
                                            "--cfg=transport/unicast/max_sessions:1000100"],
                                   "ports": [{"containerPort": PORT, "name": "zenoh"}]}]}}}},
        {"apiVersion": "v1", "kind": "PersistentVolumeClaim",
         "metadata": {"name": f"{run_id}-out", "labels": labels},
         "spec": {"accessModes": ["ReadWriteOnce"], "resources": {"requests": {"storage": "1Gi"}}}},
    ]  # fmt: skip
    mounts: list[Manifest] = [{"name": "out", "mountPath": "/out"}]
    volumes: list[Manifest] = [{"name": "out", "persistentVolumeClaim": {"claimName": f"{run_id}-out"}}]
    if topology_file is not None:
        out.append({"apiVersion": "v1", "kind": "ConfigMap", "metadata": {"name": f"{run_id}-topology",
                    "labels": labels}, "data": {topology_file: topology_text or ""}})  # fmt: skip
        volumes.append({"name": "topology", "configMap": {"name": f"{run_id}-topology"}})
    coordinator = ["etswarm", "run", given, "--x0-seed", "0", "--run-id", run_id, "--connect", endpoint,
                   "--external", "--out", f"/out/{run_id}", "--force", "--json"]  # fmt: skip
    recorder = ["etswarm", "record", "--run-id", run_id, "--connect", endpoint, "--out",
                f"/out/{run_id}/recording.mcap", "--timeout", "600"]  # fmt: skip
    coordinator_mounts = mounts + ([{"name": "topology", "mountPath": TOPOLOGY_MOUNT, "readOnly": True}]
                                   if topology_file is not None else [])  # fmt: skip
    out.append(_job(f"{run_id}-control", labels, "control", {
        "restartPolicy": "Never", "volumes": volumes,
        "containers": [
            {"name": "coordinator", "image": image, "command": coordinator,
             "volumeMounts": coordinator_mounts, "env": [{"name": "PYTHONUNBUFFERED", "value": "1"}]},
            {"name": "recorder", "image": image, "command": recorder, "volumeMounts": mounts,
             "env": [{"name": "PYTHONUNBUFFERED", "value": "1"}]}]}))  # fmt: skip
    # pod k of m runs the k-th block: JOB_COMPLETION_INDEX counts from 0, shards from 1
    agents = ["sh", "-c", f'exec etswarm agents --ids "$((JOB_COMPLETION_INDEX + 1))/{m}" --run-id {run_id} '
              f"--connect {endpoint} --timeout 600 --logs /tmp/logs"]  # fmt: skip
    out.append(_job(f"{run_id}-agents", labels, "agents", {
        "restartPolicy": "Never",
        "containers": [{"name": "agents", "image": image, "command": agents,
                        "env": [{"name": "PYTHONUNBUFFERED", "value": "1"}]}]},
        {"completionMode": "Indexed", "completions": m, "parallelism": m}))  # fmt: skip
    return out


def _job(
    name: str, labels: dict[str, str], role: str, pod: Manifest, more: Manifest | None = None
) -> Manifest:
    spec: Manifest = {"backoffLimit": 0, **(more or {}),
                      "template": {"metadata": {"labels": {**labels, "etswarm/role": role}}, "spec": pod}}
    meta = {"name": name, "labels": labels}
    return {"apiVersion": "batch/v1", "kind": "Job", "metadata": meta, "spec": spec}


def manifest_text(objects: list[Manifest]) -> str:
    """The objects as one YAML stream (safe dumper: no value becomes a key, a comment or an anchor)."""
    import yaml

    head = "# etswarm's Kubernetes manifests (etswarm deploy k8s): kubectl apply -f this file\n"
    return head + yaml.safe_dump_all(objects, sort_keys=False, default_flow_style=False)
