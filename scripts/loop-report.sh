#!/usr/bin/env bash
# Loop statistics of the daemon on the simulated arm: SECONDS (default 60) at 1 kHz with
# SCHED_FIFO (run as root, or with CAP_SYS_NICE), one core kept busy by a spin loop, OSC angle
# messages at 20 Hz. Prints the daemon's report: tick jitter, overruns, OSC-in to sync-write
# latency, logger CPU, and the MCAP bytes per hour of logging.
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-60}
port=${2:-7460}
cargo build --release --quiet
bin=${CARGO_TARGET_DIR:-target}/release/thirdarm
out=$(mktemp -d)
spin() { while :; do :; done; }
spin & hog=$!
trap 'kill $hog 2>/dev/null || true' EXIT
"$bin" run --sim --duration "$secs" --listen "127.0.0.1:$port" \
  --reply 127.0.0.1:9 --log-dir "$out/logs" --report-json "$out/report.json" &
daemon=$!
sleep 1
python3 - "$port" "$((secs - 2))" <<'PY'
import socket, struct, sys, time
port, secs = int(sys.argv[1]), float(sys.argv[2])
def pad(b): return b + b"\0" * (4 - len(b) % 4)
def msg(addr, x): return pad(addr.encode()) + pad(b",f") + struct.pack(">f", x)
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
end, k = time.time() + secs, 0
while time.time() < end:
    s.sendto(msg("/arm/shoulder/angle", 0.3 if k % 2 else -0.3), ("127.0.0.1", port))
    k += 1
    time.sleep(0.05)
print(f"sent {k} OSC messages", file=sys.stderr)
PY
wait "$daemon"
cat "$out/report.json"
bytes=$(du -cb "$out"/logs/*.mcap | tail -n 1 | cut -f1)
python3 -c "print(f'MCAP: {$bytes} bytes in {$secs} s = {$bytes * 3600 / $secs / 1e6:.1f} MB per hour')"
