# FairWalk room service. Not exercised by the tests (the development machines run no
# Docker engine); `make run` is the tested way to start the service.
FROM python:3.11-slim
WORKDIR /app
COPY pyproject.toml README.md ./
COPY fairwalk ./fairwalk
COPY rdw_core ./rdw_core
COPY rdw_sim ./rdw_sim
COPY experiments ./experiments
COPY server ./server
COPY clients ./clients
RUN pip install --no-cache-dir .
ENV FAIRWALK_HOST=0.0.0.0 FAIRWALK_PORT=8000 FAIRWALK_DATA_DIR=/data
VOLUME ["/data"]
EXPOSE 8000
CMD ["fairwalk", "serve"]
