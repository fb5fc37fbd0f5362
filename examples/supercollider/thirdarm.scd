// thirdarm from SuperCollider: a Pbind plays a drum pattern through the note map, each note in a
// bundle timetagged `lead` seconds after the pattern's beat, so that the daemon can start the pose
// and strike early and land the strike on the timetag. Start the daemon first (thirdarm run --sim),
// then evaluate the blocks one by one (Ctrl-Enter / Cmd-Return inside the parentheses).

// 1. The daemon, and what it sends back (osc.reply, 127.0.0.1:7401 by default).
(
~arm = NetAddr("127.0.0.1", 7400);
thisProcess.openUDPPort(7401);
OSCdef(\thirdarmPlayed, { |msg| ("played % lateness % s").format(msg[1], msg[2]).postln }, '/arm/note/played');
OSCdef(\thirdarmError, { |msg| ("thirdarm: %").format(msg[1]).postln }, '/arm/error');
OSCdef(\thirdarmShoulder, { |msg| ~shoulder = msg[1] }, '/arm/shoulder/position');
)

// 2. The pattern: closed hi-hat, snare, open hi-hat, crash, ride, in eighth notes at 100 bpm.
// Each bundle is timetagged `lead` s after its beat (sendBundle's latency): more than a pose and
// strike take (about 1 s for a shaped shoulder pose), less than the daemon's osc.max_ahead_s.
(
var lead = 1.5;
Event.addEventType(\thirdarm, {
    ~arm.sendBundle(lead, ["/arm/note", ~drum, ~vel]);
});
~pattern = Pbind(
    \type, \thirdarm,
    \arm, ~arm,
    \drum, Pseq([42, 38, 42, 38, 46, 38, 49, 51], 2),
    \vel, Pseq([80, 110, 80, 110, 90, 110, 120, 90], inf),
    \dur, 0.5,
).play(TempoClock(100 / 60));
)

// 3. The shoulder, shaped and not.
~arm.sendMsg("/arm/condition", "shaped");
~arm.sendMsg("/arm/shoulder/angle", 1.0);
~arm.sendMsg("/arm/shaper/enable", 0);   // at rest, in effect at once
~arm.sendMsg("/arm/condition", "unshaped");
~arm.sendMsg("/arm/shoulder/angle", 0.0);
~arm.sendMsg("/arm/shaper/enable", 1);
~arm.sendMsg("/arm/home");
