//! The spotters the beholder knows of: who said Hello in which epoch, who is
//! calibrated, who went silent.

use std::collections::BTreeMap;
use std::time::Duration;

/// A spotter the beholder knows of.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SpotterInfo {
    /// Its name from Hello.
    pub name: String,
    /// The epoch of its Hello (a restarted spotter has a new one).
    pub epoch: u64,
    /// Whether it has a pose (from Hello, then from every Status).
    pub calibrated: bool,
    /// When its last message arrived (the caller's monotonic time).
    pub last_seen: Duration,
    /// False once it was silent for longer than its timeout.
    pub online: bool,
    /// Its Hello message as received (recordings start with it).
    pub hello: Vec<u8>,
    /// Its last CameraPose message as received.
    pub camera_pose: Option<Vec<u8>>,
    /// Its image's width and height, pixels (from Hello; 0 until set).
    pub size_px: [u32; 2],
}

/// What a message other than Hello says of its sender.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Seen {
    /// A known spotter, online.
    Known,
    /// A known spotter that had gone offline and is back.
    BackOnline,
    /// A spotter that restarted and has not said Hello yet: its messages
    /// wait for the Hello.
    NewEpoch,
    /// Nobody said Hello with this id.
    Unknown,
}

/// The spotters by id.
#[derive(Debug, Clone, Default)]
pub struct Registry {
    spotters: BTreeMap<u16, SpotterInfo>,
}

impl Registry {
    /// A Hello (re)registers its sender; true when the sender is new or
    /// restarted (its epoch changed).
    pub fn hello(
        &mut self,
        id: u16,
        epoch: u64,
        name: &str,
        calibrated: bool,
        raw: Vec<u8>,
        at: Duration,
    ) -> bool {
        let new = self.spotters.get(&id).map(|s| s.epoch) != Some(epoch);
        let camera_pose = if new {
            None
        } else {
            self.spotters.get(&id).and_then(|s| s.camera_pose.clone())
        };
        self.spotters.insert(
            id,
            SpotterInfo {
                name: name.to_string(),
                epoch,
                calibrated,
                last_seen: at,
                online: true,
                hello: raw,
                camera_pose,
                size_px: [0, 0],
            },
        );
        new
    }

    /// Any other message from `id` in `epoch` at `at`.
    pub fn seen(&mut self, id: u16, epoch: u64, at: Duration) -> Seen {
        let Some(s) = self.spotters.get_mut(&id) else {
            return Seen::Unknown;
        };
        if s.epoch != epoch {
            return Seen::NewEpoch;
        }
        s.last_seen = at;
        if s.online {
            Seen::Known
        } else {
            s.online = true;
            Seen::BackOnline
        }
    }

    /// Marks as offline every online spotter silent for longer than its
    /// limit (`timeout` when calibrated, `idle_timeout` when not: an
    /// uncalibrated spotter sends only its Status once a second) and
    /// returns their ids.
    pub fn expire(&mut self, at: Duration, timeout: Duration, idle_timeout: Duration) -> Vec<u16> {
        let mut gone = Vec::new();
        for (id, s) in &mut self.spotters {
            let limit = if s.calibrated { timeout } else { idle_timeout };
            if s.online && at.saturating_sub(s.last_seen) > limit {
                s.online = false;
                gone.push(*id);
            }
        }
        gone
    }

    /// When [`Registry::expire`] with these limits next marks a spotter
    /// offline unless it is heard from: the first instant past the limit of
    /// the online spotter heard from longest ago. None with none online.
    pub fn next_expiry(&self, timeout: Duration, idle_timeout: Duration) -> Option<Duration> {
        self.spotters
            .values()
            .filter(|s| s.online)
            .map(|s| {
                let limit = if s.calibrated { timeout } else { idle_timeout };
                s.last_seen + limit + Duration::from_nanos(1)
            })
            .min()
    }

    /// The spotter `id`, if known.
    pub fn get(&self, id: u16) -> Option<&SpotterInfo> {
        self.spotters.get(&id)
    }

    /// The spotter `id`, if known, to change.
    pub fn get_mut(&mut self, id: u16) -> Option<&mut SpotterInfo> {
        self.spotters.get_mut(&id)
    }

    /// Every known spotter, by id.
    pub fn iter(&self) -> impl Iterator<Item = (u16, &SpotterInfo)> {
        self.spotters.iter().map(|(id, s)| (*id, s))
    }

    /// How many are known.
    pub fn len(&self) -> usize {
        self.spotters.len()
    }

    /// Whether none is known.
    pub fn is_empty(&self) -> bool {
        self.spotters.is_empty()
    }

    /// How many are online.
    pub fn online(&self) -> usize {
        self.spotters.values().filter(|s| s.online).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn hello_registers_and_a_new_epoch_is_new() {
        let mut r = Registry::default();
        assert!(r.hello(1, 10, "cam1", true, vec![1], MS));
        assert!(!r.hello(1, 10, "cam1", true, vec![1], 2 * MS));
        assert_eq!(r.seen(1, 10, 3 * MS), Seen::Known);
        assert_eq!(r.get(1).unwrap().last_seen, 3 * MS);
        // Restarted: its rays wait for the new Hello.
        assert_eq!(r.seen(1, 11, 4 * MS), Seen::NewEpoch);
        assert_eq!(r.get(1).unwrap().last_seen, 3 * MS);
        assert!(r.hello(1, 11, "cam1", false, vec![2], 5 * MS));
        assert_eq!(r.seen(2, 11, 5 * MS), Seen::Unknown);
        assert_eq!((r.len(), r.online()), (1, 1));
    }

    #[test]
    fn silence_past_the_timeout_goes_offline_and_a_message_brings_it_back() {
        let mut r = Registry::default();
        r.hello(1, 1, "calibrated", true, vec![], Duration::ZERO);
        r.hello(2, 1, "idle", false, vec![], Duration::ZERO);
        let timeout = 600 * MS;
        let idle = 3000 * MS;
        assert!(
            r.expire(600 * MS, timeout, idle).is_empty(),
            "not past it yet"
        );
        let due = r.next_expiry(timeout, idle).expect("two online");
        assert!(due > 600 * MS && due <= 601 * MS, "{due:?}");
        assert!(
            r.expire(due - Duration::from_nanos(1), timeout, idle)
                .is_empty()
        );
        assert_eq!(r.expire(due, timeout, idle), vec![1]);
        assert_eq!(
            r.next_expiry(timeout, idle),
            Some(idle + Duration::from_nanos(1))
        );
        assert!(r.expire(602 * MS, timeout, idle).is_empty(), "once");
        assert_eq!(r.online(), 1);
        assert_eq!(r.expire(3001 * MS, timeout, idle), vec![2]);
        assert_eq!(r.next_expiry(timeout, idle), None, "none online");
        assert_eq!(r.seen(1, 1, 3002 * MS), Seen::BackOnline);
        assert_eq!(r.seen(1, 1, 3003 * MS), Seen::Known);
        assert_eq!(r.online(), 1);
    }

    #[test]
    fn a_repeated_hello_keeps_the_camera_pose_and_a_restart_forgets_it() {
        let mut r = Registry::default();
        r.hello(1, 1, "cam1", true, vec![], Duration::ZERO);
        r.get_mut(1).unwrap().camera_pose = Some(vec![7]);
        r.hello(1, 1, "cam1", true, vec![], MS);
        assert_eq!(r.get(1).unwrap().camera_pose, Some(vec![7]));
        r.hello(1, 2, "cam1", true, vec![], 2 * MS);
        assert_eq!(r.get(1).unwrap().camera_pose, None);
    }
}
