#!/bin/sh
# A first session with liblo's oscsend: a shaped move, the same move unshaped, a live redesign,
# a note played at once, a labelled condition, home. Each step waits for the arm to settle.
#
#   sh session.sh              # the daemon on this host, port 7400
#   THIRDARM_OSC_PORT=7500 sh session.sh
set -eu
host="${THIRDARM_OSC_HOST:-localhost}"
port="${THIRDARM_OSC_PORT:-7400}"
send() { oscsend "$host" "$port" "$@"; }

send /arm/condition s session-shaped
send /arm/shoulder/angle f 1.0          # shaped (ZVD at 9.62 rad/s): no ringing
sleep 2
send /arm/shaper/enable i 0             # at rest the switch is in effect at once
sleep 1
send /arm/condition s session-unshaped
send /arm/shoulder/angle f 0.0          # unshaped: the mount rings
sleep 3
send /arm/shaper/enable i 1
send /arm/shoulder/shaper sff ei 9.62 0.1   # live redesign: EI at the same mode
sleep 1
send /arm/condition s session-ei
send /arm/shoulder/angle f 1.0
sleep 2
send /arm/note ii 38 100                # snare, played at once (late by its pose and strike)
sleep 2
send /arm/home
