#!/usr/bin/env bash
# The opt-in tier: dsreach-franka's fci backend against franka-sim (PyPI, MuJoCo), both inside
# one private network namespace (franka-sim binds all interfaces; `unshare -n` keeps it off
# every network but this namespace's loopback).
#
#   run.sh DSREACH_FRANKA_BINARY CONFIG OUT_DIR
#
# Needs `run-franka-sim-server` on PATH (or FRANKA_SIM_SERVER=path), root or unprivileged user
# namespaces (`unshare -rn`), and franka-sim's FR3 model: fetched from the MuJoCo Menagerie on
# first use, or FR3_MJCF / FRANKA_HAND_MJCF pointing at a local Menagerie checkout.
set -euo pipefail
binary=$1
config=$2
out=$3
server=${FRANKA_SIM_SERVER:-run-franka-sim-server}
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
