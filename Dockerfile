# Image for the web and worker services of docker-compose.yml (not built in this repository's CI:
# there is no Docker engine there; a test checks the compose file instead).
FROM python:3.11-slim
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1
RUN apt-get update && apt-get install -y --no-install-recommends nodejs npm && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY package.json package-lock.json ./
RUN npm ci --no-audit --no-fund
COPY . .
# Point PIP_EXTRA_INDEX_URL at PyTorch's CPU wheel index to avoid the much larger CUDA build.
# constraints.txt holds the exact versions CI ran (`make lock` refreshes it).
ARG PIP_EXTRA_INDEX_URL=
RUN pip install --no-cache-dir -c constraints.txt --upgrade pip \
 && pip install --no-cache-dir -c constraints.txt -e .
RUN SANE_PROFILE=development python manage.py collectstatic --noinput
EXPOSE 8000
CMD ["gunicorn", "sane_platform.wsgi:application", "--bind", "0.0.0.0:8000", "--workers", "3"]
