#!/usr/bin/env bash
# The vehicle is 64-bit ARM: install the aarch64 bundle with no network in an arm64 Debian root under qemu-user,
# run `imuedge verify` on every shipped model there, `imuedge replay` of a recording through every shipped model with
# its own pipeline (its precision, its attitude stage: VQF's C++ in the native library where it ships VQF), compare
# both with this machine's, and run a short `imuedge run` against a replayed recording over slcan (the project's
# frames, then J1939's) and over MAVLink on a pty — all inside the arm64 root.
#
# Needs root (apt, binfmt_misc, chroot). Not skippable: anything that cannot be set up fails with its reason.
# The root is kept in $ARM64_ROOT and reused (debootstrap ~3 min the first time); wheels need the package index.
# Usage: scripts/arm64_check.sh [.venv/bin/python]      Writes out/arm64/ (report.json, the outputs compared).
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${1:-.venv/bin/python}
ROOT=${ARM64_ROOT:-/var/tmp/imuedge-arm64root}
OUT=out/arm64
# the Debian archive this machine's apt uses (its sources, read as apt does); DEBIAN_MIRROR overrides it
MIRROR=${DEBIAN_MIRROR:-$(python3 scripts/apt_debian_mirror.py bookworm)} || { echo "arm64_check: FAILED: no Debian mirror (above)" >&2; exit 1; }
# golden frames per model under qemu, where a step costs 50-500x what it does here (all of them: x86 and install.sh);
# a window-form model recomputes 40 frames per step (700 us here, ~0.35 s emulated): fewer
EMULATED_FRAMES=${EMULATED_FRAMES:-1000}
EMULATED_WINDOW_FRAMES=${EMULATED_WINDOW_FRAMES:-200}
# outputs per model in the replays (after its rest window, which costs no model step)
EMULATED_REPLAY_OUTPUTS=${EMULATED_REPLAY_OUTPUTS:-600}
EMULATED_WINDOW_REPLAY_OUTPUTS=${EMULATED_WINDOW_REPLAY_OUTPUTS:-60}
started=$(date +%s)
fail() { echo "arm64_check: FAILED: $*" >&2; exit 1; }
step() { echo "arm64_check [$(( $(date +%s) - started )) s]: $*"; }

[ "$(id -u)" = 0 ] || fail "needs root (apt-get, binfmt_misc, chroot); this is uid $(id -u)"
[ "$(uname -m)" = x86_64 ] || step "host is $(uname -m)"

# --- qemu-user + binfmt ---------------------------------------------------------------------------------
if ! command -v qemu-aarch64-static >/dev/null || ! command -v debootstrap >/dev/null; then
  step "installing qemu-user-static, binfmt-support, debootstrap (apt)"
  export DEBIAN_FRONTEND=noninteractive
  apt-get install -y -q qemu-user-static binfmt-support debootstrap >/dev/null 2>&1 \
    || { apt-get update -q >/dev/null 2>&1 && apt-get install -y -q qemu-user-static binfmt-support debootstrap >/dev/null; } \
    || fail "apt-get could not install qemu-user-static / debootstrap"
fi
mountpoint -q /proc/sys/fs/binfmt_misc || mount binfmt_misc -t binfmt_misc /proc/sys/fs/binfmt_misc \
  || fail "cannot mount binfmt_misc (a container without it cannot run arm64 binaries)"
update-binfmts --enable qemu-aarch64 >/dev/null 2>&1 || true
grep -q enabled /proc/sys/fs/binfmt_misc/qemu-aarch64 2>/dev/null || fail "binfmt handler qemu-aarch64 not enabled"

# the cross compilers that build the native library into the bundle (runtime/native/: the per-sample path in C,
# VQF's C++)
if ! command -v aarch64-linux-gnu-gcc >/dev/null || ! command -v aarch64-linux-gnu-g++ >/dev/null; then
  step "installing gcc-aarch64-linux-gnu, g++-aarch64-linux-gnu (apt)"
  export DEBIAN_FRONTEND=noninteractive
  apt-get install -y -q gcc-aarch64-linux-gnu g++-aarch64-linux-gnu >/dev/null 2>&1 \
    || { apt-get update -q >/dev/null 2>&1 && apt-get install -y -q gcc-aarch64-linux-gnu g++-aarch64-linux-gnu >/dev/null; } \
    || fail "apt-get could not install gcc/g++-aarch64-linux-gnu (the cross compilers of the native library)"
fi

# --- the arm64 root --------------------------------------------------------------------------------------
if [ ! -x "$ROOT/usr/bin/python3" ] || [ ! -f "$ROOT/.imuedge-root-ok" ]; then
  step "debootstrap arm64 bookworm into $ROOT ($MIRROR)"
  rm -rf "$ROOT"
  debootstrap --arch=arm64 --variant=minbase --include=python3,python3-venv,python3-pip bookworm "$ROOT" "$MIRROR" \
    > /tmp/imuedge-debootstrap.log 2>&1 || { tail -20 /tmp/imuedge-debootstrap.log >&2; fail "debootstrap failed"; }
  touch "$ROOT/.imuedge-root-ok"
fi
[ "$(chroot "$ROOT" uname -m)" = aarch64 ] || fail "the root does not run as aarch64"
ROOT_PY=$(chroot "$ROOT" python3 -c 'import sys; print("%d.%d" % sys.version_info[:2])')
step "arm64 root ready: Python $ROOT_PY"

mounted=()
cleanup() { for m in "${mounted[@]}"; do umount -l "$m" 2>/dev/null || true; done; }
trap cleanup EXIT
for m in proc dev dev/pts; do  # not /sys: onnxruntime segfaults under qemu with it mounted
  mountpoint -q "$ROOT/$m" || { mount --bind "/$m" "$ROOT/$m"; mounted+=("$ROOT/$m"); }
done

# --- bundle → offline install → verify every shipped model -------------------------------------------------
rm -rf "$OUT" && mkdir -p "$OUT"
step "building the aarch64 bundle (ugdn_sim_auv + configs/runtime_auv_slcan.yaml)"
"$PYTHON" -m imuedge.cli bundle --model models/ugdn_sim_auv/onnx --config configs/runtime_auv_slcan.yaml --keep-link \
  --platform aarch64 --python "$ROOT_PY" --out "$OUT/imuedge-aarch64.tar.gz" | tee "$OUT/bundle.txt"
grep -q "per-sample path: compiled" "$OUT/bundle.txt" || fail "the bundle has no compiled per-sample path for aarch64 (above)"
rm -rf "$ROOT/work" "$ROOT/opt/imuedge" && mkdir -p "$ROOT/work"
tar xzf "$OUT/imuedge-aarch64.tar.gz" -C "$ROOT/work"
step "offline install in the arm64 root (network namespace with no interfaces: pip cannot reach out)"
if command -v unshare >/dev/null && unshare --net true 2>/dev/null; then NONET=(unshare --net); else NONET=(); fi
# a clean environment in the root: this machine's pip settings (PIP_FIND_LINKS …) mean nothing there
in_root() { "${NONET[@]}" chroot "$ROOT" /usr/bin/env -i PATH=/usr/local/bin:/usr/bin:/bin HOME=/root LANG=C.UTF-8 "$@"; }
in_root /work/imuedge-bundle/install.sh /opt/imuedge | tee "$OUT/install.txt" || fail "the offline install (install.sh) failed in the arm64 root"

cp -R models "$ROOT/work/models"
mkdir -p "$ROOT/work/outputs"
for model in models/*/onnx; do
  name=$(basename "$(dirname "$model")")
  frames=$("$PYTHON" -c "import json, sys; m = json.load(open(sys.argv[1])); print($EMULATED_WINDOW_FRAMES if m['form'] == 'window' else $EMULATED_FRAMES)" "$model/manifest.json")
  step "verify $name: aarch64 (emulated) and x86_64, the first $frames golden frames"
  in_root /opt/imuedge/venv/bin/imuedge verify --model "/work/models/$name/onnx" --json --max-frames "$frames" \
    --save-outputs "/work/outputs/$name.aarch64.npz" > "$OUT/verify_$name.aarch64.json" 2>"$OUT/verify_$name.aarch64.log" \
    || fail "imuedge verify failed for $name on aarch64 (see $OUT/verify_$name.aarch64.json)"
  "$PYTHON" -m imuedge.cli verify --model "$model" --json --max-frames "$frames" --save-outputs "$OUT/$name.x86_64.npz" \
    > "$OUT/verify_$name.x86_64.json" \
    || fail "imuedge verify failed for $name on x86_64"
  cp "$ROOT/work/outputs/$name.aarch64.npz" "$OUT/"
done
"$PYTHON" scripts/compare_arch_outputs.py "$OUT" | tee "$OUT/compare.txt" || fail "aarch64 and x86_64 outputs differ beyond tolerance"

# --- every shipped model with its own pipeline over a recording at its rate: aarch64 (emulated) and x86_64 --------
step "recordings for the replays (each model's own test data where it is here, else its simulator preset)"
rm -rf "$ROOT/work/replay_inputs" && mkdir -p "$ROOT/work/replay_inputs"
"$PYTHON" scripts/arm64_replay_inputs.py "$ROOT/work/replay_inputs" | tee "$OUT/replay_inputs.txt"
for model in models/*/onnx; do
  name=$(basename "$(dirname "$model")")
  samples=$("$PYTHON" -c "import json, math, sys; m = json.load(open(sys.argv[1])); rest = m['input_conventions']['rest_window_s'] * m['sample_rate_hz']; print(math.ceil(rest) + ($EMULATED_WINDOW_REPLAY_OUTPUTS if m['form'] == 'window' else $EMULATED_REPLAY_OUTPUTS))" "$model/manifest.json")
  step "replay $name with its pipeline: aarch64 (emulated) and x86_64, $samples samples"
  in_root /opt/imuedge/venv/bin/imuedge replay --model "/work/models/$name/onnx" --recording "/work/replay_inputs/$name.imurec.npz" \
    --max-samples "$samples" --out "/work/outputs/$name.replay.aarch64.imurec.npz" --json > "$OUT/replay_$name.aarch64.json" \
    2>"$OUT/replay_$name.aarch64.log" || { tail -5 "$OUT/replay_$name.aarch64.log" >&2; fail "imuedge replay failed for $name on aarch64"; }
  "$PYTHON" -m imuedge.cli replay --model "$model" --recording "$ROOT/work/replay_inputs/$name.imurec.npz" --max-samples "$samples" \
    --out "$OUT/$name.replay.x86_64.imurec.npz" --json > "$OUT/replay_$name.x86_64.json" 2>"$OUT/replay_$name.x86_64.log" \
    || { tail -5 "$OUT/replay_$name.x86_64.log" >&2; fail "imuedge replay failed for $name on x86_64"; }
  cp "$ROOT/work/outputs/$name.replay.aarch64.imurec.npz" "$OUT/"
done
"$PYTHON" scripts/compare_arch_replays.py "$OUT" | tee "$OUT/compare_replays.txt" \
  || fail "aarch64 and x86_64 replays differ beyond tolerance"

# --- the model step through onnxruntime's C API (the compiled path's) against Python's IOBinding, there ----------
step "the model step through onnxruntime's C API and through Python's IOBinding in the arm64 root: the same bits"
cp scripts/compare_step_apis.py "$ROOT/work/"
in_root /bin/sh -c 'cd /work && /opt/imuedge/venv/bin/python compare_step_apis.py models/*/onnx --steps 200 --timing-rounds 1' \
  | tee "$OUT/step_apis.aarch64.txt" || fail "the C API step differs from the IOBinding step in the arm64 root, or cannot run there"

# --- a short run on the vehicle install, against a replayed recording over slcan on a pty -------------------
step "imuedge run in the arm64 root against a replayed recording (int8, the compiled sample path, at 0.5x real time)"
"$PYTHON" -m imuedge.cli sim generate --preset auv --sequences 2 --test-sequences 1 --minutes 0.6 --seed 7 --out "$ROOT/work/replay" >/dev/null
in_root /bin/sh -c 'cd /opt/imuedge && rm -f /tmp/imuedge-slcan &&
  (/opt/imuedge/venv/bin/imuedge sim stream --replay /work/replay/auv_000.imurec.npz --interface slcan-pty \
     --link /tmp/imuedge-slcan --speed 0.5 --linger-s 2 > /work/node.json 2>/work/node.log &) &&
  for i in $(seq 200); do [ -e /tmp/imuedge-slcan ] && break; sleep 0.1; done &&
  /opt/imuedge/venv/bin/imuedge run --config runtime.yaml --set estimator.precision=int8 --set stop.idle_exit_s=3 \
     --set sample_path=native --set log.can_log=/work/run.blf --set log.recording=/work/run.imurec.npz --set log.mcap=/work/run.mcap \
     --json > /work/run.json 2>/work/run.log' \
  || { tail -20 "$ROOT/work/run.log" >&2; fail "imuedge run failed in the arm64 root"; }
cp "$ROOT/work/run.json" "$OUT/run.aarch64.json"
"$PYTHON" - "$OUT/run.aarch64.json" <<'EOF' || fail "the arm64 run lost samples or did not run the model"
import json, sys
s = json.load(open(sys.argv[1]))
h = s["health"]
print(f"arm64 run: {h['samples_ok']} samples, lost {h['lost_samples']}, outputs sent {h['outputs_sent']}, "
      f"fallback steps {h['fallback_steps']}, deadline misses {h['deadline_miss']}, torch loaded: {s['torch_loaded']}, "
      f"latency p50 {s.get('latency_us', {}).get('p50', float('nan')):.0f} µs (emulated: means nothing for the vehicle)")
print(f"arm64 run's per-sample path: {s['sample_path']['used']} ({s['sample_path']['why']}); model step: {s['model_step']}; "
      f"compiled loop: {s['compiled_loop']}")
assert h["samples_ok"] >= 3000 and h["lost_samples"] == 0 and h["outputs_sent"] > 0 and not s["torch_loaded"], h
assert s["sample_path"]["used"] == "native", s["sample_path"]
assert "C API" in s["model_step"], s["model_step"]
assert s["compiled_loop"]["samples"] > 0, s["compiled_loop"]
assert s["can_log_dropped_frames"] == 0, s["can_log_dropped_frames"]
EOF
# the CAN log the compiled loop's records made (python-can's BLF writer in its own process), read back there
in_root /opt/imuedge/venv/bin/python - /work/run.blf /work/run.json <<'EOF' | tee "$OUT/can_log.aarch64.txt" \
  || fail "the arm64 run's CAN log is missing or does not hold its frames"
import json, sys
import can
h = json.load(open(sys.argv[2]))["health"]
frames = list(can.LogReader(sys.argv[1]))
rx, tx = sum(m.is_rx for m in frames), sum(not m.is_rx for m in frames)
print(f"arm64 CAN log: {rx} frames in, {tx} out, for {h['samples_ok']} samples and {h['outputs_sent']} outputs")
assert rx >= 2 * h["samples_ok"] and tx >= 2 * h["outputs_sent"], (rx, tx, h)
EOF
# the MCAP its writer process wrote (mcap and zstandard from the bundle's aarch64 wheels), read by mcap's reader there
in_root /opt/imuedge/venv/bin/python - /work/run.mcap /work/run.json <<'EOF' | tee "$OUT/mcap.aarch64.txt" \
  || fail "the arm64 run's MCAP is missing or does not hold its samples"
import json, sys
from mcap.reader import make_reader
run = json.load(open(sys.argv[2]))
with open(sys.argv[1], "rb") as fh:
    index = make_reader(fh).get_summary()
counts = {index.channels[i].topic: n for i, n in index.statistics.channel_message_counts.items()}
print(f"arm64 MCAP: {counts}, rows left out {run['mcap_dropped_rows']}, "
      f"writer CPU {run.get('mcap_writer_cpu_percent_of_one_core', float('nan')):.1f} % of a core (emulated)")
assert counts.get("/imuedge/sample", 0) + run["mcap_dropped_rows"] == run["samples_recorded"] > 0, counts
assert run["health"]["log_error"] == 0, run["health"]
EOF
# --- the same recording over MAVLink 2 on a pty: the compiled MAVLink path in the arm64 root ---------------------
step "imuedge run in the arm64 root over MAVLink 2 (HIGHRES_IMU on a pty, the compiled sample path, at 0.5x real time)"
in_root /bin/sh -c 'cd /opt/imuedge && rm -f /tmp/imuedge-mav &&
  (/opt/imuedge/venv/bin/imuedge sim stream --replay /work/replay/auv_000.imurec.npz --transport serial \
     --link /tmp/imuedge-mav --speed 0.5 --linger-s 2 > /work/node_mav.json 2>/work/node_mav.log &) &&
  for i in $(seq 200); do [ -e /tmp/imuedge-mav ] && break; sleep 0.1; done &&
  /opt/imuedge/venv/bin/imuedge run --config runtime.yaml --set source.transport=mavlink \
     --set source.mavlink.device=/tmp/imuedge-mav --set stop.idle_exit_s=3 --set sample_path=native \
     --set log.can_log=null --set log.recording=/work/run_mav.imurec.npz --set log.mcap=null \
     --json > /work/run_mav.json 2>/work/run_mav.log' \
  || { tail -20 "$ROOT/work/run_mav.log" >&2; fail "imuedge run over MAVLink failed in the arm64 root"; }
cp "$ROOT/work/run_mav.json" "$OUT/run_mavlink.aarch64.json"
"$PYTHON" - "$OUT/run_mavlink.aarch64.json" <<'EOF' || fail "the arm64 MAVLink run lost samples, or did not take the compiled path"
import json, sys
s = json.load(open(sys.argv[1]))
h = s["health"]
print(f"arm64 MAVLink run: {h['samples_ok']} samples, lost {h['lost_samples']}, outputs sent {h['outputs_sent']}, "
      f"bad frames {h['bad_dlc']}, per-sample path {s['sample_path']['used']} ({s['sample_path']['why']}), "
      f"compiled loop: {s['compiled_loop']}")
assert h["samples_ok"] >= 3000 and h["lost_samples"] == 0 and h["outputs_sent"] > 0 and h["bad_dlc"] == 0, h
assert s["sample_path"]["used"] == "native", s["sample_path"]
assert s["compiled_loop"]["samples"] > 0, s["compiled_loop"]
EOF
# --- the same recording as J1939 ARI + ACCS over slcan: placed by arrival time, so streamed at real time ------------
# The sensor's side runs on this machine, as a real IMU's firmware is not emulated either: a node that qemu starves
# falls behind and catches up, which no sampling clock does, and which arrival placement can only count as losses.
step "imuedge run in the arm64 root over slcan with J1939 ARI + ACCS (the compiled sample path, at real time)"
rm -f "$ROOT/tmp/imuedge-j1939"
"$PYTHON" -m imuedge.cli sim stream --replay "$ROOT/work/replay/auv_000.imurec.npz" --interface slcan-pty --protocol j1939 \
  --link "$ROOT/tmp/imuedge-j1939" --speed 1.0 --linger-s 2 > "$ROOT/work/node_j1939.json" 2>"$ROOT/work/node_j1939.log" &
j1939_node=$!
in_root /bin/sh -c 'cd /opt/imuedge &&
  for i in $(seq 200); do [ -e /tmp/imuedge-j1939 ] && break; sleep 0.1; done &&
  /opt/imuedge/venv/bin/imuedge run --config runtime.yaml --set source.can.protocol=j1939 \
     --set source.can.channel=/tmp/imuedge-j1939 --set estimator.precision=int8 --set stop.idle_exit_s=3 \
     --set sample_path=native --set log.can_log=null --set log.recording=/work/run_j1939.imurec.npz --set log.mcap=null \
     --json > /work/run_j1939.json 2>/work/run_j1939.log' \
  || { kill "$j1939_node" 2>/dev/null; tail -20 "$ROOT/work/run_j1939.log" >&2; fail "imuedge run over J1939 failed in the arm64 root"; }
wait "$j1939_node" || { cat "$ROOT/work/node_j1939.log" >&2; fail "the J1939 node (imuedge sim stream on this machine) failed"; }
cp "$ROOT/work/run_j1939.json" "$OUT/run_j1939.aarch64.json"
"$PYTHON" - "$OUT/run_j1939.aarch64.json" <<'EOF' || fail "the arm64 J1939 run lost samples, or did not take the compiled path"
import json, sys
s = json.load(open(sys.argv[1]))
h, rate = s["health"], s["source_rate"]
print(f"arm64 J1939 run: {h['samples_ok']} samples, lost {h['lost_samples']}, outputs sent {h['outputs_sent']}, "
      f"source {rate.get('measured_hz', float('nan')):.2f} Hz by its {rate['measured_by']}, "
      f"per-sample path {s['sample_path']['used']}, compiled loop: {s['compiled_loop']}")
assert h["samples_ok"] >= 3000 and h["outputs_sent"] > 0 and h["missing_half"] == 0, h
assert h["lost_samples"] <= 0.01 * h["samples_ok"], h  # placed by arrival under emulation: a stall may cost a few
assert rate["measured_by"] == "arrival time" and "refused" not in rate, rate
assert abs(rate["measured_hz"] / rate["model_hz"] - 1) < 0.002, rate  # the node paces at the model's rate
assert s["sample_path"]["used"] == "native", s["sample_path"]
assert s["compiled_loop"]["samples"] > 0, s["compiled_loop"]
EOF
step "done in $(( $(date +%s) - started )) s"
echo "{\"seconds\": $(( $(date +%s) - started )), \"root_python\": \"$ROOT_PY\"}" > "$OUT/stage.json"
