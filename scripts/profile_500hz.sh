#!/usr/bin/env bash
# A sampling profile (py-spy) of `imuedge run` at 500 Hz: the firmware node streams a simulated flight over
# slcan on a pty in real time (core 0), the runtime runs it (core 1) under `py-spy record`. Writes
# docs/profile_500hz_top.txt (where the samples fall, by function: self and inclusive) and the run's summary.
#   scripts/profile_500hz.sh [MINUTES]        # needs the dev extra (py-spy) and ptrace rights (root, or
#                                             # kernel.yama.ptrace_scope=0 for a child process)
set -euo pipefail
cd "$(dirname "$0")/.."
minutes="${1:-2}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cat > "$work/runtime.yaml" <<YAML
model: models/dpi_lstm_stateful_sim_uav/onnx
source: {transport: can, can: {interface: slcan, channel: $work/slcan, options: {sleep_after_open: 0, tty_baudrate: 3000000}}}
stop: {idle_exit_s: 3.0}
YAML
taskset -c 0 .venv/bin/imuedge sim stream --preset uav --minutes "$minutes" --interface slcan-pty --link "$work/slcan" \
    --speed 1 --linger-s 1 > "$work/node.json" &
node=$!
while [ ! -e "$work/slcan" ]; do sleep 0.1; done
taskset -c 1 .venv/bin/py-spy record --nonblocking --rate 500 --format raw -o "$work/stacks.txt" -- \
    .venv/bin/python -m imuedge.cli run --config "$work/runtime.yaml" --json > "$work/summary.json"
wait "$node"
.venv/bin/python - "$work/stacks.txt" <<'PY'
import collections, sys
stacks = [line.rsplit(" ", 1) for line in open(sys.argv[1]) if line.strip()]
total = sum(int(n) for _, n in stacks)
by_leaf, by_frame = collections.Counter(), collections.Counter()
for stack, n in stacks:
    frames = stack.split(";")
    by_leaf[frames[-1]] += int(n)
    for f in set(frames):
        by_frame[f] += int(n)
with open("docs/profile_500hz_top.txt", "w") as out:
    out.write(f"py-spy samples: {total} (500 Hz, --nonblocking: the process is never paused; time asleep in the kernel is not sampled)\n\nself time (leaf function):\n")
    for f, n in by_leaf.most_common(25):
        out.write(f"{100 * n / total:6.1f} %  {f}\n")
    out.write("\ninclusive (function on the stack):\n")
    for f, n in by_frame.most_common(40):
        out.write(f"{100 * n / total:6.1f} %  {f}\n")
PY
cp "$work/summary.json" docs/profile_500hz_summary.json
echo "wrote docs/profile_500hz_top.txt, docs/profile_500hz_summary.json"
