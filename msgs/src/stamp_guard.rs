//! The time rules of a node's input stream: which data stamps a node takes.
//!
//! Every input a node orders by time (the plant's wrench, the odometry of
//! behaviour and flight_control, the rate Imu of flight_control and
//! haltere_sensing, the NavCommand) goes through one [`StampGuard`]:
//!
//! * the first stamp starts the time base;
//! * a stamp **at or before** the last accepted one (a repeat, or a step
//!   back of at most `reset_gap`) is rejected ([`StampRejected::NotIncreasing`]);
//! * a stamp **more than `reset_gap` away** from the last accepted one,
//!   forward *or* back (hours ahead, a restarted source), is only a
//!   candidate new time base: it is rejected
//!   ([`StampRejected::Unconfirmed`]) until `confirm` consecutive samples
//!   (the candidate included) continue it, each later than the previous
//!   one and by at most `reset_gap`, with no sample of the current base
//!   between them. The `confirm`-th is accepted as [`Stamped::Jumped`] and
//!   the base moves there;
//! * a sample of the current base (later than the last, by at most
//!   `reset_gap`) is accepted and drops any candidate.
//!
//! So a few stray samples stamped hours ahead (or a burst interleaved with
//! the real stream) never take over the time base, while a source that
//! really jumped (a bag skipped forward, a plant restarted without
//! `/clock`) is followed after `confirm − 1` lost samples. A backward
//! `/clock` (a sim restart) is not this type's business: the node resets
//! its stage, guards included, at once (`haltere_ros::clock::ClockJumps`).
//!
//! The defaults ([`StampPolicy::default`]): `reset_gap` 1 s, the
//! `stream.reset_gap` of `haltere_sensing` and 2 × the plant's free-run
//! `wrench_timeout_s`; `confirm` 5: at the slowest stream this guards
//! (`/haltere/imu`, 200 Hz) 25 ms of samples lost on a real jump, and a
//! hostile peer must win 5 races in a row against a 200 Hz to 1 kHz stream
//! to move the base. Stamps are nanoseconds of sim (or wall) time.

/// `reset_gap` and `confirm` of a [`StampGuard`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StampPolicy {
    /// A stamp further than this from the last accepted one is a jump, ns.
    pub reset_gap_ns: i64,
    /// Consecutive samples (≥ 1, the jumping one included) that confirm a
    /// jump before the guard accepts it.
    pub confirm: u32,
}

impl Default for StampPolicy {
    fn default() -> Self {
        Self {
            reset_gap_ns: 1_000_000_000,
            confirm: 5,
        }
    }
}

impl StampPolicy {
    /// The default `confirm` with a reset gap of `reset_gap_s` seconds
    /// (at least 1 ns).
    pub fn with_reset_gap_s(reset_gap_s: f64) -> Self {
        Self {
            reset_gap_ns: ((reset_gap_s * 1e9).round() as i64).max(1),
            ..Self::default()
        }
    }
}

/// What the guard did with an accepted stamp.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stamped {
    /// The first stamp: it starts the time base.
    First,
    /// Later than the last, by at most `reset_gap`.
    Next,
    /// A jump of `from_ns → to_ns` (more than `reset_gap`, either way),
    /// confirmed by `confirm` consecutive samples: the base moved; the
    /// caller restarts whatever integrates over time.
    Jumped { from_ns: i64, to_ns: i64 },
}

/// Why a stamp was rejected; the guard's time base is unchanged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum StampRejected {
    #[error("stamp {t_ns} ns is not later than the last accepted one ({last_ns} ns)")]
    NotIncreasing { t_ns: i64, last_ns: i64 },
    #[error(
        "stamp {t_ns} ns jumps {jump_s:.3} s from the last accepted one ({last_ns} ns): \
         more than the reset gap, unconfirmed ({seen} of {confirm} consecutive samples)",
        jump_s = (*t_ns as f64 - *last_ns as f64) * 1e-9
    )]
    Unconfirmed {
        t_ns: i64,
        last_ns: i64,
        seen: u32,
        confirm: u32,
    },
}

/// A candidate new time base: its latest stamp and how many samples it has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Candidate {
    last_ns: i64,
    seen: u32,
}

/// The time rules of one input stream (see the module docs).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StampGuard {
    policy: StampPolicy,
    last_ns: Option<i64>,
    candidate: Option<Candidate>,
}

impl StampGuard {
    /// A guard with `policy` (`confirm` is taken as at least 1).
    pub fn new(policy: StampPolicy) -> Self {
        Self {
            policy: StampPolicy {
                confirm: policy.confirm.max(1),
                reset_gap_ns: policy.reset_gap_ns.max(1),
            },
            last_ns: None,
            candidate: None,
        }
    }

    pub fn policy(&self) -> StampPolicy {
        self.policy
    }

    /// The last accepted stamp, ns.
    pub fn last_ns(&self) -> Option<i64> {
        self.last_ns
    }

    /// Forgets the time base (a `/clock` jump back: the next stamp is first).
    pub fn reset(&mut self) {
        self.last_ns = None;
        self.candidate = None;
    }

    /// Whether `t_ns` would be accepted, without changing the guard.
    pub fn peek(&self, t_ns: i64) -> Result<Stamped, StampRejected> {
        self.clone().check(t_ns)
    }

    /// Applies the rules to `t_ns` (and remembers it when accepted).
    pub fn check(&mut self, t_ns: i64) -> Result<Stamped, StampRejected> {
        let Some(last) = self.last_ns else {
            self.last_ns = Some(t_ns);
            return Ok(Stamped::First);
        };
        let gap = self.policy.reset_gap_ns;
        let d = t_ns.saturating_sub(last);
        if d > 0 && d <= gap {
            self.last_ns = Some(t_ns);
            self.candidate = None;
            return Ok(Stamped::Next);
        }
        if d <= 0 && d >= -gap {
            return Err(StampRejected::NotIncreasing {
                t_ns,
                last_ns: last,
            });
        }
        // More than the reset gap away: a candidate new base.
        let seen = match self.candidate {
            Some(c) if t_ns > c.last_ns && t_ns.saturating_sub(c.last_ns) <= gap => c.seen + 1,
            _ => 1,
        };
        if seen >= self.policy.confirm {
            self.last_ns = Some(t_ns);
            self.candidate = None;
            return Ok(Stamped::Jumped {
                from_ns: last,
                to_ns: t_ns,
            });
        }
        self.candidate = Some(Candidate {
            last_ns: t_ns,
            seen,
        });
        Err(StampRejected::Unconfirmed {
            t_ns,
            last_ns: last,
            seen,
            confirm: self.policy.confirm,
        })
    }
}

impl Default for StampGuard {
    fn default() -> Self {
        Self::new(StampPolicy::default())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const MS: i64 = 1_000_000;
    const HOUR: i64 = 3_600_000_000_000;

    #[test]
    fn increasing_stamps_pass_repeats_and_steps_back_do_not() {
        let mut g = StampGuard::default();
        assert_eq!(g.check(10 * MS), Ok(Stamped::First));
        assert_eq!(g.check(11 * MS), Ok(Stamped::Next));
        assert_eq!(
            g.check(11 * MS),
            Err(StampRejected::NotIncreasing {
                t_ns: 11 * MS,
                last_ns: 11 * MS
            })
        );
        assert!(matches!(
            g.check(5 * MS),
            Err(StampRejected::NotIncreasing { .. })
        ));
        // A rejected stamp changed nothing.
        assert_eq!(g.last_ns(), Some(11 * MS));
        assert_eq!(g.check(12 * MS), Ok(Stamped::Next));
        // Exactly the reset gap is still the same base.
        assert_eq!(g.check(1012 * MS), Ok(Stamped::Next));
    }

    #[test]
    fn stray_samples_hours_ahead_never_take_over() {
        let mut g = StampGuard::default();
        g.check(0).unwrap();
        // One stray sample in every four, for a long time.
        let mut t = 0;
        for k in 0..1000 {
            if k % 4 == 3 {
                let e = g.check(HOUR + k * MS).unwrap_err();
                assert!(
                    matches!(e, StampRejected::Unconfirmed { seen: 1, .. }),
                    "{e}"
                );
                assert!(e.to_string().contains("jumps 3600."), "{e}");
            } else {
                t += MS;
                assert_eq!(g.check(t), Ok(Stamped::Next));
            }
        }
        // Four strays in a row are not enough either.
        for k in 0..4 {
            assert!(g.check(HOUR + (2000 + k) * MS).is_err());
        }
        assert_eq!(g.check(t + MS), Ok(Stamped::Next));
        assert_eq!(g.last_ns(), Some(t + MS));
    }

    #[test]
    fn a_real_jump_is_followed_after_confirm_samples_either_way() {
        for to in [HOUR, -HOUR, 1_100 * MS, -1_100 * MS] {
            let mut g = StampGuard::default();
            g.check(3 * HOUR).unwrap();
            g.check(3 * HOUR + MS).unwrap();
            let base = 3 * HOUR + to;
            for k in 0..4 {
                assert!(g.check(base + k * MS).is_err());
            }
            assert_eq!(
                g.check(base + 4 * MS),
                Ok(Stamped::Jumped {
                    from_ns: 3 * HOUR + MS,
                    to_ns: base + 4 * MS
                })
            );
            assert_eq!(g.check(base + 5 * MS), Ok(Stamped::Next));
        }
    }

    #[test]
    fn a_candidate_must_itself_increase_within_the_gap() {
        let mut g = StampGuard::new(StampPolicy {
            reset_gap_ns: 1000,
            confirm: 3,
        });
        g.check(0).unwrap();
        g.check(10_000).unwrap_err();
        g.check(10_000).unwrap_err(); // repeat: starts again at 1
        g.check(10_500).unwrap_err(); // 2
        g.check(20_000).unwrap_err(); // too far from the candidate: 1
        g.check(20_001).unwrap_err(); // 2
        assert!(matches!(g.check(20_002), Ok(Stamped::Jumped { .. })));
    }

    #[test]
    fn reset_forgets_the_base_and_confirm_one_follows_at_once() {
        let mut g = StampGuard::default();
        g.check(HOUR).unwrap();
        g.reset();
        assert_eq!(g.check(0), Ok(Stamped::First));
        let mut g = StampGuard::new(StampPolicy {
            reset_gap_ns: 10,
            confirm: 0,
        });
        assert_eq!(g.policy().confirm, 1);
        g.check(0).unwrap();
        assert!(matches!(g.check(HOUR), Ok(Stamped::Jumped { .. })));
        assert_eq!(StampPolicy::with_reset_gap_s(0.5).reset_gap_ns, 500 * MS);
    }

    #[test]
    fn extreme_stamps_do_not_overflow() {
        let mut g = StampGuard::default();
        g.check(i64::MIN).unwrap();
        assert!(g.check(i64::MAX).is_err());
        assert!(g.peek(i64::MIN).is_err());
        assert_eq!(g.check(i64::MIN + 1), Ok(Stamped::Next));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        /// Whatever strays are mixed in (up to confirm − 1 in a row), the
        /// guard accepts exactly the clean stream's samples, and its base
        /// is the clean stream's.
        #[test]
        fn interleaved_strays_leave_the_clean_stream_as_it_was(
            steps in proptest::collection::vec(1i64..=50 * MS, 1..200),
            strays in proptest::collection::vec(
                (0usize..200, 1usize..5, -100 * HOUR..100 * HOUR, 0u8..3), 0..40),
        ) {
            let mut clean = Vec::new();
            let mut t = 7 * HOUR;
            for s in &steps {
                t += s;
                clean.push(t);
            }
            // Insert runs of strays (fewer than `confirm`) between clean samples.
            let mut mixed: Vec<(i64, bool)> = clean.iter().map(|&t| (t, true)).collect();
            // Positions in the clean stream, distinct, inserted back to front
            // so that the sample before each run is a clean one.
            let mut runs: Vec<_> = strays
                .into_iter()
                .map(|(at, n, offset, kind)| ((at % clean.len()).max(1), n, offset, kind))
                .collect();
            runs.sort_by_key(|r| std::cmp::Reverse(r.0));
            runs.dedup_by_key(|r| r.0);
            for (at, n, offset, kind) in runs {
                let run: Vec<(i64, bool)> = (0..n as i64)
                    .map(|k| {
                        let base = mixed[at - 1].0;
                        let v = match kind {
                            0 => base,                          // repeat
                            1 => base - (k + 1) * MS,           // backwards
                            _ => base + 2 * HOUR + offset.abs() + k, // far ahead
                        };
                        (v, false)
                    })
                    .collect();
                mixed.splice(at..at, run);
            }
            let mut g = StampGuard::default();
            let mut accepted = Vec::new();
            for (t, is_clean) in &mixed {
                match g.check(*t) {
                    Ok(s) => {
                        prop_assert!(*is_clean, "stray {t} accepted as {s:?}");
                        prop_assert!(!matches!(s, Stamped::Jumped { .. }), "a jump");
                        accepted.push(*t);
                    }
                    Err(e) => prop_assert!(!is_clean, "clean {t} rejected: {e}"),
                }
            }
            prop_assert_eq!(accepted, clean);
        }

        /// Accepted stamps only ever increase, unless a jump was confirmed.
        #[test]
        fn accepted_stamps_increase_between_jumps(
            stamps in proptest::collection::vec(-10 * HOUR..10 * HOUR, 1..300),
        ) {
            let mut g = StampGuard::default();
            let mut last: Option<i64> = None;
            for t in stamps {
                if let Ok(s) = g.check(t) {
                    match (s, last) {
                        (Stamped::Next, Some(l)) => prop_assert!(t > l && t - l <= 1_000_000_000),
                        (Stamped::Jumped { from_ns, .. }, Some(l)) => prop_assert_eq!(from_ns, l),
                        (Stamped::First, None) => {}
                        (s, l) => prop_assert!(false, "{s:?} after {l:?}"),
                    }
                    last = Some(t);
                }
            }
        }
    }
}
