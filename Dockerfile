# The centrifuge instructor console: `centrifuge serve` on port 8000, runs stored in /data.
#
# The container listens on all its interfaces, so the console insists on explicit tokens; give
# them in the environment (never in this file):
#   docker build -t centrifuge-console .
#   docker run -p 8000:8000 -v centrifuge-data:/data --ulimit rtprio=10 \
#     -e CENTRIFUGE_INSTRUCTOR_TOKEN=... -e CENTRIFUGE_OBSERVER_TOKEN=... centrifuge-console
# (--ulimit rtprio=10 lets the non-root console run its 5 ms loop at real-time priority.)
# Tokens: 16 to 256 characters from A-Z a-z 0-9 . _ ~ - (e.g. python3 -c "import secrets;
# print(secrets.token_urlsafe(24))").
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

RUN useradd --create-home --uid 10001 --shell /usr/sbin/nologin console \
    && mkdir /data \
    && chown console:console /data

WORKDIR /src
COPY pyproject.toml README.md ./
COPY core core
COPY app app
COPY static static
RUN pip install . \
    && rm -rf /src

USER console
WORKDIR /home/console
VOLUME ["/data"]
EXPOSE 8000
# /api/health answers 503 when the real-time loop has stopped; urlopen raises on it (exit 1).
HEALTHCHECK --interval=10s --timeout=3s --start-period=30s --retries=3 \
    CMD ["python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/health', timeout=2)"]
CMD ["centrifuge", "serve", "--host", "0.0.0.0", "--port", "8000", "--db", "/data/console.db"]
