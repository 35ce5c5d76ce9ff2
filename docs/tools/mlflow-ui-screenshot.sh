#!/usr/bin/env bash
# Screenshot the MLflow runs table of one experiment, as a reader's browser shows it.
#
#   screenshot.sh STORE EXPERIMENT OUT.png [expand]
#
#   STORE       an MLflow SQLite file (e.g. ./mlflow.db); artifacts are taken from
#               ./mlartifacts beside it. The store is only read.
#   EXPERIMENT  experiment name (agile-wam-quickstart) or numeric id (1)
#   OUT.png     where the screenshot goes
#   expand      optional: also click the "+" beside the first parent run (the sweep) so its
#               trials show; needs cdp.py beside this script (python + aiohttp)
#
# Environment: PORT (default 5077), MLFLOW (default: mlflow on PATH, else .venv/bin/mlflow),
# PYTHON (default: python beside $MLFLOW), CHROMIUM (default: chromium),
# SIZE (default 1600,1000).
# The server listens on 127.0.0.1 only and is stopped on exit.
set -euo pipefail

if [[ $# -lt 3 ]]; then
  sed -n '2,18p' "$0"
  exit 2
fi
store=$(realpath "$1")
experiment=$2
out=$3
expand=${4:-}
port=${PORT:-5077}
size=${SIZE:-1600,1000}
chromium=${CHROMIUM:-chromium}
here=$(cd "$(dirname "$0")" && pwd)
mlflow_bin=${MLFLOW:-$(command -v mlflow || echo .venv/bin/mlflow)}
python_bin=${PYTHON:-$(dirname "$mlflow_bin")/python}

[[ -f $store ]] || { echo "no store: $store" >&2; exit 1; }
command -v "$chromium" >/dev/null || { echo "no $chromium (apt-get install -y chromium)" >&2; exit 1; }

# experiment name -> id (an id is used as given)
if [[ $experiment =~ ^[0-9]+$ ]]; then
  exp_id=$experiment
else
  exp_id=$("$python_bin" - "$store" "$experiment" <<'EOF'
import sys
from mlflow import MlflowClient
e = MlflowClient(f"sqlite:///{sys.argv[1]}").get_experiment_by_name(sys.argv[2])
if e is None:
    sys.exit(f"no experiment named {sys.argv[2]!r}")
print(e.experiment_id)
EOF
)
fi

log=$(mktemp /tmp/mlflow-shot.XXXXXX.log)
setsid "$mlflow_bin" server --host 127.0.0.1 --port "$port" \
  --backend-store-uri "sqlite:///$store" \
  --default-artifact-root "$(dirname "$store")/mlartifacts" >"$log" 2>&1 &
server=$!
profile=$(mktemp -d /tmp/mlflow-shot-chrome.XXXXXX)
cleanup() {
  kill -TERM -- "-$server" 2>/dev/null || true
  wait "$server" 2>/dev/null || true
  rm -rf "$profile" "$log"
}
trap cleanup EXIT

for _ in $(seq 60); do
  curl -sf "http://127.0.0.1:$port/health" >/dev/null && break
  kill -0 "$server" 2>/dev/null || { cat "$log" >&2; exit 1; }
  sleep 1
done
curl -sf "http://127.0.0.1:$port/health" >/dev/null || { echo "server did not start" >&2; cat "$log" >&2; exit 1; }

url="http://127.0.0.1:$port/#/experiments/$exp_id/runs"
echo "$url"
if [[ $expand == expand ]]; then
  "$python_bin" "$here/cdp.py" "$url" "${out%.png}" wait:6 \
    'clicksel:button[data-component-id$="runnamecellrenderer.tsx_46"]' wait:2 shot:tmp >/dev/null
  mv "${out%.png}-tmp.png" "$out"
else
  timeout 120 "$chromium" --headless=new --no-sandbox --disable-gpu --hide-scrollbars \
    --user-data-dir="$profile" --window-size="$size" --virtual-time-budget=15000 \
    --screenshot="$out" "$url" >/dev/null 2>&1
fi
echo "wrote $out"
