# A swarm in containers, for any topology: a zenoh router, the coordinator, the recorder and one
# container per agent, all joined through the router. Agents claim their ids from the coordinator,
# so the number of agent containers is a scale, not a list of services:
#
#   docker compose up --build                                     paper-g1, five agents
#   etswarm generate --agents 40 --out topologies/net.yaml
#   ETSWARM_TOPOLOGY=/topologies/net.yaml docker compose up --build --scale agent=40
#                                  (./topologies is mounted read-only into the coordinator)
#   ETSWARM_CLOCK=realtime docker compose up --build               every agent on wall time
#
# The summary and the recording land in ./out/compose. Every service runs the commands `etswarm
# run` starts locally (tests/test_compose.py runs them here): `etswarm run --connect ...
# --external` starts no processes and waits for every agent and the recorder; `etswarm agent
# --claim` takes the next agent id nobody has; `etswarm record` joins by the run id. The same
# commands join agents from other machines: point --connect at the router's address.
x-etswarm: &etswarm
  build: .
  image: etswarm:latest
  depends_on: [router]
  environment:
    PYTHONUNBUFFERED: "1"

services:
  router:
    image: eclipse/zenoh:1.10.2
    # No shared memory (past ~350 sessions its handshake refuses joins) and room for more than
    # zenoh's default of 1000 sessions: bus/session.py sets the same for etswarm's own routers.
    command: ["--listen", "tcp/0.0.0.0:7447", "--no-multicast-scouting",
              "--cfg=transport/shared_memory/enabled:false",
              "--cfg=transport/unicast/max_sessions:1000100"]
    ports: ["7447:7447"]

  coordinator:
    <<: *etswarm
    command: ["etswarm", "run", "${ETSWARM_TOPOLOGY:-paper-g1}", "--x0-seed", "0", "--run-id", "compose",
              "--clock", "${ETSWARM_CLOCK:-virtual}",
              "--connect", "tcp/router:7447", "--external", "--out", "/out/compose", "--force"]
    volumes: ["./out:/out", "./topologies:/topologies:ro"]

  recorder:
    <<: *etswarm
    command: ["etswarm", "record", "--run-id", "compose", "--connect", "tcp/router:7447",
              "--out", "/out/compose/recording.mcap", "--timeout", "60"]
    volumes: ["./out:/out"]

  agent:
    <<: *etswarm
    command: ["etswarm", "agent", "--claim", "--run-id", "compose", "--connect", "tcp/router:7447",
              "--timeout", "60"]
    deploy: {replicas: 5}
