#!/usr/bin/env bash
# The opt-in tier: dsreach-franka's fci backend against franka-sim (PyPI, MuJoCo), both inside
# one private network namespace (franka-sim binds all interfaces; `unshare -n` keeps it off
# every network but this namespace's loopback).
#
#   run.sh DSREACH_FRANKA_BINARY CONFIG OUT_DIR FR3_URDF
#
# Needs `run-franka-sim-server` on PATH (or FRANKA_SIM_SERVER=path), a Python with MuJoCo
# (`python3` on PATH, or FRANKA_SIM_PYTHON=path: the franka-sim venv's), and root or
# unprivileged user namespaces (`unshare -rn`). Offline: the FR3 model franka-sim loads is
# written here from FR3_URDF by fr3_mjcf.py into OUT_DIR and passed as FR3_MJCF (franka-sim
# would otherwise fetch the MuJoCo Menagerie from GitHub). No hand model is needed
# (--no-gripper), so FRANKA_HAND_MJCF is not set.
set -euo pipefail
binary=$1
config=$2
out=$3
urdf=$4
server=${FRANKA_SIM_SERVER:-run-franka-sim-server}
"${FRANKA_SIM_PYTHON:-python3}" "$(dirname "$0")/fr3_mjcf.py" "$urdf" "$out/fr3.xml"
export FR3_MJCF=$out/fr3.xml
userns=()
if [ "$(id -u)" != 0 ]; then userns=(-r); fi
exec unshare "${userns[@]}" -n bash -c '
    set -euo pipefail
    ip link set lo up
    "$1" --no-gripper --enforce-motion-limits --enforce-comm-constraints > "$3/franka-sim.log" 2>&1 &
    sim=$!
    trap "kill $sim 2>/dev/null || true" EXIT
    # Wait for the FCI command port.
    for _ in $(seq 1 300); do
        if (exec 3<>/dev/tcp/127.0.0.1/1337) 2>/dev/null; then break; fi
        if ! kill -0 $sim 2>/dev/null; then echo "franka-sim exited:"; tail -20 "$3/franka-sim.log"; exit 1; fi
        sleep 0.1
    done
    "$2" --config "$4" || {
        rc=$?
        echo "dsreach-franka exited with $rc; franka-sim log:"
        tail -20 "$3/franka-sim.log"
        exit $rc
    }
' run "$server" "$binary" "$out" "$config"
