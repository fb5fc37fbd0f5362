#!/usr/bin/env python3
"""Strikes on the beat with liblo (pyliblo, Debian's python3-liblo): a drum pattern, each note in
an OSC bundle timetagged on its beat, all sent well ahead of the first beat. The daemon starts
each pose and strike early by its predicted duration, so that the strike lands at the timetag,
and answers /arm/note/played with the lateness (s).

    python3 beat.py                      # the daemon on this host, port 7400
    python3 beat.py --port 7500 --bpm 100 --bars 2

The music software and the daemon must share a clock (the same machine, or NTP): timetags are
absolute.
"""

import argparse

import liblo

# One bar of eighth notes: closed hi-hat, snare, open hi-hat, crash, ride (the note map of the
# built-in configuration; config/thirdarm.toml on the real arm).
BAR = [42, 38, 42, 38, 46, 38, 49, 51]


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--host", default="localhost")
    p.add_argument("--port", type=int, default=7400)
    p.add_argument("--bpm", type=float, default=100.0, help="quarter notes per minute")
    p.add_argument("--bars", type=int, default=1)
    p.add_argument("--ahead", type=float, default=2.0,
                   help="how long before the first beat the bundles are sent (s); more than a "
                        "pose and strike take, less than the daemon's osc.max_ahead_s")
    a = p.parse_args()
    target = liblo.Address(a.host, a.port)
    step = 60.0 / a.bpm / 2.0  # eighth notes
    first = liblo.time() + a.ahead
    notes = BAR * a.bars
    for i, note in enumerate(notes):
        beat = first + i * step
        liblo.send(target, liblo.Bundle(beat, liblo.Message("/arm/note", ("i", note), ("i", 100))))
    print(f"sent {len(notes)} notes, the first at {first - liblo.time():.3f} s from now, "
          f"every {step:.3f} s")


if __name__ == "__main__":
    main()
