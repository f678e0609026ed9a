# rotorstate live system across containers: a Zenoh router and the services as its clients.
# Validate without an engine: docker-compose -f compose.yaml config -q
# One observer answers every vehicle; to scale out, add observer services that each take a shard
# of the vehicles with --shard I/N and --name (identical replicas would duplicate estimates; see docs/live-system.md).

x-service: &service
  build: .
  image: rotorstate:latest
  init: true
  restart: unless-stopped
  stop_signal: SIGTERM
  stop_grace_period: 15s

services:
  router:
    <<: *service
    command: ["router", "--listen", "tcp/0.0.0.0:7447"]
    ports:
      - "7447:7447"
    healthcheck:
      test: ["CMD", "rotorstate", "probe", "--key", "rotorstate/router/status", "--timeout-s", "5",
             "--zenoh-config", "/etc/rotorstate/zenoh-client.json5"]
      interval: 10s
      timeout: 15s
      retries: 3
      start_period: 20s

  sim:
    <<: *service
    command: ["sim", "--zenoh-config", "/etc/rotorstate/zenoh-client.json5"]
    depends_on:
      router:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "rotorstate", "probe", "--service", "sim", "--local", "--timeout-s", "5",
             "--zenoh-config", "/etc/rotorstate/zenoh-client.json5"]
      interval: 10s
      timeout: 15s
      retries: 3
      start_period: 30s

  observer:
    <<: *service
    # One instance answers every vehicle. To scale out, add observer services that split the
    # vehicles by shard and name (each answers only its own): e.g.
    #   command: ["observer", "--shard", "0/2", "--name", "observer-0", ...]  and "1/2", "observer-1"
    # Identical replicas would each answer every measurement (duplicate estimates).
    command: ["observer", "--zenoh-config", "/etc/rotorstate/zenoh-client.json5"]
    deploy:
      replicas: 1
    depends_on:
      router:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "rotorstate", "probe", "--service", "observer", "--local", "--timeout-s", "5",
             "--zenoh-config", "/etc/rotorstate/zenoh-client.json5"]
      interval: 10s
      timeout: 15s
      retries: 3
      start_period: 30s

  noise:
    <<: *service
    # The rotor-noise indicator: answers every estimate on rotorstate/<vehicle>/noise (docs/noise.md).
    command: ["noise-service", "--zenoh-config", "/etc/rotorstate/zenoh-client.json5"]
    depends_on:
      router:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "rotorstate", "probe", "--service", "noise", "--local", "--timeout-s", "5",
             "--zenoh-config", "/etc/rotorstate/zenoh-client.json5"]
      interval: 10s
      timeout: 15s
      retries: 3
      start_period: 20s

  recorder:
    <<: *service
    command: ["recorder", "--dir", "/data", "--max-seconds", "600",
              "--zenoh-config", "/etc/rotorstate/zenoh-client.json5"]
    volumes:
      - recordings:/data
    depends_on:
      router:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "rotorstate", "probe", "--service", "recorder", "--local", "--timeout-s", "5",
             "--zenoh-config", "/etc/rotorstate/zenoh-client.json5"]
      interval: 10s
      timeout: 15s
      retries: 3
      start_period: 20s

  dashboard:
    <<: *service
    # Bound to every interface of the container, the dashboard needs credentials: it refuses to
    # start unless ROTORSTATE_DASHBOARD_TOKEN is set (in the host's environment or an .env file).
    # The 3D view (viser) stays on the container's loopback, relayed on port 8000.
    command: ["dashboard", "--host", "0.0.0.0", "--zenoh-config", "/etc/rotorstate/zenoh-client.json5"]
    environment:
      ROTORSTATE_DASHBOARD_TOKEN: ${ROTORSTATE_DASHBOARD_TOKEN:-}
    ports:
      - "8000:8000"
    depends_on:
      router:
        condition: service_healthy
      sim:
        condition: service_healthy
      observer:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c",
             "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/health', timeout=5)"]
      interval: 10s
      timeout: 10s
      retries: 3
      start_period: 30s

volumes:
  recordings: {}
