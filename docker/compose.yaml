# Runs `strata serve` on a named volume (the store). From the repository root:
#   docker compose -f docker/compose.yaml up --build
# (`strata serve` arrives with the server issue; until then the container prints --help.)
services:
  strata:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    command: ["serve", "--store", "/data/store", "--bind", "0.0.0.0:8080"]
    ports:
      - "8080:8080"
    volumes:
      - strata-data:/data
    restart: unless-stopped
volumes:
  strata-data:
