# rotorstate: one image for every service of the live system (router, sim, observer,
# recorder, dashboard); compose.yaml picks the command. See docs/live-system.md.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    NUMBA_CACHE_DIR=/opt/rotorstate/numba-cache \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

WORKDIR /opt/rotorstate
COPY pyproject.toml README.md ./
COPY services ./services
COPY dashboard ./dashboard
COPY schemas ./schemas
# The numba kernels of the simulator and the observer are compiled at build time into
# NUMBA_CACHE_DIR (owned by the service user, which numba requires of a cache directory), so
# containers only load them.
RUN pip install . \
    && python -c "from services.sim.airframe import load_airframe; from services.sim.dynamics import warm_up; warm_up(load_airframe())" \
    && python -c "from services.observer.model_file import load_model, DEFAULT_MODEL_PATH; from services.observer.single import prepare; assert prepare([load_model(DEFAULT_MODEL_PATH)])" \
    && useradd --create-home --uid 10001 rotorstate \
    && chown -R rotorstate /opt/rotorstate/numba-cache \
    && mkdir -p /data /etc/rotorstate \
    && chown rotorstate /data

# Zenoh settings of every service in the compose network: a client of the router service.
# (A peer would have to be reachable by every other peer; a client only needs the router.)
RUN printf '%s\n' \
    '{' \
    '  mode: "client",' \
    '  connect: {' \
    '    endpoints: ["tcp/router:7447"],' \
    '    timeout_ms: 15000,' \
    '    retry: { period_init_ms: 250, period_max_ms: 1000, period_increase_factor: 2 },' \
    '  },' \
    '  scouting: { multicast: { enabled: false } },' \
    '}' \
    > /etc/rotorstate/zenoh-client.json5

USER rotorstate
VOLUME ["/data"]
EXPOSE 7447 8000 8080
ENTRYPOINT ["rotorstate"]
CMD ["--help"]
