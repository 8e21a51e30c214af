# The demo as containers: a Zenoh router, the SITL (both vehicles), the target's companion and the chaser's
# companion, each running the same console command the README documents.
#   docker compose -f docker/compose.yaml up --build
# MAVLink: each companion sends first to its vehicle's offboard port on `sitl` (udpout), and the SITL latches it
# as its remote, as PX4 does with the first valid packet. Zenoh: client mode to `zenohd`.

x-dronedock: &dronedock
  image: dronedock:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile
  volumes:
    - runs:/runs
  networks: [dock]
  restart: "no"

services:
  zenohd:
    image: eclipse/zenoh:1.10.2
    command: ["--listen", "tcp/0.0.0.0:7447", "--cfg", "scouting/multicast/enabled:false"]
    networks: [dock]

  sitl:
    <<: *dronedock
    command:
      - dock-sitl
      - --config=/app/configs/paper.toml
      - --bind-address=0.0.0.0
      - --run-dir=/runs/sitl
      - --ready-file=/runs/sitl/ready.json
      - --gcs-remote-host=host.docker.internal
    extra_hosts:
      - "host.docker.internal:host-gateway"
    ports:
      - "18570:18570/udp"   # chaser GCS link (QGroundControl / MAVProxy on the host)
      - "18571:18571/udp"   # target GCS link
    healthcheck:
      test: ["CMD", "python", "-c", "import json; json.load(open('/runs/sitl/ready.json'))"]
      interval: 2s
      timeout: 2s
      retries: 15

  target:
    <<: *dronedock
    command:
      - dock-target
      - --config=/app/configs/paper.toml
      - --connection=udpout:sitl:14581
      - --zenoh-mode=client
      - --zenoh-connect=tcp/zenohd:7447
      - --health-file=/runs/target.health
    depends_on:
      sitl: {condition: service_healthy}
      zenohd: {condition: service_started}
    healthcheck:
      test: ["CMD", "python", "-c", "import os, sys, time; sys.exit(time.time() - os.path.getmtime('/runs/target.health') > 5)"]
      interval: 2s
      timeout: 2s
      retries: 15

  offboard:
    <<: *dronedock
    command:
      - dock-offboard
      - --config=/app/configs/paper.toml
      - --connection=udpout:sitl:14580
      - --zenoh-mode=client
      - --zenoh-connect=tcp/zenohd:7447
      - --run-dir=/runs/offboard
      - --health-file=/runs/offboard.health
    depends_on:
      target: {condition: service_healthy}
    healthcheck:
      test: ["CMD", "python", "-c", "import os, sys, time; sys.exit(time.time() - os.path.getmtime('/runs/offboard.health') > 5)"]
      interval: 2s
      timeout: 2s
      retries: 15

networks:
  dock: {}

volumes:
  runs: {}
