# FairWalk room service. The tests build a wheel from exactly the files this copies and
# serve from it (tests/test_docker.py); no Docker engine runs on the development machines.
# Pinned base: a rebuild next year gets the same Python and Debian.
FROM python:3.11.11-slim-bookworm
WORKDIR /app
COPY pyproject.toml README.md constraints.txt ./
COPY fairwalk ./fairwalk
COPY rdw_core ./rdw_core
COPY rdw_sim ./rdw_sim
COPY experiments ./experiments
COPY server ./server
COPY clients ./clients
RUN pip install --no-cache-dir -c constraints.txt ".[cluster]" \
    && useradd --system --uid 10001 --home-dir /data fairwalk \
    && mkdir -p /data && chown fairwalk /data
USER fairwalk
# 0.0.0.0 in a container: give FAIRWALK_API_KEYS, or FAIRWALK_INSECURE=1 for a local try.
ENV FAIRWALK_HOST=0.0.0.0 FAIRWALK_PORT=8000 FAIRWALK_DATA_DIR=/data
# numba caches the compiled contact kernel beside its source, which this user cannot write
# in site-packages: a writable place, so a restart loads it instead of compiling again.
ENV NUMBA_CACHE_DIR=/tmp/fairwalk-numba
VOLUME ["/data"]
EXPOSE 8000
HEALTHCHECK --interval=10s --timeout=3s --start-period=10s --retries=3 \
    CMD ["python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=2)"]
CMD ["fairwalk", "serve"]
