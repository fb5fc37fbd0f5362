//! Pending timed actions of the control core (note poses and strikes), in fixed-size storage so
//! that scheduling never allocates in the control thread.

/// Most actions pending at once (a busy drum part schedules two per note).
pub const CAPACITY: usize = 128;
/// Most strikes travelling at once.
pub const LANDINGS: usize = 16;

/// Something to do at a time (core ns).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    /// Move the note's pose joints.
    Pose {
        /// When to start, ns.
        at_ns: u64,
        /// Index of the note in the note map.
        note: u8,
    },
    /// Start the note's strike down.
    StrikeDown {
        /// When to start, ns.
        at_ns: u64,
        /// Index of the note in the note map.
        note: u8,
        /// When the strike should land, ns.
        due_ns: u64,
        /// The striking joint.
        joint: u8,
    },
    /// Lift the stick back after the hold.
    StrikeUp {
        /// When to start, ns.
        at_ns: u64,
        /// The striking joint.
        joint: u8,
        /// Where it goes back to, rad.
        up: f64,
    },
}

impl Action {
    fn at_ns(&self) -> u64 {
        match *self {
            Action::Pose { at_ns, .. }
            | Action::StrikeDown { at_ns, .. }
            | Action::StrikeUp { at_ns, .. } => at_ns,
        }
    }
}

/// A strike on its way down, waiting to land.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Landing {
    /// Index of the note in the note map.
    pub note: u8,
    /// When it should land, ns.
    pub due_ns: u64,
    /// How long to stay down, ns.
    pub hold_ns: u64,
    /// The striking joint.
    pub joint: u8,
    /// The impact angle, rad.
    pub down: f64,
    /// Where the joint returns to, rad.
    pub up: f64,
}

/// Fixed-capacity storage of pending actions and travelling strikes.
#[derive(Debug, Clone)]
pub struct Schedule {
    actions: [Option<Action>; CAPACITY],
    landings: [Option<Landing>; LANDINGS],
}

impl Default for Schedule {
    fn default() -> Self {
        Self::new()
    }
}

impl Schedule {
    /// Nothing pending.
    pub fn new() -> Self {
        Self {
            actions: [None; CAPACITY],
            landings: [None; LANDINGS],
        }
    }

    /// Add an action; `false` when full (the caller reports the dropped note).
    pub fn push(&mut self, action: Action) -> bool {
        match self.actions.iter_mut().find(|a| a.is_none()) {
            Some(slot) => {
                *slot = Some(action);
                true
            }
            None => false,
        }
    }

    /// The earliest action due at `now_ns`, removed from the schedule.
    pub fn pop_due(&mut self, now_ns: u64) -> Option<Action> {
        let (i, _) = self
            .actions
            .iter()
            .enumerate()
            .filter_map(|(i, a)| a.map(|a| (i, a.at_ns())))
            .filter(|&(_, t)| t <= now_ns)
            .min_by_key(|&(_, t)| t)?;
        self.actions[i].take()
    }

    /// Track a strike until it lands; it replaces a strike of the same joint still travelling
    /// (that one was overridden and will not land). `false` when too many are travelling.
    pub fn expect_landing(&mut self, landing: Landing) -> bool {
        let same_joint = self
            .landings
            .iter()
            .position(|l| l.is_some_and(|l| l.joint == landing.joint));
        let free = same_joint.or_else(|| self.landings.iter().position(Option::is_none));
        match free.map(|i| &mut self.landings[i]) {
            Some(slot) => {
                *slot = Some(landing);
                true
            }
            None => false,
        }
    }

    /// Remove and return one travelling strike for which `landed` says yes.
    pub fn take_landed(&mut self, mut landed: impl FnMut(&Landing) -> bool) -> Option<Landing> {
        self.landings
            .iter_mut()
            .find(|l| l.as_ref().is_some_and(&mut landed))
            .and_then(Option::take)
    }

    /// Drop everything pending.
    pub fn clear(&mut self) {
        self.actions = [None; CAPACITY];
        self.landings = [None; LANDINGS];
    }

    /// Whether nothing is pending.
    pub fn is_empty(&self) -> bool {
        self.actions.iter().all(Option::is_none) && self.landings.iter().all(Option::is_none)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pops_in_time_order_only_when_due() {
        let mut s = Schedule::new();
        assert!(s.push(Action::Pose { at_ns: 30, note: 3 }));
        assert!(s.push(Action::Pose { at_ns: 10, note: 1 }));
        assert!(s.push(Action::Pose { at_ns: 20, note: 2 }));
        assert_eq!(s.pop_due(5), None);
        assert_eq!(s.pop_due(25), Some(Action::Pose { at_ns: 10, note: 1 }));
        assert_eq!(s.pop_due(25), Some(Action::Pose { at_ns: 20, note: 2 }));
        assert_eq!(s.pop_due(25), None);
        assert_eq!(s.pop_due(30), Some(Action::Pose { at_ns: 30, note: 3 }));
        assert!(s.is_empty());
    }

    #[test]
    fn full_schedule_refuses_instead_of_overwriting() {
        let mut s = Schedule::new();
        for i in 0..CAPACITY {
            assert!(s.push(Action::Pose {
                at_ns: i as u64,
                note: 0
            }));
        }
        assert!(!s.push(Action::Pose { at_ns: 0, note: 9 }));
        assert_eq!(s.pop_due(0), Some(Action::Pose { at_ns: 0, note: 0 }));
    }
}
