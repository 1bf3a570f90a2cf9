FROM python:3.11-slim
WORKDIR /app
COPY pyproject.toml README.md ./
COPY topology topology
COPY bus bus
COPY faults faults
COPY security security
COPY agents agents
COPY figures figures
COPY recorder recorder
COPY coordinator coordinator
COPY api api
COPY cli cli
COPY etswarm etswarm
RUN pip install --no-cache-dir .
ENTRYPOINT []
