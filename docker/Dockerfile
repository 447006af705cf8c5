# Strata server + ingest image. Build from the repository root:
#   docker build -f docker/Dockerfile -t strata .
# Stage 1 installs the same Debian packages as a developer machine (scripts/setup)
# and builds; stage 2 is a slim Debian with only the binary and its shared libraries.
FROM debian:12 AS build
WORKDIR /src
COPY scripts/setup scripts/setup
RUN ./scripts/setup
COPY . .
RUN ./scripts/setup \
 && cmake --preset release -DSTRATA_BUILD_TESTS=OFF -DSTRATA_BUILD_BENCH=OFF \
 && cmake --build --preset release --target strata \
 && mkdir -p /opt/strata/bin /opt/strata/lib \
 && cp build/release/apps/strata /opt/strata/bin/ \
 && ldd build/release/apps/strata | awk '/=> \// {print $3}' \
    | grep -vE '/(libc|libm|libpthread|libdl|librt|ld-linux[^/]*)\.so' \
    | xargs -r -I{} cp -L {} /opt/strata/lib/ \
 && if [ -d clients/web/dist ]; then cp -r clients/web/dist /opt/strata/web; fi

FROM debian:12-slim AS runtime
RUN useradd --system --home /data strata && mkdir -p /data && chown strata /data
COPY --from=build /opt/strata /opt/strata
ENV LD_LIBRARY_PATH=/opt/strata/lib PATH=/opt/strata/bin:$PATH
USER strata
VOLUME /data
EXPOSE 8080
ENTRYPOINT ["strata"]
CMD ["--help"]
