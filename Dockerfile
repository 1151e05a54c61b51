# Dyad Studio's server: FastAPI + live MuJoCo sessions + their viser viewers, all in one process.
# The robots' cameras render on the CPU through Mesa's EGL (llvmpipe); no GPU is needed.
#   docker build -t dyad-studio .
#   docker run -p 8000:8000 -v dyad-data:/data dyad-studio
# The experimenter token is generated on first start, printed, and kept in /data.
FROM python:3.11-slim-bookworm

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MUJOCO_GL=egl \
    DYAD_DATA_DIR=/data

RUN apt-get update \
    && apt-get install -y --no-install-recommends libegl1 libgl1-mesa-dri libgles2 libglvnd0 \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /app
COPY pyproject.toml README.md ./
COPY sim ./sim
COPY learning ./learning
COPY studies ./studies
COPY server ./server
COPY web ./web
RUN pip install .

RUN useradd --create-home --uid 1000 dyad && mkdir -p /data && chown dyad:dyad /data
USER dyad
WORKDIR /home/dyad
VOLUME ["/data"]

# One port: participants reach each session's viewer through the app's relay (the viser servers of the
# sessions listen on 127.0.0.1 inside the container and are not exposed).
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s \
    CMD python -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/health', timeout=4)"
CMD ["dyad", "serve", "--host", "0.0.0.0"]
