FROM python:3.11-slim-bookworm
RUN apt-get update && apt-get install -y --no-install-recommends \
        gcc g++ libgdal32 gdal-bin libgeos-c1v5 libproj25 binutils nodejs npm \
        libpango-1.0-0 libpangoft2-1.0-0 libharfbuzz-subset0 fonts-dejavu-core \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY . .
RUN pip install --no-cache-dir "Cython>=3,<4" "numpy>=1.26,<3" "setuptools>=77" wheel \
    && pip install --no-cache-dir --no-build-isolation -e . \
    && if [ -f frontend/package.json ]; then cd frontend && npm ci && npm run build; fi
EXPOSE 8000
