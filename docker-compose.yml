# The paper's leaderless swarm in containers: a zenoh router, the coordinator, the recorder and
# one container per agent, all joined through the router. The same commands join agents from
# other machines: point --connect at the router's address.
#
#   docker compose up --build        (the summary and recording land in ./out/compose)
#   ETSWARM_CLOCK=realtime docker compose up --build   (every agent on wall time)
#
# Every service runs the commands `etswarm run` starts locally (tests exercise them there):
# `etswarm run --connect ... --external` starts no processes and waits for the agents and the
# recorder to join; `etswarm agent` and `etswarm record` join a run by its id.
x-etswarm: &etswarm
  build: .
  image: etswarm:latest
  depends_on: [router]
  environment:
    PYTHONUNBUFFERED: "1"

services:
  router:
    image: eclipse/zenoh:1.10.2
    command: ["--listen", "tcp/0.0.0.0:7447", "--no-multicast-scouting"]
    ports: ["7447:7447"]

  coordinator:
    <<: *etswarm
    command: ["etswarm", "run", "paper-g1", "--x0-seed", "0", "--run-id", "compose",
              "--clock", "${ETSWARM_CLOCK:-virtual}",
              "--connect", "tcp/router:7447", "--external", "--out", "/out/compose"]
    volumes: ["./out:/out"]

  recorder:
    <<: *etswarm
    command: ["etswarm", "record", "--run-id", "compose", "--connect", "tcp/router:7447",
              "--out", "/out/compose/recording.mcap", "--timeout", "60"]
    volumes: ["./out:/out"]

  agent-1: {<<: *etswarm, command: ["etswarm", "agent", "--run-id", "compose", "--id", "1", "--connect", "tcp/router:7447", "--timeout", "60"]}
  agent-2: {<<: *etswarm, command: ["etswarm", "agent", "--run-id", "compose", "--id", "2", "--connect", "tcp/router:7447", "--timeout", "60"]}
  agent-3: {<<: *etswarm, command: ["etswarm", "agent", "--run-id", "compose", "--id", "3", "--connect", "tcp/router:7447", "--timeout", "60"]}
  agent-4: {<<: *etswarm, command: ["etswarm", "agent", "--run-id", "compose", "--id", "4", "--connect", "tcp/router:7447", "--timeout", "60"]}
  agent-5: {<<: *etswarm, command: ["etswarm", "agent", "--run-id", "compose", "--id", "5", "--connect", "tcp/router:7447", "--timeout", "60"]}
