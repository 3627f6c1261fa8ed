#!/usr/bin/env bash
# Installs (Debian packages) and starts the servers that the test suite uses:
# - PostgreSQL on 127.0.0.1:54329, trust auth, a throwaway cluster under /tmp (Optuna tests);
# - Chromium for the web-viewer browser test.
# The URL of the server is written to .services.env, which tests/conftest.py reads.
set -euo pipefail
cd "$(dirname "$0")/.."
need=()
ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1 || need+=(postgresql)
[ -x /usr/lib/chromium/chromium ] || need+=(chromium)
if [ ${#need[@]} -gt 0 ]; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
fi
BIN=$(dirname "$(ls /usr/lib/postgresql/*/bin/initdb | sort -V | tail -n 1)")
PGDATA=/tmp/swingctl-pg
PORT=54329
if ! "$BIN/pg_isready" -q -h 127.0.0.1 -p "$PORT"; then
  rm -rf "$PGDATA"
  install -d -o postgres -g postgres "$PGDATA"
  runuser -u postgres -- "$BIN/initdb" -D "$PGDATA" -A trust -U postgres >/dev/null
  runuser -u postgres -- "$BIN/pg_ctl" -D "$PGDATA" -l "$PGDATA/server.log" -w \
    -o "-c listen_addresses=127.0.0.1 -p $PORT -k $PGDATA -c max_connections=200" start >/dev/null
fi
echo "SWINGCTL_TEST_POSTGRES_URL=postgresql://postgres@127.0.0.1:$PORT/postgres" > .services.env
echo "services: PostgreSQL on 127.0.0.1:$PORT, chromium at /usr/lib/chromium/chromium"
