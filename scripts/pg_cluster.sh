#!/usr/bin/env bash
# A throwaway PostgreSQL cluster for the durability tests: `scripts/pg_cluster.sh start DIR PORT`
# creates and starts one in DIR (as the `postgres` user when run as root, as PostgreSQL refuses
# to run as root) listening on 127.0.0.1:PORT with trust authentication, and prints the
# environment the tests read; `scripts/pg_cluster.sh stop DIR` stops it.
set -euo pipefail
cmd=${1:?usage: pg_cluster.sh start DIR PORT | stop DIR}
dir=${2:?DIR}
bin=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -1)
[ -x "$bin/initdb" ] || { echo "PostgreSQL server binaries not found (apt-get install postgresql)" >&2; exit 1; }
as_pg() {
  if [ "$(id -u)" = 0 ]; then runuser -u postgres -- "$@"; else "$@"; fi
}
case $cmd in
  start)
    port=${3:?PORT}
    mkdir -p "$dir"
    [ "$(id -u)" = 0 ] && chown postgres "$dir"
    if [ ! -f "$dir/PG_VERSION" ]; then
      as_pg "$bin/initdb" -D "$dir" -A trust -U postgres >/dev/null
    fi
    as_pg "$bin/pg_ctl" -D "$dir" -l "$dir/server.log" -w \
      -o "-p $port -k $dir -c listen_addresses=127.0.0.1 -c fsync=on" start >/dev/null
    url="postgres://postgres@127.0.0.1:$port/postgres"
    echo "export GIMBALD_TEST_DATABASE_URL='$url'"
    if [ "$(id -u)" = 0 ]; then
      pre="runuser -u postgres --"
    else
      pre=""
    fi
    echo "export GIMBALD_TEST_PG_STOP='$pre $bin/pg_ctl -D $dir -m fast -w stop'"
    echo "export GIMBALD_TEST_PG_START='$pre $bin/pg_ctl -D $dir -l $dir/server.log -w -o \"-p $port -k $dir -c listen_addresses=127.0.0.1\" start'"
    ;;
  stop)
    as_pg "$bin/pg_ctl" -D "$dir" -m fast -w stop >/dev/null || true
    ;;
  *) echo "unknown command $cmd" >&2; exit 2 ;;
esac
