# A classroom cluster on one machine: nginx in front of N app processes, a dask scheduler and N
# dask workers, all from the project's image (Dockerfile) but the proxy (nginx's official image,
# configured by deploy/nginx.conf); the workers need nothing else. See docs/serving.md:
#   docker compose build
#   TSMC_LAB_TOKEN=choose-a-secret TSMC_LAB_TEACHER_TOKEN=another-secret \
#     docker compose up -d --scale worker=8 --scale app=3
#   then open http://THIS-PC:8080/?token=choose-a-secret (the teacher: …&teacher=another-secret)
# nginx finds the app replicas when it starts: after a new --scale app=N, docker compose restart proxy.
# Every simulation (runs, checks, predictions, gain maps, studies) goes to the workers; the app
# processes only serve the pages, each its share of the tabs (nginx: least_conn). dask's ports
# and the apps' have no other door: only the proxy's port is published, the rest talk on the
# compose network alone (its subnet fixed, so that the apps can trust the proxy's address).
# The class panel (pushes, challenges) is per app process: run one app (--scale app=1) for a
# lecture that uses it, several for a class that tunes on its own (docs/serving.md).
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
    # the proxy's fixed address is trusted to say each student's address (X-Real-IP)
    command: ["python", "-m", "app", "--host", "0.0.0.0", "--port", "8080", "--scheduler", "tcp://scheduler:8786",
              "--trusted-proxy", "172.28.0.2"]
    # every replica must know the same tokens: a page from one and its websocket on another
    environment:
      TSMC_LAB_TOKEN: ${TSMC_LAB_TOKEN:?set TSMC_LAB_TOKEN, the students' access token}
      TSMC_LAB_TEACHER_TOKEN: ${TSMC_LAB_TEACHER_TOKEN:?set TSMC_LAB_TEACHER_TOKEN, the teacher's secret}
    depends_on:
      scheduler:
        condition: service_healthy
    deploy:
      replicas: 2

  proxy:
    image: nginx:1.27-alpine
    restart: unless-stopped
    command: ["nginx", "-p", "/etc/nginx/", "-c", "/etc/nginx/tsmc-lab.conf", "-g", "daemon off;"]
    volumes:
      - ./deploy/nginx.conf:/etc/nginx/tsmc-lab.conf:ro
    ports:
      - "8080:8080"
    networks:
      default:
        ipv4_address: 172.28.0.2
    depends_on:
      - app

networks:
  default:
    ipam:
      config:
        - subnet: 172.28.0.0/24
          ip_range: 172.28.0.128/25  # the automatic addresses: the proxy's fixed .2 is never handed out
