FROM python:3.11-slim
WORKDIR /app
COPY pyproject.toml README.md ./
COPY topology topology
COPY agents agents
COPY coordinator coordinator
COPY recorder recorder
COPY bus bus
RUN pip install --no-cache-dir .
ENTRYPOINT []
