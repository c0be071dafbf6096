#!/usr/bin/env bash
# The main job, end to end through the ROS nodes: NSGA-II (both experiments, headless sim
# instances), innovization analysis, constant-speed and in-flight-change flights through the
# controller and simulator nodes (recorded to bags), then REPORT.md.
#   scripts/demo.sh            demo scale   -> results/demo
#   scripts/demo.sh --paper    the paper's full protocol -> results/paper (resumable: run again)
# A stage is skipped when its output is up to date (its stamp matches the hash of its inputs).
set -euo pipefail
cd "$(dirname "$0")/.."
MODE=demo
[ "${1:-}" = "--paper" ] && MODE=paper
OUT=${FLAP_OUT:-results/$MODE}
CONFIG=src/flap_optimizer/config/$MODE.yaml
FLAP=.venv/bin/flap
export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$(( (RANDOM % 101) + 1 ))}
export ROS_LOG_DIR=${ROS_LOG_DIR:-$PWD/build/ros_log}
export FASTRTPS_DEFAULT_PROFILES_FILE=${FASTRTPS_DEFAULT_PROFILES_FILE:-$PWD/src/flap_sim/config/fastdds_fast_discovery.xml}
SPEEDS=8,10,11,13,15,20,25
SCHEDULE=0:11,20:15,40:8,60:20,80:11
mkdir -p "$OUT"
start=$(date +%s)

stamp() { cat "$@" 2>/dev/null | sha256sum | cut -c1-16; }
fresh() { [ -f "$1/.stamp" ] && [ "$(cat "$1/.stamp")" = "$2" ]; }
mark() { echo "$2" > "$1/.stamp"; }
stage() { printf '\n=== [%s] %s (elapsed %ds)\n' "$MODE" "$*" "$(( $(date +%s) - start ))"; }

cat > "$OUT/pipeline.json" <<JSON
{"mode": "$MODE", "config": "$CONFIG", "speeds": "$SPEEDS", "schedule": "$SCHEDULE", "backend": "ros"}
JSON

# 1. optimization: resumable; `flap resume` continues an interrupted run directory
s=$(stamp "$CONFIG")
if fresh "$OUT/optimize" "$s"; then
  stage "optimization up to date ($OUT/optimize)"
else
  stage "optimization: NSGA-II, both experiments, ros backend ($CONFIG)"
  if [ -f "$OUT/optimize/experiment.json" ] && [ "$(cat "$OUT/optimize/.config" 2>/dev/null)" = "$s" ]; then
    $FLAP resume "$OUT/optimize"
  else
    rm -rf "$OUT/optimize"; mkdir -p "$OUT/optimize"; echo "$s" > "$OUT/optimize/.config"
    $FLAP optimize --config "$CONFIG" --out "$OUT/optimize" --backend ros
  fi
  mark "$OUT/optimize" "$s"
fi

# run_stage DIR STAMP DESCRIPTION COMMAND...: run COMMAND unless DIR's stamp equals STAMP
run_stage() {
  local dir=$1 s=$2 what=$3; shift 3
  if fresh "$dir" "$s"; then stage "$what: up to date"; return; fi
  stage "$what"
  rm -rf "$dir"  # no stale outputs (a recorder refuses an existing bag) from an older run
  mkdir -p "$dir"
  "$@"
  mark "$dir" "$s"
}
MODEL=$OUT/analysis/model.yaml

# 2. innovization
run_stage "$OUT/analysis" "$(stamp "$OUT/optimize/.stamp")" \
  "analysis: merged front, parameter models, model.yaml" \
  $FLAP analyze "$OUT/optimize" --out "$OUT/analysis"

# 2b. the paper's single-objective baseline at fixed speeds, same evaluations per front point
run_stage "$OUT/baseline" "$(stamp "$OUT/analysis/.stamp")" \
  "baseline: single-objective GA at fixed target speeds" \
  $FLAP baseline --targets "$SPEEDS" --front "$OUT/analysis" --out "$OUT/baseline"

# 2c. calibration: which speed the model's own gaits fly (batch engine, evaluation protocol);
#     the controller flies the calibrated model
run_stage "$OUT/calibration" "$(stamp "$OUT/analysis/.stamp")" \
  "calibration: the model's gaits flown at 81 speed arguments, inverse stored in model.yaml" \
  $FLAP calibrate "$OUT/analysis/model.yaml" --out "$OUT/calibration"
CALIBRATED=$OUT/calibration/model.yaml

# 3. constant-speed flights through the nodes: the calibrated model, and the uncalibrated one
#    (the paper's method) for comparison
run_stage "$OUT/fly" "$(stamp "$OUT/calibration/.stamp" <(echo "$SPEEDS"))" \
  "flights at $SPEEDS m/s, calibrated model (sim + controller + recorder nodes)" \
  $FLAP fly --model "$CALIBRATED" --speeds "$SPEEDS" --out "$OUT/fly"
run_stage "$OUT/fly_uncalibrated" "$(stamp "$OUT/analysis/.stamp" <(echo "$SPEEDS"))" \
  "flights at $SPEEDS m/s, uncalibrated model" \
  $FLAP fly --model "$MODEL" --speeds "$SPEEDS" --out "$OUT/fly_uncalibrated"

# 4. in-flight changes
run_stage "$OUT/transitions" "$(stamp "$OUT/calibration/.stamp" <(echo "$SCHEDULE"))" \
  "in-flight speed changes $SCHEDULE" \
  $FLAP fly --model "$CALIBRATED" --schedule "$SCHEDULE" --out "$OUT/transitions"

# 5. report
stage "report"
$FLAP report "$OUT"
printf '\n%s pipeline finished in %ds: %s/REPORT.md\n' "$MODE" "$(( $(date +%s) - start ))" "$OUT"
