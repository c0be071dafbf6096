#!/usr/bin/env bash
# Every benchmark behind docs/benchmarks.md, one after the other (run on an otherwise idle
# machine: these 2-core machines are noisy; each benchmark measures its ratios side by side).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh >/dev/null
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$(( (RANDOM % 101) + 1 ))}
export ROS_LOG_DIR=$PWD/build/ros_log
export FASTRTPS_DEFAULT_PROFILES_FILE=$PWD/src/flap_sim/config/fastdds_fast_discovery.xml
PY=.venv/bin/python
echo "== machine: $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)"
echo '== batch engine vs scalar reference (flap bench)'
.venv/bin/flap bench --cores 1
.venv/bin/flap bench --cores 2
echo '== step-by-step simulator (sim node physics)'
$PY src/flap_sim/benchmarks/bench_simulator.py --repeats 5
echo '== sim node: real-time factor, action throughput, memory'
$PY src/flap_sim/benchmarks/bench_sim_node.py --seconds 10 --memory-seconds 60
echo '== optimizer backends: ros vs local, 1 vs 2 instances, peak RSS at population 500'
$PY src/flap_optimizer/benchmarks/bench_backends.py --n 500   # the paper's population
$PY src/flap_optimizer/benchmarks/bench_backends.py --n 96 --rss-generations 1  # the demo's
if [ -f results/demo/calibration/model.yaml ]; then
  echo "== flights through the nodes: SingleThreadedExecutor vs EventsExecutor (make demo's model)"
  $PY src/flap_controller/benchmarks/bench_flights.py --repeats 2
else
  echo '== flights through the nodes: skipped (no results/demo/calibration/model.yaml: run make demo)'
fi
