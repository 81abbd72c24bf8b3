# docker compose -f docker/compose.yaml up --build  (not exercised by the tests)
services:
  fairwalk:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    ports:
      - "8000:8000"
    environment:
      # 'server:<key>,read:<key>'. The container binds 0.0.0.0, so with no keys the
      # service refuses to start unless FAIRWALK_INSECURE=1 (anyone could do anything).
      FAIRWALK_API_KEYS: ${FAIRWALK_API_KEYS:-}
      FAIRWALK_INSECURE: ${FAIRWALK_INSECURE:-false}
      FAIRWALK_CORS_ORIGINS: ${FAIRWALK_CORS_ORIGINS:-}
    volumes:
      - fairwalk-data:/data
    restart: unless-stopped
volumes:
  fairwalk-data:
