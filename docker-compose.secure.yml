# A secure swarm in containers, written by `etswarm credentials --compose` (x-written-by: the
# command, then how to start it). Members authenticate by
# mutual TLS on every link; the router's access control is least privilege, default deny.
# Each service gets only its own files as compose secrets (mounted under /run/secrets); no
# password or key is on a command line. A secure member has files of its own, so there is no
# scaled service of agents that claim ids: one service per agent. tests/test_compose.py runs
# these commands locally. Do not edit: write it again with the command in x-written-by.
x-written-by:
  command: etswarm credentials paper-g1 --run-id compose --tls --out ./secrets --compose docker-compose.secure.yml
  then: docker compose -f docker-compose.secure.yml up --build
x-member: &id001
  build: .
  image: etswarm:latest
  depends_on: [router]
  environment:
    PYTHONUNBUFFERED: '1'
services:
  router:
    image: eclipse/zenoh:1.10.2
    command: [-c, /run/secrets/router.json5, --listen, 'tls/0.0.0.0:7447', --no-multicast-scouting, '--cfg=transport/shared_memory/enabled:false', '--cfg=transport/unicast/max_sessions:1000100']
    ports: ['7447:7447']
    secrets: [router.json5, router.pem, router.key, ca.pem]
  coordinator:
    <<: *id001
    command: [etswarm, run, paper-g1, --x0-seed, '0', --run-id, compose, --clock, '${ETSWARM_CLOCK:-virtual}', --secure, --tls, --credentials, /run/secrets, --connect, 'tls/router:7447', --external, --out, /out/compose, --force]
    volumes: ['./out:/out']
    secrets: [coordinator.json5, coordinator.pem, coordinator.key, ca.pem]
  recorder:
    <<: *id001
    command: [etswarm, record, --run-id, compose, --connect, 'tls/router:7447', --credentials, /run/secrets/recorder.json5, --out, /out/compose/recording.mcap, --timeout, '60']
    volumes: ['./out:/out']
    secrets: [recorder.json5, recorder.pem, recorder.key, ca.pem]
  agent-1: {<<: *id001, secrets: [agent-1.json5, agent-1.pem, agent-1.key, ca.pem], command: [etswarm, agent, --run-id, compose, --id, '1', --connect, 'tls/router:7447', --credentials, /run/secrets/agent-1.json5, --timeout, '60']}
  agent-2: {<<: *id001, secrets: [agent-2.json5, agent-2.pem, agent-2.key, ca.pem], command: [etswarm, agent, --run-id, compose, --id, '2', --connect, 'tls/router:7447', --credentials, /run/secrets/agent-2.json5, --timeout, '60']}
  agent-3: {<<: *id001, secrets: [agent-3.json5, agent-3.pem, agent-3.key, ca.pem], command: [etswarm, agent, --run-id, compose, --id, '3', --connect, 'tls/router:7447', --credentials, /run/secrets/agent-3.json5, --timeout, '60']}
  agent-4: {<<: *id001, secrets: [agent-4.json5, agent-4.pem, agent-4.key, ca.pem], command: [etswarm, agent, --run-id, compose, --id, '4', --connect, 'tls/router:7447', --credentials, /run/secrets/agent-4.json5, --timeout, '60']}
  agent-5: {<<: *id001, secrets: [agent-5.json5, agent-5.pem, agent-5.key, ca.pem], command: [etswarm, agent, --run-id, compose, --id, '5', --connect, 'tls/router:7447', --credentials, /run/secrets/agent-5.json5, --timeout, '60']}
secrets:
  router.json5: {file: ./secrets/router.json5}
  router.pem: {file: ./secrets/router.pem}
  router.key: {file: ./secrets/router.key}
  ca.pem: {file: ./secrets/ca.pem}
  coordinator.json5: {file: ./secrets/coordinator.json5}
  coordinator.pem: {file: ./secrets/coordinator.pem}
  coordinator.key: {file: ./secrets/coordinator.key}
  recorder.json5: {file: ./secrets/recorder.json5}
  recorder.pem: {file: ./secrets/recorder.pem}
  recorder.key: {file: ./secrets/recorder.key}
  agent-1.json5: {file: ./secrets/agent-1.json5}
  agent-1.pem: {file: ./secrets/agent-1.pem}
  agent-1.key: {file: ./secrets/agent-1.key}
  agent-2.json5: {file: ./secrets/agent-2.json5}
  agent-2.pem: {file: ./secrets/agent-2.pem}
  agent-2.key: {file: ./secrets/agent-2.key}
  agent-3.json5: {file: ./secrets/agent-3.json5}
  agent-3.pem: {file: ./secrets/agent-3.pem}
  agent-3.key: {file: ./secrets/agent-3.key}
  agent-4.json5: {file: ./secrets/agent-4.json5}
  agent-4.pem: {file: ./secrets/agent-4.pem}
  agent-4.key: {file: ./secrets/agent-4.key}
  agent-5.json5: {file: ./secrets/agent-5.json5}
  agent-5.pem: {file: ./secrets/agent-5.pem}
  agent-5.key: {file: ./secrets/agent-5.key}
