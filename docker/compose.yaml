# Runs `strata serve` on a named volume (the store). From the repository root:
#   docker compose -f docker/compose.yaml up --build
# TileJSON's absolute tile URLs (what MapLibre and other map clients fetch) name the host
# the browser reaches: set STRATA_PUBLIC_URL to it (inside the container the server knows
# only its own addresses), e.g. STRATA_PUBLIC_URL=http://survey-box:8080.
services:
  strata:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    command: ["serve", "--store", "/data/store", "--bind", "0.0.0.0:8080",
              "--public-url", "${STRATA_PUBLIC_URL:-http://localhost:8080}"]
    ports:
      - "8080:8080"
    volumes:
      - strata-data:/data
    restart: unless-stopped
volumes:
  strata-data:
