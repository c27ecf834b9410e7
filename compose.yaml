# A classroom cluster on one machine: the app, a dask scheduler and N dask workers, all from the
# project's image (Dockerfile); the workers need nothing else. See README, "Serving a class":
#   docker compose build
#   TSMC_LAB_TOKEN=choose-a-secret docker compose up -d --scale worker=8
#   then open http://THIS-PC:8080/?token=choose-a-secret
# Every simulation (runs, checks, predictions, gain maps, studies) goes to the workers; the app's
# own process only serves the pages. dask's ports have no authentication: only the app's port is
# published, the scheduler and the workers talk on the compose network alone.
name: tsmc-lab

x-image: &image
  image: tsmc-lab
  build: .
  restart: unless-stopped

services:
  scheduler:
    <<: *image
    # its HTTP server (health route only needed) listens on the container's loopback: no dashboard
    command: ["dask", "scheduler", "--host", "0.0.0.0", "--port", "8786", "--no-dashboard", "--dashboard-address", "127.0.0.1:8787"]
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8787/health', timeout=4)"]
      interval: 10s
      timeout: 5s
      start_period: 20s
      retries: 3

  worker:
    <<: *image
    # one single-threaded worker process per container (the simulations hold the GIL); its
    # nanny restarts it if it dies, and dask runs its task again on another worker
    command: ["dask", "worker", "tcp://scheduler:8786", "--nthreads", "1", "--no-dashboard", "--dashboard-address", "127.0.0.1:0", "--local-directory", "/tmp/dask-worker"]
    depends_on:
      scheduler:
        condition: service_healthy
    deploy:
      replicas: 2

  app:
    <<: *image
    command: ["python", "-m", "app", "--host", "0.0.0.0", "--port", "8080", "--scheduler", "tcp://scheduler:8786"]
    environment:
      TSMC_LAB_TOKEN: ${TSMC_LAB_TOKEN:-}
    ports:
      - "8080:8080"
    depends_on:
      scheduler:
        condition: service_healthy
