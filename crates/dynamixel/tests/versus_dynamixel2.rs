//! Where the `dynamixel2` crate (0.9) gets byte stuffing wrong and this crate does not: both are
//! made to send and receive over a pseudo-terminal, and the bytes compared with the vectors.

use dynamixel::Decoder;
use dynamixel::Instruction;
use std::io::{Read, Write};
use std::os::fd::AsFd;
use std::time::{Duration, Instant};

/// A raw pty: the master as a file, the slave's path for a serial library to open.
fn pty() -> (std::fs::File, std::os::fd::OwnedFd, std::path::PathBuf) {
    let p = nix::pty::openpty(None, None).unwrap();
    let mut t = nix::sys::termios::tcgetattr(p.slave.as_fd()).unwrap();
    nix::sys::termios::cfmakeraw(&mut t);
    nix::sys::termios::tcsetattr(p.slave.as_fd(), nix::sys::termios::SetArg::TCSANOW, &t).unwrap();
    let name = nix::unistd::ttyname(p.slave.as_fd()).unwrap();
    (std::fs::File::from(p.master), p.slave, name)
}

fn read_exactly(master: &mut std::fs::File, n: usize) -> Vec<u8> {
    let mut got = vec![0u8; n];
    master.read_exact(&mut got).unwrap();
    got
}

/// Write id 1, address 116 <- FF FF FF FD: the pattern straddles the first two bytes.
const STRADDLING_WRITE: [u8; 17] = [
    0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x0A, 0x00, 0x03, 0x74, 0x00, 0xFF, 0xFF, 0xFF, 0xFD, 0xFD, 0x07,
    0xE5,
];

#[test]
fn dynamixel2_does_not_stuff_ff_ff_ff_fd_and_we_do() {
    let mut ours = [0u8; 32];
    let n = Instruction::Write {
        address: 116,
        data: &[0xFF, 0xFF, 0xFF, 0xFD],
    }
    .emit(1, &mut ours)
    .unwrap();
    assert_eq!(&ours[..n], &STRADDLING_WRITE);

    let (mut master, _slave, path) = pty();
    let mut bus = dynamixel2::Bus::open(&path, 1_000_000).unwrap();
    bus.write_instruction(1, 0x03, 6, |b| {
        b.copy_from_slice(&[0x74, 0x00, 0xFF, 0xFF, 0xFF, 0xFD])
    })
    .unwrap();
    let theirs = read_exactly(&mut master, 16);
    // One byte short: no stuffing FD, so a servo reads a header inside the parameters.
    assert_eq!(theirs[5], 0x09, "LEN counts no stuffing byte");
    assert_eq!(&theirs[7..14], &STRADDLING_WRITE[7..14]);
    assert_ne!(theirs[14], 0xFD, "a CRC byte follows FF FF FD directly");
}

#[test]
fn dynamixel2_does_not_unstuff_ff_ff_ff_fd_fd_and_we_do() {
    // Read reply of 126/6: present current -1 (FF FF), present velocity -513 (FF FD FF FF).
    let reply = [
        0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x0B, 0x00, 0x55, 0x00, 0xFF, 0xFF, 0xFF, 0xFD, 0xFD, 0xFF,
        0xFF, 0x80, 0x6C,
    ];
    let truth = [0xFF, 0xFF, 0xFF, 0xFD, 0xFF, 0xFF];
    let mut d: Decoder = Decoder::new();
    let mut input: &[u8] = &reply;
    assert_eq!(
        d.decode(&mut input)
            .unwrap()
            .unwrap()
            .status()
            .unwrap()
            .params,
        &truth
    );

    let (mut master, _slave, path) = pty();
    let mut bus = dynamixel2::Bus::open(&path, 1_000_000).unwrap();
    master.write_all(&reply).unwrap();
    let r = bus
        .read_status_response_deadline(Instant::now() + Duration::from_millis(200))
        .unwrap();
    // Seven bytes: the stuffing FD is left in and the velocity reads wrong.
    assert_eq!(r.parameters(), &[0xFF, 0xFF, 0xFF, 0xFD, 0xFD, 0xFF, 0xFF]);
}

/// Three simulated servos on a pty, the middle one silent: a sync read of Present Position by
/// each crate. Ours keeps a result per servo, in request order, within one computed deadline.
/// `dynamixel2` reads the replies in turn, one 34 ms timeout each, expecting them in ID order:
/// servo 3's reply arrives in servo 2's turn and is refused as the wrong ID, servo 3's own turn
/// then times out, and its `Vec` form returns `Ok` with those entries missing.
#[test]
fn a_silent_servo_costs_dynamixel2_the_next_servo_and_us_nothing_else() {
    use dynamixel::sim::{PtySim, SimServoConfig};
    use dynamixel::table::mx64;
    use dynamixel::transport::{Bus, ReplyError};

    let dir = std::env::temp_dir().join(format!("dxl-versus-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let link = dir.join("tty");
    let servos = (1..=3).map(SimServoConfig::mx64).collect();
    let sim = PtySim::spawn(&link, servos, 1_000_000, Vec::new()).unwrap();
    sim.set_silent(2, true);

    let mut ours = Bus::open(&link, 1_000_000).unwrap();
    // The simulator answers from an ordinary thread, which a loaded test machine can hold for
    // tens of milliseconds: the allowance a slow USB adapter would get.
    let mut timing = ours.timing();
    timing.usb_allowance = Duration::from_millis(100);
    ours.set_timing(timing);
    let r = ours.sync_read(mx64::PRESENT_POSITION, &[1, 2, 3]).unwrap();
    assert_eq!(r[0], Ok(2048));
    assert!(matches!(r[1], Err(ReplyError::Timeout(_))), "{r:?}");
    assert_eq!(r[2], Ok(2048));
    drop(ours);

    let mut theirs = dynamixel2::Bus::open(&link, 1_000_000).unwrap();
    let r = theirs
        .sync_read_u32(&[1, 2, 3], mx64::PRESENT_POSITION.address)
        .unwrap();
    let ids: Vec<u8> = r.iter().map(|x| x.motor_id).collect();
    assert_eq!(
        ids,
        [1],
        "servo 3 answered, yet only servo 1's value is returned"
    );
    sim.shutdown();
    std::fs::remove_dir_all(&dir).ok();
}
