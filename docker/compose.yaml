# docker compose -f docker/compose.yaml up --build  (not exercised by the tests)
services:
  fairwalk:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    ports:
      - "8000:8000"
    environment:
      FAIRWALK_ADMIN_TOKEN: ${FAIRWALK_ADMIN_TOKEN:-}
      FAIRWALK_CORS_ORIGINS: ${FAIRWALK_CORS_ORIGINS:-}
    volumes:
      - fairwalk-data:/data
    restart: unless-stopped
volumes:
  fairwalk-data:
