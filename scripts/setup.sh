#!/usr/bin/env bash
# One idempotent setup step for both quick-start commands: venv, pinned packages, flap_msgs
# built with cmake into the venv prefix, the three Python packages editable. Each stage is
# skipped when the stamp of its inputs is unchanged, so a second run takes about a second.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
VENV=$ROOT/.venv
mkdir -p build
PY=${PYTHON:-python3}

say() { printf 'setup: %s\n' "$*"; }
need() { command -v "$1" >/dev/null 2>&1 || { say "missing '$1': $2"; exit 1; }; }
stamp() { cat "$@" | sha256sum | cut -c1-16; }

need "$PY" 'install Python 3.11 or newer (Debian: apt-get install python3 python3-venv)'
"$PY" -c 'import sys; sys.exit(sys.version_info < (3, 11))' \
  || { say "Python >= 3.11 needed, found $("$PY" --version)"; exit 1; }
need cmake 'install cmake >= 3.16 (Debian: apt-get install cmake)'
need c++ 'install a C/C++ compiler (Debian: apt-get install build-essential)'
need cc 'install a C/C++ compiler (Debian: apt-get install build-essential)'

if [ ! -x "$VENV/bin/python" ]; then
  say "creating $VENV"
  "$PY" -m venv "$VENV" || { say 'venv failed: apt-get install python3-venv'; exit 1; }
fi

# numba compiles the simulator kernels into its on-disk cache (__pycache__ beside the sources);
# do it once here, after a core change, rather than in several node processes at once.
# numba checks only the source file of the function it cached, not the files it inlined from
# (kernel_physics.py, kernel_layout.py, vecmath.py), so after any core change the whole cache
# is dropped and rebuilt. The compile (one core, about a minute, as long as cmake) needs no
# ROS, so it starts as soon as the few packages flap_sim.core imports are in (from the same
# pins, imported from the source tree), and the other packages, the editable installs and
# cmake's flap_msgs follow beside it: none of them is needed by the compile or changes what it
# imports.
kernels=$(stamp src/flap_sim/flap_sim/core/*.py)
warm_pid=
s=$(stamp requirements.lock)
need_req=
[ "$(cat "$VENV/.flap-requirements" 2>/dev/null)" != "$s" ] && need_req=1
if [ -n "$need_req" ]; then
  say 'installing pinned packages (requirements.lock; about a minute the first time)'
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check --upgrade 'pip>=24'
fi
if [ "$(cat "$VENV/.flap-kernels" 2>/dev/null)" != "$kernels" ]; then
  # what flap_sim.core imports (and coverage, which numba imports when it is there)
  pins=$(grep -iE '^(numpy|numba|llvmlite|scipy|pyyaml|coverage)==' requirements.lock || true)
  if [ -n "$need_req" ] && [ -n "$pins" ]; then
    "$VENV/bin/python" -m pip install -q --disable-pip-version-check $pins
  fi
  say 'compiling the simulator kernels (numba; about a minute, then cached; log build/warmup.log)'
  find src/flap_sim/flap_sim/core -name '*.nbi' -delete -o -name '*.nbc' -delete
  PYTHONPATH="$ROOT/src/flap_sim${PYTHONPATH:+:$PYTHONPATH}" \
    "$VENV/bin/python" -m flap_sim.core.warmup >build/warmup.log 2>&1 &
  warm_pid=$!
  trap '[ -n "$warm_pid" ] && kill "$warm_pid" 2>/dev/null' EXIT
fi
if [ -n "$need_req" ]; then
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check -r requirements.lock
  echo "$s" > "$VENV/.flap-requirements"
fi

s=$(stamp src/*/setup.py src/*/setup.cfg)
if [ "$(cat "$VENV/.flap-packages" 2>/dev/null)" != "$s" ]; then
  say 'installing flap_sim, flap_optimizer, flap_controller, flap_pipeline (editable)'
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation \
    -e src/flap_sim -e src/flap_optimizer -e src/flap_controller -e src/flap_pipeline >build/pip-editable.log 2>&1 \
    || { tail -n 20 build/pip-editable.log; say "editable install failed"; exit 1; }
  echo "$s" > "$VENV/.flap-packages"
fi
msgs=src/flap_msgs
# every core, even beside the compile: since the compile takes about a minute, cmake is the
# longer path (docs/benchmarks.md, "Compile time")
jobs=$(nproc)
s=$(stamp $msgs/CMakeLists.txt $msgs/package.xml $(find $msgs/msg $msgs/srv $msgs/action -type f | sort))
if [ "$(cat "$VENV/.flap-msgs" 2>/dev/null)" != "$s" ]; then
  say 'building flap_msgs into the venv (cmake, about 30-60 s)'
  rm -rf build/flap_msgs
  log=build/flap_msgs.log
  mkdir -p build
  if ! { cmake -S $msgs -B build/flap_msgs -DCMAKE_PREFIX_PATH="$VENV" \
           -DPython3_EXECUTABLE="$VENV/bin/python" -DCMAKE_INSTALL_PREFIX="$VENV" \
           -DBUILD_TESTING=OFF -DCMAKE_BUILD_TYPE=Release \
         && cmake --build build/flap_msgs -j"$jobs" \
         && cmake --install build/flap_msgs; } >"$log" 2>&1; then
    tail -n 30 "$log"; say "flap_msgs build failed (full log: $log)"; exit 1
  fi
  echo "$s" > "$VENV/.flap-msgs"
fi

if [ -n "$warm_pid" ]; then
  wait "$warm_pid" || { tail -n 30 build/warmup.log; say 'kernel compile failed (full log: build/warmup.log)'; exit 1; }
  warm_pid=
  cat build/warmup.log
  echo "$kernels" > "$VENV/.flap-kernels"
fi
say "ready ($VENV)"
