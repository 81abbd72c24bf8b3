# docker compose -f docker/compose.cluster.yaml up --build  (not exercised by the tests;
# tests/test_cluster.py runs the same set-up from real processes on loopback)
#
# Two service processes sharing one Redis, each with its own data volume (its event logs
# stay in its own SQLite). Each announces the URL clients reach it at (FAIRWALK_PUBLIC_URL):
# a seat asked of either process is redirected (307) to the process holding the room, and
# the seat's ws_url points there. Put a load balancer in front for the HTTP API.
services:
  redis:
    image: redis:7.0-bookworm
    command: ["redis-server", "--save", "", "--appendonly", "no"]
    restart: unless-stopped
  fairwalk-a:
    build: {context: .., dockerfile: docker/Dockerfile}
    ports: ["8001:8000"]
    environment: &fairwalk-env
      FAIRWALK_REDIS_URL: redis://redis:6379/0
      FAIRWALK_API_KEYS: ${FAIRWALK_API_KEYS:-}
      FAIRWALK_INSECURE: ${FAIRWALK_INSECURE:-false}
      FAIRWALK_NODE_ID: fairwalk-a
      FAIRWALK_PUBLIC_URL: http://localhost:8001
    volumes: [fairwalk-a-data:/data]
    depends_on: [redis]
    restart: unless-stopped
  fairwalk-b:
    build: {context: .., dockerfile: docker/Dockerfile}
    ports: ["8002:8000"]
    environment:
      <<: *fairwalk-env
      FAIRWALK_NODE_ID: fairwalk-b
      FAIRWALK_PUBLIC_URL: http://localhost:8002
    volumes: [fairwalk-b-data:/data]
    depends_on: [redis]
    restart: unless-stopped
volumes:
  fairwalk-a-data:
  fairwalk-b-data:
