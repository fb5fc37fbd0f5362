//! The simulated arm of `--sim`: its mount and drum heads, checked against the joints and notes.

use super::*;

impl Ctx<'_> {
    pub(super) fn sim(&self, raw: &RawConfig, joints: &[Joint]) -> Result<SimConfig> {
        let t = raw.sim.as_ref().map_or(0..0, |s| s.span());
        let s = raw.sim.as_ref().map(|s| s.get_ref());
        let mount_wn = self.num(
            "sim.mount_wn",
            or_default(&s.and_then(|s| s.mount_wn.clone()), 9.62, &t),
            0.01,
            1000.0,
            " rad/s",
        )?;
        let (z, z_span) = or_default(&s.and_then(|s| s.mount_zeta.clone()), 0.094, &t);
        if !(z.is_finite() && (0.0..1.0).contains(&z)) {
            return Err(self.err(
                z_span,
                format!("sim.mount_zeta = {z} is out of range: allowed [0, 1)"),
            ));
        }
        let mount_joint = match s.and_then(|s| s.mount_joint.as_ref()) {
            Some(name) => self.joint_ref("sim.mount_joint", name, joints)?,
            None => JointIndex::new(
                joints
                    .iter()
                    .position(|j| j.name == "shoulder")
                    .unwrap_or(0),
            ),
        };
        let (drum_heads, _) = or_default(&s.and_then(|s| s.drum_heads.clone()), true, &t);
        // On by default when the arm has an elbow to bend it.
        let has_elbow =
            joints.iter().any(|j| j.name == "elbow") || s.is_some_and(|s| s.elbow_joint.is_some());
        let (pose_dependent, pd_span) =
            or_default(&s.and_then(|s| s.pose_dependent.clone()), has_elbow, &t);
        let arm = if pose_dependent {
            let elbow = match s.and_then(|s| s.elbow_joint.as_ref()) {
                Some(name) => self.joint_ref("sim.elbow_joint", name, joints)?,
                None => match joints.iter().position(|j| j.name == "elbow") {
                    Some(i) => JointIndex::new(i),
                    None => return Err(self.err(pd_span, "sim.pose_dependent = true needs the joint that bends the arm: set sim.elbow_joint, or sim.pose_dependent = false")),
                },
            };
            if elbow == mount_joint {
                return Err(self.err(
                    pd_span,
                    "sim.elbow_joint is the mount's own joint: name the joint that bends the arm",
                ));
            }
            let link =
                |key: &str, raw: Option<&S<crate::config::raw::RawLink>>, default: (f64, f64)| {
                    raw.map_or(Ok(default), |l| {
                        let l = l.get_ref();
                        let m = self.num(
                            &format!("sim.{key}.mass"),
                            (*l.mass.get_ref(), l.mass.span()),
                            0.01,
                            100.0,
                            " kg",
                        )?;
                        let len = self.num(
                            &format!("sim.{key}.length"),
                            (*l.length.get_ref(), l.length.span()),
                            0.01,
                            10.0,
                            " m",
                        )?;
                        Ok((m, len))
                    })
                };
            Some(SimArmLinks {
                elbow,
                upper: link(
                    "upper_arm",
                    s.and_then(|s| s.upper_arm.as_ref()),
                    (0.4, 0.3),
                )?,
                fore: link("forearm", s.and_then(|s| s.forearm.as_ref()), (1.0, 0.3))?,
            })
        } else {
            None
        };
        let imu_noise = self.num(
            "sim.imu_noise",
            or_default(&s.and_then(|s| s.imu_noise.clone()), 5e-4, &t),
            0.0,
            0.1,
            " rad",
        )?;
        let imu_bias = self.num(
            "sim.imu_bias",
            or_default(&s.and_then(|s| s.imu_bias.clone()), 0.01, &t),
            -0.1,
            0.1,
            " rad",
        )?;
        let imu_seed: u64 = self.int(
            "sim.imu_seed",
            or_default(&s.and_then(|s| s.imu_seed.clone()), 1, &t),
            0..=i64::MAX,
            "",
        )?;
        let drift = match s.and_then(|s| s.drift.as_ref()) {
            Some(d) => self.drift(d, z)?,
            None => DriftConfig::None,
        };
        Ok(SimConfig {
            mount_wn,
            mount_zeta: z,
            mount_joint,
            drum_heads,
            arm,
            imu_noise,
            imu_bias,
            imu_seed,
            drift,
        })
    }

    /// `sim.drift`, for a mount of damping ratio `zeta0`.
    fn drift(&self, d: &S<RawDrift>, zeta0: f64) -> Result<DriftConfig> {
        let (t, d) = (d.span(), d.get_ref());
        let kind = d.kind.get_ref().as_str();
        let keys: [(&str, bool); 9] = [
            ("wn", d.wn.is_some()),
            ("zeta", d.zeta.is_some()),
            ("start_s", d.start_s.is_some()),
            ("over_s", d.over_s.is_some()),
            ("at_s", d.at_s.is_some()),
            ("wn_rms", d.wn_rms.is_some()),
            ("zeta_rms", d.zeta_rms.is_some()),
            ("tau_s", d.tau_s.is_some()),
            ("seed", d.seed.is_some()),
        ];
        let own: &[&str] = match kind {
            "ramp" => &["wn", "zeta", "start_s", "over_s"],
            "step" => &["wn", "zeta", "at_s"],
            "walk" => &["wn_rms", "zeta_rms", "tau_s", "seed"],
            other => {
                return Err(self.err(
                    d.kind.span(),
                    format!("sim.drift.kind = \"{other}\" is not a drift: allowed \"ramp\", \"step\", \"walk\""),
                ))
            }
        };
        if let Some((key, _)) = keys.iter().find(|(k, given)| *given && !own.contains(k)) {
            return Err(self.err(
                t,
                format!(
                    "sim.drift.{key} is not a key of a {kind} drift, whose keys are {}",
                    own.join(", ")
                ),
            ));
        }
        let f = |key: &str,
                 v: &Option<S<f64>>,
                 default: Option<f64>,
                 lo: f64,
                 hi: f64,
                 unit: &str|
         -> Result<f64> {
            match (v, default) {
                (Some(v), _) => self.num(
                    &format!("sim.drift.{key}"),
                    (*v.get_ref(), v.span()),
                    lo,
                    hi,
                    unit,
                ),
                (None, Some(x)) => Ok(x),
                (None, None) => {
                    Err(self.err(t.clone(), format!("a {kind} drift needs sim.drift.{key}")))
                }
            }
        };
        let factors = |wn: &Option<S<f64>>, zeta: &Option<S<f64>>| -> Result<(f64, f64)> {
            let w = f("wn", wn, Some(1.0), 0.5, 2.0, "")?;
            let z = f("zeta", zeta, Some(1.0), 0.2, 5.0, "")?;
            if zeta0 * z >= 1.0 {
                return Err(self.err(
                    zeta.as_ref().map_or(t.clone(), |z| z.span()),
                    format!("sim.drift.zeta = {z} makes the mount's damping ratio {} (sim.mount_zeta {zeta0} times it): it must stay below 1", zeta0 * z),
                ));
            }
            Ok((w, z))
        };
        Ok(match kind {
            "ramp" => {
                let (wn, zeta) = factors(&d.wn, &d.zeta)?;
                DriftConfig::Ramp {
                    wn,
                    zeta,
                    start_s: f("start_s", &d.start_s, Some(0.0), 0.0, 1e6, " s")?,
                    over_s: f("over_s", &d.over_s, None, 1e-3, 1e6, " s")?,
                }
            }
            "step" => {
                let (wn, zeta) = factors(&d.wn, &d.zeta)?;
                DriftConfig::Step {
                    wn,
                    zeta,
                    at_s: f("at_s", &d.at_s, None, 0.0, 1e6, " s")?,
                }
            }
            _ => DriftConfig::Walk {
                wn_rms: f("wn_rms", &d.wn_rms, Some(0.05), 0.0, 0.5, "")?,
                zeta_rms: f("zeta_rms", &d.zeta_rms, Some(0.0), 0.0, 1.0, "")?,
                tau_s: f("tau_s", &d.tau_s, Some(600.0), 1.0, 1e6, " s")?,
                seed: self.int(
                    "sim.drift.seed",
                    or_default(&d.seed.clone(), 1, &t),
                    0..=i64::MAX,
                    "",
                )?,
            },
        })
    }
}
