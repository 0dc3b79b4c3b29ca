#!/usr/bin/env bash
# The Node.js packages of the Foxglove live-view test (tests/foxglove_client:
# Foxglove's own client libraries, @foxglove/ws-protocol,
# @foxglove/rosmsg2-serialization and @foxglove/rosmsg, with ws), installed
# exactly as package-lock.json pins them (`npm ci`).
#
# Idempotent: a stamp file with the lockfile's hash makes a second run return
# at once. Re-run with --force to reinstall.
#
# Usage: scripts/setup_node.sh [--force]
# Needs: Node.js >= 20 and npm on PATH.
set -euo pipefail

repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
client="$repo_root/tests/foxglove_client"
stamp="$client/node_modules/.haltere-npm-ci-ok"

for tool in node npm; do
    if ! command -v "$tool" >/dev/null 2>&1; then
        echo "setup_node.sh: $tool not found; install Node.js >= 20 (with npm)" >&2
        exit 1
    fi
done
major="$(node -p 'process.versions.node.split(".")[0]')"
if [ "$major" -lt 20 ]; then
    echo "setup_node.sh: Node.js $(node --version) is too old; the client needs >= 20" >&2
    exit 1
fi

wanted="$(sha256sum "$client/package-lock.json" | cut -d' ' -f1)"
if [[ "${1:-}" != "--force" && -f "$stamp" && "$(cat "$stamp")" == "$wanted" ]]; then
    exit 0
fi

echo "setup_node.sh: npm ci in tests/foxglove_client" >&2
(cd "$client" && npm ci --no-audit --no-fund --loglevel=error)
echo "$wanted" >"$stamp"
