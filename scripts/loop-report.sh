#!/usr/bin/env bash
# Loop statistics of the daemon on the simulated arm beside the machine's own latency floor.
#
# Usage: sudo scripts/loop-report.sh [SECONDS] [OSC_PORT]
#
# Two phases under the same conditions: one core kept busy by a spin loop, SCHED_FIFO priority 80,
# a 1 ms period.
#   1. The daemon: `thirdarm run --sim` for SECONDS (default 60) with OSC angle messages at 20 Hz.
#   2. cyclictest (Debian's rt-tests) for SECONDS: an empty real-time thread waking every 1 ms,
#      which is the best any loop can do on this machine and kernel.
# Then a table prints the daemon's wake-up jitter (p50, p99, p99.9, max) and its late share (ticks
# woken a period, 1 ms, or more after their instant, whose samples the core caught up) beside
# cyclictest's, so a reader can tell the loop's own stalls from the machine's; then the daemon's
# full report (ticks, late ticks, overruns, OSC-in to sync-write latency, logger CPU) and the MCAP
# bytes per hour of logging.
# Run as root (or with CAP_SYS_NICE and a memlock limit) so that both get SCHED_FIFO.
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-60}
port=${2:-7460}
priority=80 # the daemon's control thread asks for this priority too
if ! command -v cyclictest >/dev/null; then
  echo "loop-report: cyclictest not found; install it with: sudo apt-get install rt-tests" >&2
  exit 2
fi
cargo build --release --quiet
bin=${CARGO_TARGET_DIR:-target}/release/thirdarm
out=$(mktemp -d)
spin() { while :; do :; done; }
spin & hog=$!
trap 'kill $hog 2>/dev/null || true' EXIT

echo "1/2: the daemon on the simulated arm for $secs s" >&2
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

echo "2/2: cyclictest -m -p $priority -i 1000 for $secs s" >&2
cyclictest -m -p "$priority" -i 1000 -t 1 -D "$secs" -q -h 100000 \
  --histfile="$out/cyclictest.hist" --json="$out/cyclictest.json" >/dev/null

python3 - "$out/report.json" "$out/cyclictest.json" <<'PY'
import json, sys
daemon = json.load(open(sys.argv[1]))
ct = json.load(open(sys.argv[2]))["thread"]["0"]
hist = sorted((int(us), n) for us, n in ct["histogram"].items())
total = sum(n for _, n in hist)
def pct(q):
    seen = 0
    for us, n in hist:
        seen += n
        if seen >= q * total:
            return us
    return ct["max"]
rows = [
    ("p50", daemon["jitter_p50_us"], pct(0.50)),
    ("p99", daemon["jitter_p99_us"], pct(0.99)),
    ("p99.9", daemon["jitter_p999_us"], pct(0.999)),
    ("max", daemon["jitter_max_us"], ct["max"]),
]
print("wake-up lateness, us   daemon   cyclictest (machine floor)")
for name, d, c in rows:
    print(f"  {name:<20} {d:>8.0f}   {c:>8.0f}")
late_ct = 100.0 * sum(n for us, n in hist if us >= 1000) / max(total, 1)
late_d = 100.0 * daemon["late_ticks"] / max(daemon["ticks"], 1)
print(f"  {'late (>= 1 period), %':<20} {late_d:>8.2f}   {late_ct:>8.2f}")
print()
print(json.dumps(daemon, indent=2))
PY
bytes=$(du -cb "$out"/logs/*.mcap | tail -n 1 | cut -f1)
python3 -c "print(f'MCAP: {$bytes} bytes in {$secs} s = {$bytes * 3600 / $secs / 1e6:.1f} MB per hour')"
