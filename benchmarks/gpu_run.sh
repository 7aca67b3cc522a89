#!/usr/bin/env bash
# One prepared run on any CUDA machine with one or more GPUs: the device card, the throughput
# benchmark (3D, float32), the ensemble and one run sharded over 1, 2, 4, ... and all D GPUs
# (D from JAX), and the engine tests, each stage within its share of a time budget.
#
#   bash benchmarks/gpu_run.sh [OUT_DIR] [BUDGET_S]     # defaults: $OUT or ./gpu_out, 540
#
# Install: with a CUDA JAX already importable, jaxsph runs from this tree (PYTHONPATH, no
# install); packages it lacks come from WHEELS_DIR (a folder of wheels, for a machine without
# an index) when that is set, else from pip. Without a CUDA JAX, a venv with
# `pip install ".[cuda13]"` (or cuda12; needs an index). Everything lands in OUT_DIR: log.txt,
# device.txt, throughput_N*.txt, sharded_ensemble.json/.txt, sharded_run.json/.txt, tests.txt
# and summary.txt.
set -uo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/.." && pwd)"
cd "$ROOT" || exit 1

OUT_DIR="$(mkdir -p "${1:-${OUT:-gpu_out}}" && cd "${1:-${OUT:-gpu_out}}" && pwd)"
BUDGET_S="${2:-540}"
START=$(date +%s)
exec > >(tee -a "$OUT_DIR/log.txt") 2>&1
export PYTHONUNBUFFERED=1

left() { echo $((BUDGET_S - ($(date +%s) - START))); }
stamp() { echo "== [$(($(date +%s) - START)) s] $*"; }

# ---- install -------------------------------------------------------------------------------
stamp "install"
PY=python3
if $PY -c "import jax, sys; sys.exit(jax.default_backend() != 'gpu')" 2>/dev/null; then
  echo "a CUDA JAX is already installed: $($PY -c 'import jax; print(jax.__version__)')"
  export PYTHONPATH="$ROOT${PYTHONPATH:+:$PYTHONPATH}"  # jaxsph from the tree
  if ! $PY -c "import jaxsph" 2>/dev/null; then
    SITE="$(mktemp -d)"
    if [[ -n "${WHEELS_DIR:-}" ]]; then
      $PY -m pip install -q --no-index --no-deps --target "$SITE" "$WHEELS_DIR"/*.whl || exit 1
    else
      # the project's and the tests' requirements except JAX itself (keep the CUDA one)
      REQS=$($PY benchmarks/requirements_without_jax.py)
      $PY -m pip install -q --target "$SITE" $REQS || exit 1
    fi
    export PYTHONPATH="$PYTHONPATH:$SITE"
  fi
else
  $PY -m venv "$OUT_DIR/venv" && . "$OUT_DIR/venv/bin/activate" && PY=python
  $PY -m pip install -q ".[cuda13,test]" || $PY -m pip install -q ".[cuda12,test]" || exit 1
fi
$PY -c "import jaxsph" || { echo "jaxsph does not import: missing packages"; exit 1; }
D=$($PY -c "import jax; print(jax.device_count())")
[[ "$($PY -c 'import jax; print(jax.default_backend())')" == "gpu" ]] || {
  echo "no GPU backend"; exit 1; }

# ---- device --------------------------------------------------------------------------------
stamp "device ($D GPUs)"
{
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv 2>&1
  $PY -c "import jax; print(jax.__version__, [d.device_kind for d in jax.devices()])"
} | tee "$OUT_DIR/device.txt"

# ---- throughput (3D float32, one GPU): N = 2e4, 1e5, 1e6 -----------------------------------
for SIDE in 27 46 100; do
  LIMIT=$(($(left) * 2 / 5))  # leave the later stages their share
  if ((LIMIT < 30)); then stamp "skip throughput n_side $SIDE (budget)"; continue; fi
  stamp "throughput n_side $SIDE (limit ${LIMIT} s)"
  timeout "$LIMIT" $PY benchmarks/step_throughput.py --n-side "$SIDE" --steps 200 \
    > "$OUT_DIR/throughput_N$SIDE.txt" 2>&1
  echo "rc $?"
  cat "$OUT_DIR/throughput_N$SIDE.txt"
done

# ---- the ensemble sharded over 1, 2, 4, ..., D GPUs ---------------------------------------
COUNTS=""
for ((k = 1; k < D; k *= 2)); do COUNTS="$COUNTS $k"; done
COUNTS="$COUNTS $D"
MEMBERS=$((D > 8 ? D : 8))
LIMIT=$(($(left) / 2))
stamp "sharded ensemble over D in {$COUNTS}, $MEMBERS members (limit ${LIMIT} s)"
timeout "$LIMIT" $PY benchmarks/sharded_ensemble.py --devices $COUNTS --members "$MEMBERS" \
  --dim 3 --n-side 20 --dtype float32 --steps 100 --json "$OUT_DIR/sharded_ensemble.json" \
  > "$OUT_DIR/sharded_ensemble.txt" 2>&1
echo "rc $?"
cat "$OUT_DIR/sharded_ensemble.txt"

# ---- one run sharded over the same device counts (3D, N = 64^3, float32) ------------------
LIMIT=$(($(left) / 2))
stamp "sharded run over D in {$COUNTS} (limit ${LIMIT} s)"
timeout "$LIMIT" $PY benchmarks/sharded_run.py --devices $COUNTS --dim 3 --n-side 64 \
  --steps 20 --json "$OUT_DIR/sharded_run.json" > "$OUT_DIR/sharded_run.txt" 2>&1
echo "rc $?"
cat "$OUT_DIR/sharded_run.txt"

# ---- tests (CPU: forced host devices, the CUDA lowering, the ensemble engine) -------------
LIMIT=$(($(left) - 10))
stamp "tests (limit ${LIMIT} s)"
if ((LIMIT > 30)); then
  timeout "$LIMIT" $PY -m pytest -q tests/test_ensemble.py \
    tests/test_overflow.py tests/test_sharded.py tests/test_cuda_lowering.py \
    > "$OUT_DIR/tests.txt" 2>&1
  echo "rc $?"
  tail -n 5 "$OUT_DIR/tests.txt"
fi

# ---- summary -------------------------------------------------------------------------------
stamp "summary"
{
  cat "$OUT_DIR/device.txt"
  for SIDE in 27 46 100; do
    f="$OUT_DIR/throughput_N$SIDE.txt"
    [[ -f "$f" ]] && grep -E "particles |particle-steps/s|peak" "$f"
  done
  grep -E "^D = " "$OUT_DIR/sharded_ensemble.txt"
  [[ -f "$OUT_DIR/sharded_run.txt" ]] && grep -E "^D = " "$OUT_DIR/sharded_run.txt"
  [[ -f "$OUT_DIR/tests.txt" ]] && tail -n 1 "$OUT_DIR/tests.txt"
} > "$OUT_DIR/summary.txt"
cat "$OUT_DIR/summary.txt"
