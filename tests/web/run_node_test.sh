#!/usr/bin/env bash
# run_node_test.sh NODE SCRIPT ARGS...: runs a web/tests script; 77 (skip) without web/node_modules.
set -euo pipefail
node=$1; script=$2; shift 2
web=$(cd "$(dirname "$script")/.." && pwd)
if [[ ! -d "$web/node_modules/playwright-core" || ! -d "$web/node_modules/three" ]]; then
  echo "SKIP: $web/node_modules is missing (scripts/install-deps.sh runs npm ci there)"
  exit 77
fi
cd "$web"
exec "$node" "$script" "$@"
