# tsmc-lab: docker build -t tsmc-lab . && docker run --rm -p 8080:8080 -e TSMC_LAB_TOKEN=SECRET tsmc-lab
# Without TSMC_LAB_TOKEN the app makes a token for the run and prints the address to open
# (docker logs). `docker stop` sends SIGTERM: the app stops its workers and exits 0.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 \
    TSMC_LAB_KERNEL_CACHE=/opt/tsmc-lab/kernel
# g++ compiles the C++ kernel (app/core/sim/kernel/closed_loop.cpp) once, into the image
RUN apt-get update && apt-get install -y --no-install-recommends g++ && rm -rf /var/lib/apt/lists/*
RUN useradd --create-home --uid 10001 tsmc
WORKDIR /opt/tsmc-lab
COPY pyproject.toml README.md ./
COPY app ./app
COPY robots ./robots
RUN pip install -e .
RUN python -m app.core.sim.kernel.build
USER tsmc
EXPOSE 8080
HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 \
  CMD python -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8080/healthz', timeout=4)"
CMD ["python", "-m", "app", "--host", "0.0.0.0", "--port", "8080"]
