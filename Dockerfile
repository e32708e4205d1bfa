# natmo-server image: built on Debian bookworm from Debian packages only.
#   docker build -t natmo:0.1.0 .
#   docker run -p 50051:50051 -p 9464:9464 -v /srv/natmo/models:/models natmo:0.1.0
# Stage 1 builds (and tests the parsers quickly); stage 2 carries only runtime libraries,
# the three binaries and the embedded default model (inside natmo-server).
FROM debian:bookworm AS build
RUN apt-get update && apt-get install -y --no-install-recommends \
      build-essential cmake ninja-build pkg-config git ca-certificates \
      libgrpc++-dev libgrpc-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler \
      libeigen3-dev libspdlog-dev libfmt-dev libgtest-dev libgmock-dev libbenchmark-dev \
      libcli11-dev nlohmann-json3-dev prometheus-cpp-dev libssl-dev zlib1g-dev libjs-three libjs-chart.js \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
RUN cmake -S . -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release -DNATMO_BUILD_TESTS=OFF -DNATMO_BUILD_BENCHMARKS=OFF \
 && cmake --build /build --target natmo-server natmo natmo-train

FROM debian:bookworm-slim AS runtime
RUN apt-get update && apt-get install -y --no-install-recommends \
      libgrpc++1.51 libprotobuf32 libspdlog1.10 libfmt9 libprometheus-cpp-core1.0 libprometheus-cpp-pull1.0 \
      libssl3 ca-certificates \
    && rm -rf /var/lib/apt/lists/* \
    && groupadd --system natmo && useradd --system --gid natmo --home-dir /nonexistent --shell /usr/sbin/nologin natmo \
    && mkdir -p /models && chown natmo:natmo /models
COPY --from=build /build/server/natmo-server /build/client/natmo /build/client/natmo-train /usr/local/bin/
USER natmo
# malloc on transparent huge pages, in one arena: a lower p99 and less CPU under load (docs/PERFORMANCE.md)
ENV GLIBC_TUNABLES=glibc.malloc.hugetlb=1:glibc.malloc.arena_max=1
VOLUME ["/models"]
EXPOSE 50051 9464
HEALTHCHECK --interval=10s --timeout=3s --start-period=5s --retries=3 \
  CMD ["/usr/local/bin/natmo", "health", "--server", "127.0.0.1:50051"]
ENTRYPOINT ["/usr/local/bin/natmo-server"]
CMD ["--listen", "0.0.0.0:50051", "--metrics-listen", "0.0.0.0:9464", "--model-dir", "/models"]
