#!/usr/bin/env bash
# Installs every Debian package tetrapacs needs to build, run, test and benchmark.
# Idempotent; run as root on Debian 12. `make deps` calls it; `make run` and `make test`
# call it when a package is missing (see deploy/deps.stamp logic in the Makefile).
set -euo pipefail

# Build: compiler toolchain and the libraries the project links.
BUILD_PKGS=(
  build-essential pkg-config
  libdcmtk-dev            # DICOM network and dataset (server listener, worker reader)
  libopenjp2-7-dev        # JPEG 2000 decoding in the worker
  libmicrohttpd-dev       # HTTP / REST API
  libsqlite3-dev          # the index
  libcjson-dev            # config, job specs, API bodies
  libuv1-dev              # the server's event loop
  zlib1g-dev              # NIfTI .gz and VTU compression
  libcmocka-dev           # unit tests
  libssl-dev              # libssl/libcrypto on the server's link line (DCMTK's TLS module needs them)
  libxxhash-dev           # XXH3-128 content hash of stored instances (server, header-only)
)
# Run and test: real peers the suite drives on loopback.
TEST_PKGS=(
  dcmtk                   # storescu, echoscu, storescp, dcmdump
  orthanc                 # a real PACS pushing to tetrapacs, and a benchmark peer
  curl
  libgdcm-tools           # gdcmconv --raw: independent JPEG 2000 decode
  dcm2niix                # reference converter (volume checks and benchmark)
  tetgen                  # reference mesher (benchmark)
  wrk                     # HTTP load generator (bench-service: 16 concurrent mesh downloads)
  nginx                   # the file-serving peer of bench-service (started with its own config in a temp dir)
  python3 python3-vtk9 python3-nibabel python3-meshio python3-numpy
  sqlite3
  xxhash python3-xxhash   # xxhsum -H2 / xxhash.xxh3_128: the tests check the indexed content hashes
  python3-yaml python3-jsonschema  # api_contract: reads proto/openapi.yaml, validates the API's JSON against its schemas
  python3-prometheus-client openssl  # api_metrics: the exposition format's parser; api_tls: a throwaway CA and certificate
  clang libclang-rt-14-dev  # libFuzzer, sanitizers
  valgrind
  procps psmisc iproute2 util-linux time
  nodejs                  # the web viewer's bundle (esbuild, three, nifti-reader-js: viewer/package-lock.json)
  chromium                # viewer_browser: the viewer in a real browser (playwright-core drives /usr/bin/chromium)
)

# The viewer's npm packages, exactly as viewer/package-lock.json pins them, when node_modules is
# missing or older than the lockfile (make bundles them; nothing is fetched at run time).
viewer_deps() {
  local dir
  dir="$(cd "$(dirname "$0")/.." && pwd)/viewer"
  command -v npm > /dev/null || return 0
  if [ ! -d "$dir/node_modules" ] || [ "$dir/package-lock.json" -nt "$dir/node_modules" ]; then
    echo "install-deps: npm ci in $dir"
    (cd "$dir" && npm ci --no-audit --no-fund && touch node_modules)
  fi
}

need=()
for p in "${BUILD_PKGS[@]}" "${TEST_PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || need+=("$p")
done
# Debian's npm package, unless an npm is there already (NodeSource's nodejs has its own and
# conflicts with Debian's)
command -v npm > /dev/null || need+=(npm)
if [ ${#need[@]} -eq 0 ]; then
  echo "install-deps: all packages present"
  viewer_deps
  exit 0
fi
if [ "$(id -u)" -ne 0 ]; then
  echo "install-deps: missing packages: ${need[*]}; run as root: sudo $0" >&2
  exit 1
fi
echo "install-deps: installing ${need[*]}"
export DEBIAN_FRONTEND=noninteractive
apt-get update -q
# Orthanc's package starts a system service on install; the tests start their own instance.
# policy-rc.d keeps apt from starting daemons (removed again on exit).
prc=/usr/sbin/policy-rc.d
created_prc=0
if [ ! -e "$prc" ]; then printf '#!/bin/sh\nexit 101\n' > "$prc"; chmod +x "$prc"; created_prc=1; fi
trap '[ "$created_prc" = 1 ] && rm -f "$prc"' EXIT
apt-get install -y -q --no-install-recommends "${need[@]}"
viewer_deps
echo "install-deps: done"
