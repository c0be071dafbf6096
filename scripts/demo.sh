#!/usr/bin/env bash
# The main job, end to end through the ROS nodes: a probe for gait families (demo only), NSGA-II
# (both experiments, headless sim instances), continuation of both ends of the front until no
# level gait is found, innovization (branches found and fitted by the analysis itself), the
# single-objective baseline and an independent check of the front, constant-speed and
# in-flight-change flights through the controller and simulator nodes (recorded to bags), open
# and closed loop, the memory effect (constant speed from three starts, in process), then REPORT.md.
#   scripts/demo.sh            demo scale   -> results/demo
#   scripts/demo.sh --paper    the paper's full protocol -> results/paper (resumable: run again)
# A stage is skipped when its output is up to date (its stamp matches the hash of its inputs).
set -euo pipefail
cd "$(dirname "$0")/.."
MODE=demo
[ "${1:-}" = "--paper" ] && MODE=paper
OUT=${FLAP_OUT:-results/$MODE}
CONFIG=src/flap_optimizer/config/$MODE.yaml
FLAP=${FLAP:-.venv/bin/flap}  # overridable for tests/test_demo_script.py
export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
# free_domains N: N consecutive ROS domains that no running process uses
# (flap_sim.orchestrator.pick_domains), else N consecutive ones at random
free_domains() {
  .venv/bin/python -c "from flap_sim.orchestrator import pick_domains; print(*pick_domains($1))" \
    2>/dev/null || { local d=$(( RANDOM % (102 - $1) + 1 )); seq -s ' ' "$d" $(( d + $1 - 1 )); }
}
ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$(free_domains 1)}
export ROS_DOMAIN_ID
export ROS_LOG_DIR=${ROS_LOG_DIR:-$PWD/build/ros_log}
export FASTRTPS_DEFAULT_PROFILES_FILE=${FASTRTPS_DEFAULT_PROFILES_FILE:-$PWD/src/flap_sim/config/fastdds_fast_discovery.xml}
SPEEDS=8,10,11,13,15,20,25
CHECK_SPEEDS=10,13,20
SEED=20090615
SCHEDULE=0:11,20:15,40:8,60:20,80:11
mkdir -p "$OUT"
start=$(date +%s)

# stamp FILE...: hash of the files' contents; a missing file (an optional input: the paper mode has no
# families stage) hashes as empty instead of failing the pipeline under pipefail
stamp() { { cat "$@" 2>/dev/null || true; } | sha256sum | cut -c1-16; }
fresh() { [ -f "$1/.stamp" ] && [ "$(cat "$1/.stamp")" = "$2" ]; }
mark() { echo "$2" > "$1/.stamp"; }
stage() { printf '\n=== [%s] %s (elapsed %ds)\n' "$MODE" "$*" "$(( $(date +%s) - start ))"; }

cat > "$OUT/pipeline.json" <<JSON
{"mode": "$MODE", "config": "$CONFIG", "speeds": "$SPEEDS", "schedule": "$SCHEDULE", "backend": "ros"}
JSON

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

# 0. gait families (demo): a seeded probe of strata of the design box; its level and nearly level
#    gaits open the initial population of a second min_speed run (the left arm's slow family is
#    out of reach otherwise), beside the min_speed run from the ordinary start, which holds the
#    cruise family's slow end and the bottom of the U (a run opened by both converges onto the
#    slow family and loses them; max_speed, whose arm the start's family holds, would only
#    converge early onto the seeds). The paper's protocol starts at random.
SEEDING=()
if [ "$MODE" = demo ]; then
  run_stage "$OUT/families" "$(stamp <(echo "families 3000 $SEED"))" \
    "gait families: Latin-hypercube probes of three strata of the design box" \
    $FLAP families --samples 3000 --seed "$SEED" --out "$OUT/families"
  SEEDING=(--seed-gaits "$OUT/families/families.csv" --seed-experiments min_speed
           --seed-mode extra_run)
fi

# 1. optimization: resumable; `flap resume` continues an interrupted run directory. The paper
#    mode's six runs are published (compact: fronts, hypervolume, run.json, evaluation counts)
#    in docs/results/paper, which the later stages read, so a clone without results/ (results/
#    is not kept in git) runs them from the published runs
PUBLISHED=${FLAP_PUBLISHED:-docs/results/paper}
s=$(stamp "$CONFIG" "$OUT/families/.stamp")
# how the seeds enter is an input too (the paper mode has none: its stamp stays as it was)
if [ ${#SEEDING[@]} -gt 0 ]; then s=$(stamp "$CONFIG" "$OUT/families/.stamp" <(echo "${SEEDING[@]}")); fi
if [ "$MODE" = paper ] && [ ! -d "$OUT/optimize" ] && \
   [ "$(find "$PUBLISHED" -mindepth 3 -maxdepth 3 -name evaluations.json 2>/dev/null | wc -l)" -ge 6 ]; then
  stage "optimization: the six runs published in $PUBLISHED (no $OUT/optimize here)"
elif fresh "$OUT/optimize" "$s"; then
  stage "optimization up to date ($OUT/optimize)"
else
  stage "optimization: NSGA-II, both experiments, ros backend ($CONFIG)"
  if [ -f "$OUT/optimize/experiment.json" ] && [ "$(cat "$OUT/optimize/.config" 2>/dev/null)" = "$s" ]; then
    $FLAP resume "$OUT/optimize"
  else
    rm -rf "$OUT/optimize"; mkdir -p "$OUT/optimize"; echo "$s" > "$OUT/optimize/.config"
    $FLAP optimize --config "$CONFIG" --out "$OUT/optimize" --backend ros "${SEEDING[@]}"
  fi
  mark "$OUT/optimize" "$s"
fi
RUNS=$OUT/optimize
if [ "$MODE" = paper ]; then
  if [ -d "$OUT/optimize" ]; then $FLAP publish "$OUT/optimize" --to "$PUBLISHED"; fi
  RUNS=$PUBLISHED
fi
RUNS_STAMP=$(stamp "$RUNS"/*/run*/front.csv "$RUNS"/*/run*/run.json)

MODEL=$OUT/analysis/model.yaml

# 2. continuation: the front is split into branches (gait families) and each end of each branch
#    is walked outwards in 0.5 m/s steps, a minimum-power search per target started from that
#    branch's gaits, until a target has no level gait even after three halvings of the step (the
#    airspeed guards, 3 and 40 m/s, bound the walk), or its gait lies inside the U (another
#    family flies that speed cheaper)
run_stage "$OUT/extend" "$RUNS_STAMP" \
  "continuation: both ends of the front walked until no level gait is found" \
  $FLAP extend "$RUNS" --branch-ends --low 3 --high 40 --step 0.5 --refine 3 --evaluations 960 \
    --population 48 --seed "$SEED" --out "$OUT/extend"

# 3. innovization: merged front, branches (gait families) found and fitted, model.yaml (one fit,
#    or one per branch where the flight check shows one fit does not fly them all)
run_stage "$OUT/analysis" "$(stamp "$OUT/extend/.stamp")" \
  "analysis: merged front, branches, parameter models, model.yaml" \
  $FLAP analyze "$RUNS" "$OUT/extend" --out "$OUT/analysis"

# 3b. the paper's single-objective baseline at fixed speeds: the evaluations NSGA-II spent, shared
#     by the targets. The paper's protocol spent 3 million, which shared would be another 5 h
#     here; its baseline gets a fixed 12,000 per target instead, and the report gives the count
if [ "$MODE" = paper ]; then BASELINE_BUDGET=(--evaluations 12000); else BASELINE_BUDGET=(); fi
run_stage "$OUT/baseline" "$(stamp "$OUT/analysis/.stamp" <(echo "${BASELINE_BUDGET[@]}"))" \
  "baseline: single-objective GA at fixed target speeds ${BASELINE_BUDGET[*]:-(the evaluations NSGA-II spent, shared)}" \
  $FLAP baseline --targets "$SPEEDS" --front "$OUT/analysis" "${BASELINE_BUDGET[@]}" --out "$OUT/baseline"

# 3c. front check: longer independent minimum-power searches at a few speeds, against the front
run_stage "$OUT/front_check" "$(stamp "$OUT/analysis/.stamp" <(echo "$CHECK_SPEEDS"))" \
  "front check: independent fixed-speed searches at $CHECK_SPEEDS m/s" \
  $FLAP baseline --targets "$CHECK_SPEEDS" --evaluations 6000 --population 96 --seeded \
    --front "$OUT/analysis" --out "$OUT/front_check"

# 3d. calibration: which speed the model's own gaits fly (batch engine, evaluation protocol);
#     the controller flies the calibrated model
run_stage "$OUT/calibration" "$(stamp "$OUT/analysis/.stamp" "$OUT/analysis/model.yaml")" \
  "calibration: the model's gaits flown at 81 speed arguments, inverse stored in model.yaml" \
  $FLAP calibrate "$OUT/analysis/model.yaml" --out "$OUT/calibration"
CALIBRATED=$OUT/calibration/model.yaml

# 4. constant-speed flights through the nodes: the calibrated model, the uncalibrated one (the
#    paper's method) and the closed loop; four flights at a time (a lockstep flight waits on its
#    nodes' round trips: three took 8-12 % less wall time than two, four 15 % less than three,
#    with the same tables, since a flight no longer depends on the load; docs/benchmarks.md
#    "Flights in parallel")
FLY_JOBS=4
run_stage "$OUT/fly" "$(stamp "$OUT/calibration/.stamp" <(echo "$SPEEDS"))" \
  "flights at $SPEEDS m/s, calibrated model (sim + controller + recorder nodes)" \
  $FLAP fly --model "$CALIBRATED" --speeds "$SPEEDS" --jobs $FLY_JOBS --out "$OUT/fly"
run_stage "$OUT/fly_uncalibrated" "$(stamp "$OUT/analysis/.stamp" "$OUT/analysis/model.yaml" <(echo "$SPEEDS"))" \
  "flights at $SPEEDS m/s, uncalibrated model" \
  $FLAP fly --model "$MODEL" --speeds "$SPEEDS" --jobs $FLY_JOBS --out "$OUT/fly_uncalibrated"
run_stage "$OUT/fly_closed" "$(stamp "$OUT/calibration/.stamp" <(echo "$SPEEDS closed 60"))" \
  "flights at $SPEEDS m/s, closed loop" \
  $FLAP fly --model "$CALIBRATED" --speeds "$SPEEDS" --closed-loop --jobs $FLY_JOBS \
    --out "$OUT/fly_closed"

# 5. in-flight changes, open and closed loop, and 5b. the memory effect: constant speed at
#    10-20 m/s from level starts at 8, 11 and 16 m/s, in process (batch engine open loop, the
#    phugoid loop on the step simulator closed loop). The three run side by side, each with its
#    output in $OUT/<stage>.log shown when all are done (a schedule's flight waits on its nodes'
#    starts and stops for about 40 % of its wall time; its bag is the same under load, since
#    it flies in lockstep). The two schedules fly in two domains picked at once: two `flap fly`
#    picking their own at the same moment could take the same one
read -r D_OPEN D_CLOSED < <(free_domains 2)
memory_stages() {
  run_stage "$OUT/memory" "$(stamp "$OUT/calibration/.stamp" <(echo memory))" \
    "memory effect: constant speed from 8, 11 and 16 m/s starts, open loop" \
    $FLAP memory --model "$CALIBRATED" --out "$OUT/memory"
  run_stage "$OUT/memory_closed" "$(stamp "$OUT/calibration/.stamp" <(echo memory closed))" \
    "memory effect: the same, closed loop" \
    $FLAP memory --model "$CALIBRATED" --closed-loop --jobs 2 --out "$OUT/memory_closed"
}
BG=(); LOGS=()
side_by_side() { local log=$1; shift; "$@" >"$log" 2>&1 & BG+=($!); LOGS+=("$log"); }
stage "side by side: in-flight speed changes open and closed loop, the memory effect"
side_by_side "$OUT/transitions.log" run_stage "$OUT/transitions" \
  "$(stamp "$OUT/calibration/.stamp" <(echo "$SCHEDULE"))" \
  "in-flight speed changes $SCHEDULE" \
  $FLAP fly --model "$CALIBRATED" --schedule "$SCHEDULE" --domain-id "$D_OPEN" \
    --out "$OUT/transitions"
side_by_side "$OUT/transitions_closed.log" run_stage "$OUT/transitions_closed" \
  "$(stamp "$OUT/calibration/.stamp" <(echo "$SCHEDULE closed"))" \
  "in-flight speed changes $SCHEDULE, closed loop" \
  $FLAP fly --model "$CALIBRATED" --schedule "$SCHEDULE" --closed-loop --domain-id "$D_CLOSED" \
    --out "$OUT/transitions_closed"
side_by_side "$OUT/memory.log" memory_stages
failed=0
for i in "${!BG[@]}"; do
  wait "${BG[$i]}" || failed=1
  cat "${LOGS[$i]}"
done
[ $failed = 0 ] || { echo "a stage above failed (its log: ${LOGS[*]})" >&2; exit 1; }

# 6. report
stage "report"
echo "{\"wall_s\": $(( $(date +%s) - start ))}" > "$OUT/wall.json"
$FLAP report "$OUT"
if [ "$MODE" = paper ]; then
  $FLAP report "$OUT" --published "$PUBLISHED" --demo results/demo --out "$PUBLISHED/REPORT.md"
fi
printf '\n%s pipeline finished in %ds: %s/REPORT.md\n' "$MODE" "$(( $(date +%s) - start ))" "$OUT"
