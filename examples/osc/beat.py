#!/usr/bin/env python3
"""Strikes on the beat with liblo (pyliblo, Debian's python3-liblo): a drum pattern, each note in
an OSC bundle timetagged on its beat, all sent well ahead of the first beat. The daemon starts
each pose and strike early by its predicted duration, so that the strike lands at the timetag,
and answers /arm/note/played with the lateness (s).

    python3 beat.py                      # the daemon on this host, port 7400
    python3 beat.py --port 7500 --bpm 100 --repeat 2

The music software and the daemon must share a clock (the same machine, or NTP): timetags are
absolute.
"""

import argparse

import liblo

# Two bars of eighth notes (None = rest): the hi-hat, the snare, the ride (the note map of the
# built-in configuration; config/thirdarm.toml on the real arm). The stick repeats on one drum
# every eighth, but the shaped shoulder needs about a second to go from one drum to the next: a
# pattern that changes drums faster is played late (and reported so), since the arm stays at a
# drum until its strike is done.
BARS = [42, 42, 42, 42, None, None, None, 38,
        38, None, None, None, None, 51, 51, None]


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--host", default="localhost")
    p.add_argument("--port", type=int, default=7400)
    p.add_argument("--bpm", type=float, default=100.0, help="quarter notes per minute")
    p.add_argument("--repeat", type=int, default=1, help="times to play the two bars")
    p.add_argument("--ahead", type=float, default=2.0,
                   help="how long before the first beat the bundles are sent (s); more than a "
                        "pose and strike take, less than the daemon's osc.max_ahead_s")
    a = p.parse_args()
    target = liblo.Address(a.host, a.port)
    step = 60.0 / a.bpm / 2.0  # eighth notes
    first = liblo.time() + a.ahead
    slots = BARS * a.repeat
    sent = 0
    for i, note in enumerate(slots):
        if note is None:
            continue
        beat = first + i * step
        liblo.send(target, liblo.Bundle(beat, liblo.Message("/arm/note", ("i", note), ("i", 100))))
        sent += 1
    print(f"sent {sent} notes, the first at {first - liblo.time():.3f} s from now, "
          f"on eighths of {step:.3f} s")


if __name__ == "__main__":
    main()
