# Secure variant of compose.yaml: Zenoh with mutual TLS, user/password and access control
# (docs/security.md). Make the secure directory once, then start both files together:
#   rotorstate secure init --dir secure
#   docker-compose -f compose.yaml -f compose.secure.yaml up
# Validate without an engine: docker-compose -f compose.yaml -f compose.secure.yaml config -q
# The router listens on TLS only; every service is its client with its own role's file, mounted as
# a secret: a container holds its own key and password, never another role's, never the CA key.
# Health checks probe with the viewer's file (it may only subscribe). The files are private (0600):
# the image's user (uid 10001) must be able to read them, see docs/security.md.

services:
  router:
    command: ["router", "--zenoh-config", "/run/secrets/router.json5", "--listen", "tls/0.0.0.0:7447"]
    secrets:
      - source: router_config
        target: router.json5
      - source: router_usrpwd
        target: usrpwd.txt
      - source: viewer
        target: viewer.json5
    healthcheck:
      test: ["CMD", "rotorstate", "probe", "--key", "rotorstate/router/status", "--timeout-s", "5",
             "--zenoh-config", "/run/secrets/viewer.json5", "--connect", "tls/127.0.0.1:7447"]

  sim:
    command: ["sim", "--zenoh-config", "/run/secrets/sim.json5", "--connect", "tls/router:7447"]
    secrets:
      - source: sim
        target: sim.json5
      - source: viewer
        target: viewer.json5
    healthcheck:
      test: ["CMD", "rotorstate", "probe", "--service", "sim", "--local", "--timeout-s", "5",
             "--zenoh-config", "/run/secrets/viewer.json5", "--connect", "tls/router:7447"]

  observer:
    command: ["observer", "--zenoh-config", "/run/secrets/observer.json5", "--connect", "tls/router:7447"]
    secrets:
      - source: observer
        target: observer.json5
      - source: viewer
        target: viewer.json5
    healthcheck:
      test: ["CMD", "rotorstate", "probe", "--service", "observer", "--local", "--timeout-s", "5",
             "--zenoh-config", "/run/secrets/viewer.json5", "--connect", "tls/router:7447"]

  noise:
    command: ["noise-service", "--zenoh-config", "/run/secrets/noise.json5", "--connect", "tls/router:7447"]
    secrets:
      - source: noise
        target: noise.json5
      - source: viewer
        target: viewer.json5
    healthcheck:
      test: ["CMD", "rotorstate", "probe", "--service", "noise", "--local", "--timeout-s", "5",
             "--zenoh-config", "/run/secrets/viewer.json5", "--connect", "tls/router:7447"]

  recorder:
    command: ["recorder", "--dir", "/data", "--max-seconds", "600",
              "--zenoh-config", "/run/secrets/recorder.json5", "--connect", "tls/router:7447"]
    secrets:
      - source: recorder
        target: recorder.json5
      - source: viewer
        target: viewer.json5
    healthcheck:
      test: ["CMD", "rotorstate", "probe", "--service", "recorder", "--local", "--timeout-s", "5",
             "--zenoh-config", "/run/secrets/viewer.json5", "--connect", "tls/router:7447"]

  dashboard:
    command: ["dashboard", "--host", "0.0.0.0",
              "--zenoh-config", "/run/secrets/dashboard.json5", "--connect", "tls/router:7447"]
    secrets:
      - source: dashboard
        target: dashboard.json5

secrets:
  router_config:
    file: ${ROTORSTATE_SECURE_DIR:-./secure}/router/router.json5
  router_usrpwd:
    file: ${ROTORSTATE_SECURE_DIR:-./secure}/router/usrpwd.txt
  sim:
    file: ${ROTORSTATE_SECURE_DIR:-./secure}/clients/sim.json5
  observer:
    file: ${ROTORSTATE_SECURE_DIR:-./secure}/clients/observer.json5
  noise:
    file: ${ROTORSTATE_SECURE_DIR:-./secure}/clients/noise.json5
  recorder:
    file: ${ROTORSTATE_SECURE_DIR:-./secure}/clients/recorder.json5
  dashboard:
    file: ${ROTORSTATE_SECURE_DIR:-./secure}/clients/dashboard.json5
  viewer:
    file: ${ROTORSTATE_SECURE_DIR:-./secure}/clients/viewer.json5
