//! Sharded campaigns for a cluster's scheduler (Slurm job arrays, Kubernetes
//! Indexed Jobs): shard `i` of `n` flies a contiguous slice of the arenas and
//! writes a [`ShardFile`]; [`merge`] checks a complete set of shard files and
//! reduces them to the [`CampaignReport`] the unsharded campaign gives, bit
//! for bit.
//!
//! Why the merge is exact:
//! * a flight depends only on its arena seed (`seed + i`, whatever the
//!   sharding) and its mode;
//! * a shard file stores every `f64` of its flights as its IEEE-754 bit
//!   pattern (a JSON integer), so reading it back gives the same bits;
//! * [`crate::campaign::reduce`] runs once, sequentially, over the flights in
//!   arena order, for the unsharded campaign as for the merge.
//!
//! A shard file names its campaign by [`campaign_id`]: SHA-256 (FIPS 180-4)
//! of the code version and the whole serialized [`CampaignSpec`], so that
//! shards of different campaigns (any option, any config field, any build)
//! are never merged. Files are written to a temporary name and renamed
//! ([`write_atomic`]), so a half-written shard never looks finished.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use thiserror::Error;

use crate::campaign::{fly_arenas, reduce, CampaignReport, CampaignSpec, FlownRun, RunRecord};
use crate::runner::{FeedbackMode, HaltereCalibration, SimError};
use crate::summary::Saccade;

/// The `format` field of a shard file.
pub const FORMAT: &str = "haltere-campaign-shard";
/// Bumped whenever the layout of [`ShardFile`] changes.
pub const FORMAT_VERSION: u32 = 1;

/// Slice `index` (0-based) of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShardSpec {
    pub index: usize,
    pub count: usize,
}

/// A bad shard request, an unreadable or inconsistent shard file.
#[derive(Debug, Error)]
pub enum ShardError {
    #[error("{0}")]
    Spec(String),
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: not a campaign shard file: {reason}", path.display())]
    Bad { path: PathBuf, reason: String },
}

impl ShardSpec {
    pub fn new(index: usize, count: usize) -> Result<Self, ShardError> {
        if count == 0 {
            return Err(ShardError::Spec("shard count must be at least 1".into()));
        }
        if index >= count {
            return Err(ShardError::Spec(format!(
                "shard index {index} out of range 0..{count} (indices are 0-based)"
            )));
        }
        Ok(Self { index, count })
    }

    /// The arena indices of this slice: `⌊i·A/n⌋ .. ⌊(i+1)·A/n⌋`. The slices
    /// of `0..n` partition `0..arenas` in order, sizes differing by at most
    /// one; with more shards than arenas some slices are empty.
    pub fn arenas(&self, arenas: usize) -> Range<usize> {
        self.slice(arenas)
    }

    /// This slice of any `0..items` (the arenas of a campaign, the points of
    /// a design study): `⌊i·items/n⌋ .. ⌊(i+1)·items/n⌋`.
    pub fn slice(&self, items: usize) -> Range<usize> {
        let cut = |k: usize| (k as u128 * items as u128 / self.count as u128) as usize;
        cut(self.index)..cut(self.index + 1)
    }

    /// `shard-I-of-N.json`, `I` zero-padded to the width of `N`.
    pub fn file_name(&self) -> String {
        let w = self.count.to_string().len();
        format!("shard-{:0w$}-of-{}.json", self.index, self.count)
    }
}

impl std::fmt::Display for ShardSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// What `--shard` asks for: a fixed `I/N`, or `auto` (from the scheduler's
/// environment, [`ShardRequest::resolve`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShardRequest {
    Fixed(ShardSpec),
    Auto,
}

impl FromStr for ShardRequest {
    type Err = ShardError;
    fn from_str(s: &str) -> Result<Self, ShardError> {
        if s == "auto" {
            return Ok(Self::Auto);
        }
        let bad = || ShardError::Spec(format!("expected I/N (0 ≤ I < N) or auto, got {s:?}"));
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let i = i.trim().parse().map_err(|_| bad())?;
        let n = n.trim().parse().map_err(|_| bad())?;
        ShardSpec::new(i, n).map(Self::Fixed)
    }
}

impl ShardRequest {
    /// The shard to run. `auto` reads, in this order:
    /// * `JOB_COMPLETION_INDEX` (Kubernetes Indexed Job, 0-based) with
    ///   `count` (the Job's `completions`; required);
    /// * `SLURM_ARRAY_TASK_ID`: with `count`, the task id is the index
    ///   (`--array=0-(N-1)`, any subset of it may be re-submitted); without,
    ///   the count is `SLURM_ARRAY_TASK_COUNT` and the index is the task id
    ///   minus `SLURM_ARRAY_TASK_MIN` (a step-1 range such as `1-4`).
    pub fn resolve(
        self,
        count: Option<usize>,
        env: &dyn Fn(&str) -> Option<String>,
    ) -> Result<ShardSpec, ShardError> {
        let var = |name: &str| -> Result<Option<usize>, ShardError> {
            env(name)
                .map(|v| {
                    v.trim().parse::<usize>().map_err(|_| {
                        ShardError::Spec(format!("{name}={v:?} is not a non-negative integer"))
                    })
                })
                .transpose()
        };
        match self {
            Self::Fixed(s) => match count {
                Some(c) if c != s.count => Err(ShardError::Spec(format!(
                    "--shard {s} disagrees with the shard count {c}"
                ))),
                _ => Ok(s),
            },
            Self::Auto => {
                if let Some(i) = var("JOB_COMPLETION_INDEX")? {
                    let n = count.ok_or_else(|| {
                        ShardError::Spec(
                            "JOB_COMPLETION_INDEX is set but the shard count is not given \
                             (--shard-count, the Job's completions)"
                                .into(),
                        )
                    })?;
                    return ShardSpec::new(i, n);
                }
                let Some(id) = var("SLURM_ARRAY_TASK_ID")? else {
                    return Err(ShardError::Spec(
                        "--shard auto: neither SLURM_ARRAY_TASK_ID (Slurm job array) nor \
                         JOB_COMPLETION_INDEX (Kubernetes Indexed Job) is set"
                            .into(),
                    ));
                };
                if let Some(n) = count {
                    return ShardSpec::new(id, n);
                }
                let n = var("SLURM_ARRAY_TASK_COUNT")?.ok_or_else(|| {
                    ShardError::Spec(
                        "SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not".into(),
                    )
                })?;
                let min = var("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
                let max = var("SLURM_ARRAY_TASK_MAX")?.unwrap_or(min + n.saturating_sub(1));
                if max + 1 != min + n || id < min {
                    return Err(ShardError::Spec(format!(
                        "the Slurm array is not a step-1 range (task {id} of {n}, ids {min}..={max}); \
                         submit --array=0-{} or give the shard count",
                        n.saturating_sub(1)
                    )));
                }
                ShardSpec::new(id - min, n)
            }
        }
    }
}

/// SHA-256 (FIPS 180-4) of `data`.
pub fn sha256(data: &[u8]) -> [u8; 32] {
    const K: [u32; 64] = [
        0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4,
        0xab1c5ed5, 0xd807aa98, 0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe,
        0x9bdc06a7, 0xc19bf174, 0xe49b69c1, 0xefbe4786, 0x0fc19dc6, 0x240ca1cc, 0x2de92c6f,
        0x4a7484aa, 0x5cb0a9dc, 0x76f988da, 0x983e5152, 0xa831c66d, 0xb00327c8, 0xbf597fc7,
        0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967, 0x27b70a85, 0x2e1b2138, 0x4d2c6dfc,
        0x53380d13, 0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85, 0xa2bfe8a1, 0xa81a664b,
        0xc24b8b70, 0xc76c51a3, 0xd192e819, 0xd6990624, 0xf40e3585, 0x106aa070, 0x19a4c116,
        0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a, 0x5b9cca4f, 0x682e6ff3,
        0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7,
        0xc67178f2,
    ];
    let mut h: [u32; 8] = [
        0x6a09e667, 0xbb67ae85, 0x3c6ef372, 0xa54ff53a, 0x510e527f, 0x9b05688c, 0x1f83d9ab,
        0x5be0cd19,
    ];
    let mut msg = data.to_vec();
    msg.push(0x80);
    while msg.len() % 64 != 56 {
        msg.push(0);
    }
    msg.extend_from_slice(&((data.len() as u64).wrapping_mul(8)).to_be_bytes());
    for block in msg.chunks_exact(64) {
        let mut w = [0u32; 64];
        for (t, word) in block.chunks_exact(4).enumerate() {
            w[t] = u32::from_be_bytes([word[0], word[1], word[2], word[3]]);
        }
        for t in 16..64 {
            let s0 = w[t - 15].rotate_right(7) ^ w[t - 15].rotate_right(18) ^ (w[t - 15] >> 3);
            let s1 = w[t - 2].rotate_right(17) ^ w[t - 2].rotate_right(19) ^ (w[t - 2] >> 10);
            w[t] = w[t - 16]
                .wrapping_add(s0)
                .wrapping_add(w[t - 7])
                .wrapping_add(s1);
        }
        let [mut a, mut b, mut c, mut d, mut e, mut f, mut g, mut hh] = h;
        for t in 0..64 {
            let s1 = e.rotate_right(6) ^ e.rotate_right(11) ^ e.rotate_right(25);
            let ch = (e & f) ^ (!e & g);
            let t1 = hh
                .wrapping_add(s1)
                .wrapping_add(ch)
                .wrapping_add(K[t])
                .wrapping_add(w[t]);
            let s0 = a.rotate_right(2) ^ a.rotate_right(13) ^ a.rotate_right(22);
            let maj = (a & b) ^ (a & c) ^ (b & c);
            let t2 = s0.wrapping_add(maj);
            hh = g;
            g = f;
            f = e;
            e = d.wrapping_add(t1);
            d = c;
            c = b;
            b = a;
            a = t1.wrapping_add(t2);
        }
        for (x, y) in h.iter_mut().zip([a, b, c, d, e, f, g, hh]) {
            *x = x.wrapping_add(y);
        }
    }
    let mut out = [0u8; 32];
    for (o, x) in out.chunks_exact_mut(4).zip(h) {
        o.copy_from_slice(&x.to_be_bytes());
    }
    out
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The campaign's identity: SHA-256 (hex) of the shard format, the code
/// version and the JSON of the whole spec (arenas, seed, modes, generator and
/// every field of the flight config), so any new option is covered.
pub fn campaign_id(spec: &CampaignSpec, code_version: &str) -> String {
    let json = serde_json::to_string(spec).expect("a CampaignSpec serializes to JSON");
    hex(&sha256(
        format!("{FORMAT}/{FORMAT_VERSION}\n{code_version}\n{json}").as_bytes(),
    ))
}

/// An `f64` stored as its IEEE-754 bits, so that it reads back exactly
/// (NaN payloads and signs included).
#[derive(Debug, Clone, Copy)]
struct Bits(f64);

impl Serialize for Bits {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u64(self.0.to_bits())
    }
}

impl<'de> Deserialize<'de> for Bits {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        u64::deserialize(d).map(|b| Bits(f64::from_bits(b)))
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct WireSaccade {
    start_s: Bits,
    peak_yaw_rate_rad_s: Bits,
    duration_s: Bits,
    heading_change_rad: Bits,
    peak_yaw_accel_rad_s2: Bits,
}

/// A [`FlownRun`] as stored (floats as bits). The conversions destructure
/// every field, so a field added to [`RunRecord`] or [`Saccade`] does not
/// compile until it is stored here too.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct WireRun {
    arena_seed: u64,
    feedback: FeedbackMode,
    outcome: String,
    end_time_s: Bits,
    time_to_target_s: Option<Bits>,
    min_obstacle_clearance_m: Bits,
    max_body_rate_rad_s: Bits,
    haltere_relative_error: [Bits; 3],
    haltere_relative_error_dynamic: Bits,
    saccades: usize,
    max_reversals_in_1_s: usize,
    dithers: bool,
    saccade_list: Vec<WireSaccade>,
    wall_s: f64,
}

impl From<&FlownRun> for WireRun {
    fn from(r: &FlownRun) -> Self {
        let RunRecord {
            arena_seed,
            feedback,
            outcome,
            end_time_s,
            time_to_target_s,
            min_obstacle_clearance_m,
            max_body_rate_rad_s,
            haltere_relative_error,
            haltere_relative_error_dynamic,
            saccades,
            max_reversals_in_1_s,
            dithers,
        } = r.record.clone();
        Self {
            arena_seed,
            feedback,
            outcome,
            end_time_s: Bits(end_time_s),
            time_to_target_s: time_to_target_s.map(Bits),
            min_obstacle_clearance_m: Bits(min_obstacle_clearance_m),
            max_body_rate_rad_s: Bits(max_body_rate_rad_s),
            haltere_relative_error: haltere_relative_error.map(Bits),
            haltere_relative_error_dynamic: Bits(haltere_relative_error_dynamic),
            saccades,
            max_reversals_in_1_s,
            dithers,
            saccade_list: r
                .saccades
                .iter()
                .map(|s| {
                    let Saccade {
                        start_s,
                        peak_yaw_rate_rad_s,
                        duration_s,
                        heading_change_rad,
                        peak_yaw_accel_rad_s2,
                    } = *s;
                    WireSaccade {
                        start_s: Bits(start_s),
                        peak_yaw_rate_rad_s: Bits(peak_yaw_rate_rad_s),
                        duration_s: Bits(duration_s),
                        heading_change_rad: Bits(heading_change_rad),
                        peak_yaw_accel_rad_s2: Bits(peak_yaw_accel_rad_s2),
                    }
                })
                .collect(),
            wall_s: r.wall_s,
        }
    }
}

impl From<&WireRun> for FlownRun {
    fn from(w: &WireRun) -> Self {
        let WireRun {
            arena_seed,
            feedback,
            outcome,
            end_time_s,
            time_to_target_s,
            min_obstacle_clearance_m,
            max_body_rate_rad_s,
            haltere_relative_error,
            haltere_relative_error_dynamic,
            saccades,
            max_reversals_in_1_s,
            dithers,
            saccade_list,
            wall_s,
        } = w.clone();
        Self {
            record: RunRecord {
                arena_seed,
                feedback,
                outcome,
                end_time_s: end_time_s.0,
                time_to_target_s: time_to_target_s.map(|b| b.0),
                min_obstacle_clearance_m: min_obstacle_clearance_m.0,
                max_body_rate_rad_s: max_body_rate_rad_s.0,
                haltere_relative_error: haltere_relative_error.map(|b| b.0),
                haltere_relative_error_dynamic: haltere_relative_error_dynamic.0,
                saccades,
                max_reversals_in_1_s,
                dithers,
            },
            saccades: saccade_list
                .iter()
                .map(|s| Saccade {
                    start_s: s.start_s.0,
                    peak_yaw_rate_rad_s: s.peak_yaw_rate_rad_s.0,
                    duration_s: s.duration_s.0,
                    heading_change_rad: s.heading_change_rad.0,
                    peak_yaw_accel_rad_s2: s.peak_yaw_accel_rad_s2.0,
                })
                .collect(),
            wall_s,
        }
    }
}

/// The partial result of one shard.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShardFile {
    pub format: String,
    pub format_version: u32,
    /// [`campaign_id`] of the campaign this shard belongs to.
    pub campaign_id: String,
    pub code_version: String,
    pub shard: ShardSpec,
    /// The campaign's size, first seed and modes (also inside the hash).
    pub arenas: usize,
    pub first_seed: u64,
    pub modes: Vec<FeedbackMode>,
    /// Name of the rate decoder (for the merge's summary line).
    pub decoder: String,
    /// `shard.arenas(arenas)`.
    pub arena_range: [usize; 2],
    /// Wall-clock time of this shard, s.
    pub wall_s: f64,
    runs: Vec<WireRun>,
}

impl ShardFile {
    /// One line naming the campaign, for messages.
    pub fn describe(&self) -> String {
        let modes: Vec<&str> = self.modes.iter().map(|m| m.name()).collect();
        format!(
            "campaign {} ({} arenas from seed {}, modes {}, {} decoder; code {})",
            &self.campaign_id[..self.campaign_id.len().min(16)],
            self.arenas,
            self.first_seed,
            modes.join(","),
            self.decoder,
            self.code_version
        )
    }

    /// The flights, after checking that they are exactly this shard's slice
    /// (seeds and modes in order).
    pub fn flights(&self) -> Result<Vec<FlownRun>, String> {
        if self.format != FORMAT || self.format_version != FORMAT_VERSION {
            return Err(format!(
                "format {} version {}, expected {FORMAT} version {FORMAT_VERSION}",
                self.format, self.format_version
            ));
        }
        let spec = ShardSpec::new(self.shard.index, self.shard.count).map_err(|e| e.to_string())?;
        let range = spec.arenas(self.arenas);
        if self.arena_range != [range.start, range.end] {
            return Err(format!(
                "arena range {:?} is not slice {spec} of {} arenas ({range:?})",
                self.arena_range, self.arenas
            ));
        }
        let expected = range.len() * self.modes.len();
        if self.runs.len() != expected {
            return Err(format!(
                "{} flights, expected {expected} ({} arenas × {} modes)",
                self.runs.len(),
                range.len(),
                self.modes.len()
            ));
        }
        let want = range.flat_map(|i| {
            self.modes
                .iter()
                .map(move |m| (self.first_seed + i as u64, *m))
        });
        for (k, (r, (seed, mode))) in self.runs.iter().zip(want).enumerate() {
            if r.arena_seed != seed || r.feedback != mode {
                return Err(format!(
                    "flight {k} is seed {} mode {}, expected seed {seed} mode {}",
                    r.arena_seed,
                    r.feedback.name(),
                    mode.name()
                ));
            }
        }
        Ok(self.runs.iter().map(FlownRun::from).collect())
    }
}

/// Flies shard `shard` of the campaign (no calibration for an empty slice).
pub fn run_shard(
    spec: &CampaignSpec,
    shard: ShardSpec,
    code_version: &str,
    progress: &(dyn Fn() + Sync),
) -> Result<ShardFile, SimError> {
    let t0 = std::time::Instant::now();
    let range = shard.arenas(spec.arenas);
    let runs = if range.is_empty() {
        Vec::new()
    } else {
        let cal = HaltereCalibration::compute(&spec.config)?;
        fly_arenas(spec, &cal, range.clone(), progress)?
    };
    Ok(ShardFile {
        format: FORMAT.into(),
        format_version: FORMAT_VERSION,
        campaign_id: campaign_id(spec, code_version),
        code_version: code_version.into(),
        shard,
        arenas: spec.arenas,
        first_seed: spec.seed,
        modes: spec.modes.clone(),
        decoder: spec.config.decoder.name().into(),
        arena_range: [range.start, range.end],
        wall_s: t0.elapsed().as_secs_f64(),
        runs: runs.iter().map(WireRun::from).collect(),
    })
}

/// Writes `bytes` to `path` through a temporary file in the same directory
/// (flushed to disk, then renamed over `path`), creating the directory: a
/// reader sees the old file or the whole new one, never a part.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ShardError> {
    use std::io::Write;
    let io = |source| ShardError::Io {
        path: path.to_path_buf(),
        source,
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&dir).map_err(io)?;
    let name = path
        .file_name()
        .ok_or_else(|| io(std::io::Error::other("no file name")))?;
    let tmp = dir.join(format!(
        ".{}.tmp-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(io)
}

/// Writes the shard file into `dir` (as [`ShardSpec::file_name`]) and
/// returns its path.
pub fn write_shard(dir: &Path, file: &ShardFile) -> Result<PathBuf, ShardError> {
    let path = dir.join(file.shard.file_name());
    let text = serde_json::to_string(file).expect("a ShardFile serializes to JSON");
    write_atomic(&path, (text + "\n").as_bytes())?;
    Ok(path)
}

/// Reads and checks one shard file.
pub fn read_shard(path: &Path) -> Result<ShardFile, ShardError> {
    let text = std::fs::read_to_string(path).map_err(|source| ShardError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |reason: String| ShardError::Bad {
        path: path.to_path_buf(),
        reason,
    };
    let file: ShardFile = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
    file.flights().map_err(bad)?;
    Ok(file)
}

/// What is in a shard's place in `dir`.
#[derive(Debug)]
pub enum Existing {
    /// Nothing yet.
    Absent,
    /// A complete shard file of this campaign: nothing to fly.
    Finished(Box<ShardFile>),
    /// A file that is not a finished shard of this campaign (why).
    Stale(String),
}

/// Whether shard `shard` of the campaign `campaign_id` is already finished
/// in `dir` (a re-submitted job array reuses it).
pub fn existing_shard(dir: &Path, campaign_id: &str, shard: ShardSpec) -> Existing {
    let path = dir.join(shard.file_name());
    if !path.exists() {
        return Existing::Absent;
    }
    match read_shard(&path) {
        Err(e) => Existing::Stale(e.to_string()),
        Ok(f) if f.campaign_id != campaign_id => Existing::Stale(format!(
            "{} belongs to {}, not to campaign {}",
            path.display(),
            f.describe(),
            &campaign_id[..16]
        )),
        Ok(f) if f.shard != shard => Existing::Stale(format!(
            "{} holds shard {}, not {shard}",
            path.display(),
            f.shard
        )),
        Ok(f) => Existing::Finished(Box::new(f)),
    }
}

/// Why the merge refused; each names the files concerned.
#[derive(Debug, Error)]
pub enum MergeError {
    #[error("no shard files (shard-I-of-N.json) in {}", .0.display())]
    NoShards(PathBuf),
    #[error(transparent)]
    Shard(#[from] ShardError),
    #[error(
        "shards of different campaigns:\n  {}: {}\n  {}: {}",
        .a.display(), .a_desc, .b.display(), .b_desc
    )]
    DifferentCampaigns {
        a: PathBuf,
        a_desc: String,
        b: PathBuf,
        b_desc: String,
    },
    #[error(
        "shards of different splits: {} is one of {}, {} one of {}",
        .a.display(), .a_count, .b.display(), .b_count
    )]
    DifferentCounts {
        a: PathBuf,
        a_count: usize,
        b: PathBuf,
        b_count: usize,
    },
    #[error("shard {shard} given twice: {} and {}", .a.display(), .b.display())]
    Duplicate {
        shard: ShardSpec,
        a: PathBuf,
        b: PathBuf,
    },
    #[error(
        "{} of {count} shards missing: {} (have {})",
        .missing.len(), .missing.join(", "), .have.join(", ")
    )]
    Missing {
        count: usize,
        missing: Vec<String>,
        have: Vec<String>,
    },
}

/// The shard files named by `args`: a file as given, a directory's
/// `shard-*-of-*.json` (sorted; temporary files are skipped).
pub fn shard_paths(args: &[PathBuf]) -> Result<Vec<PathBuf>, MergeError> {
    let mut out = Vec::new();
    for a in args {
        if !a.is_dir() {
            out.push(a.clone());
            continue;
        }
        let entries = std::fs::read_dir(a).map_err(|source| ShardError::Io {
            path: a.clone(),
            source,
        })?;
        let mut found = Vec::new();
        for e in entries {
            let e = e.map_err(|source| ShardError::Io {
                path: a.clone(),
                source,
            })?;
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with("shard-") && name.contains("-of-") && name.ends_with(".json") {
                found.push(e.path());
            }
        }
        if found.is_empty() {
            return Err(MergeError::NoShards(a.clone()));
        }
        found.sort();
        out.extend(found);
    }
    Ok(out)
}

/// A merged campaign.
#[derive(Debug, Clone)]
pub struct Merged {
    pub report: CampaignReport,
    pub decoder: String,
    pub campaign_id: String,
    pub code_version: String,
    /// Wall-clock time of each shard, s, in shard order.
    pub shard_wall_s: Vec<f64>,
}

/// Checks that `shards` are exactly shards `0..n` of one campaign, then
/// reduces their flights in arena order. Nothing is returned unless every
/// check passes.
pub fn merge(shards: &[(PathBuf, ShardFile)]) -> Result<Merged, MergeError> {
    let Some((p0, f0)) = shards.first() else {
        return Err(MergeError::NoShards(PathBuf::from("(no paths given)")));
    };
    for (p, f) in shards {
        if f.campaign_id != f0.campaign_id {
            return Err(MergeError::DifferentCampaigns {
                a: p0.clone(),
                a_desc: f0.describe(),
                b: p.clone(),
                b_desc: f.describe(),
            });
        }
        if f.shard.count != f0.shard.count {
            return Err(MergeError::DifferentCounts {
                a: p0.clone(),
                a_count: f0.shard.count,
                b: p.clone(),
                b_count: f.shard.count,
            });
        }
    }
    let n = f0.shard.count;
    let mut slot: Vec<Option<&(PathBuf, ShardFile)>> = vec![None; n];
    for s in shards {
        let i = s.1.shard.index;
        if let Some(prev) = slot[i] {
            return Err(MergeError::Duplicate {
                shard: s.1.shard,
                a: prev.0.clone(),
                b: s.0.clone(),
            });
        }
        slot[i] = Some(s);
    }
    let name = |i: usize| ShardSpec { index: i, count: n }.file_name();
    let missing: Vec<String> = (0..n).filter(|&i| slot[i].is_none()).map(name).collect();
    if !missing.is_empty() {
        return Err(MergeError::Missing {
            count: n,
            missing,
            have: shards.iter().map(|s| s.0.display().to_string()).collect(),
        });
    }
    let mut runs = Vec::new();
    let mut shard_wall_s = Vec::new();
    for (p, f) in slot.into_iter().flatten() {
        runs.extend(f.flights().map_err(|reason| ShardError::Bad {
            path: p.clone(),
            reason,
        })?);
        shard_wall_s.push(f.wall_s);
    }
    Ok(Merged {
        report: reduce(f0.arenas, f0.first_seed, &f0.modes, &runs),
        decoder: f0.decoder.clone(),
        campaign_id: f0.campaign_id.clone(),
        code_version: f0.code_version.clone(),
        shard_wall_s,
    })
}

/// [`shard_paths`], [`read_shard`] of each, then [`merge`].
pub fn merge_paths(args: &[PathBuf]) -> Result<Merged, MergeError> {
    let paths = shard_paths(args)?;
    let files = paths
        .into_iter()
        .map(|p| read_shard(&p).map(|f| (p, f)))
        .collect::<Result<Vec<_>, _>>()?;
    merge(&files)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runner::SimConfig;
    use behaviour::GeneratorParams;

    const CODE: &str = "test+0";

    /// A small campaign: three short flights per mode, two modes.
    fn spec(seed: u64) -> CampaignSpec {
        CampaignSpec {
            arenas: 3,
            seed,
            modes: vec![FeedbackMode::Haltere, FeedbackMode::None],
            generator: GeneratorParams {
                duration_s: 1.5,
                ..GeneratorParams::default()
            },
            config: SimConfig::default(),
        }
    }

    fn json(r: &CampaignReport) -> String {
        serde_json::to_string_pretty(r).unwrap()
    }

    /// Runs every shard of `n` into `dir` and merges the directory.
    fn sharded(spec: &CampaignSpec, n: usize, dir: &Path) -> Merged {
        for i in 0..n {
            let f = run_shard(spec, ShardSpec::new(i, n).unwrap(), CODE, &|| {}).unwrap();
            write_shard(dir, &f).unwrap();
        }
        merge_paths(&[dir.to_path_buf()]).unwrap()
    }

    #[test]
    fn sha256_matches_the_fips_180_examples() {
        assert_eq!(
            hex(&sha256(b"")),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
        );
        assert_eq!(
            hex(&sha256(b"abc")),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        // Two blocks (56 bytes: the length no longer fits the first block).
        assert_eq!(
            hex(&sha256(
                b"abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"
            )),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1"
        );
    }

    #[test]
    fn slices_partition_the_arenas_in_order() {
        for arenas in 0..20 {
            for n in 1..25 {
                let slices: Vec<Range<usize>> = (0..n)
                    .map(|i| ShardSpec::new(i, n).unwrap().arenas(arenas))
                    .collect();
                assert_eq!(slices.len(), n);
                assert_eq!(slices[0].start, 0);
                assert_eq!(slices[n - 1].end, arenas);
                for w in slices.windows(2) {
                    assert_eq!(w[0].end, w[1].start, "{arenas} arenas, {n} shards");
                }
                let (lo, hi) = (arenas / n, arenas.div_ceil(n));
                for s in &slices {
                    assert!((lo..=hi).contains(&s.len()), "{arenas}/{n}: {s:?}");
                }
            }
        }
        // No overflow for huge campaigns.
        let s = ShardSpec::new(999, 1000).unwrap().arenas(usize::MAX);
        assert_eq!(s.end, usize::MAX);
    }

    #[test]
    fn shard_requests_parse_and_resolve_from_the_scheduler() {
        let fixed = |i, n| ShardRequest::Fixed(ShardSpec { index: i, count: n });
        assert_eq!("0/4".parse::<ShardRequest>().unwrap(), fixed(0, 4));
        assert_eq!("3/4".parse::<ShardRequest>().unwrap(), fixed(3, 4));
        assert_eq!("auto".parse::<ShardRequest>().unwrap(), ShardRequest::Auto);
        for bad in ["4/4", "1/0", "-1/4", "a/4", "3", "1/2/3", ""] {
            assert!(bad.parse::<ShardRequest>().is_err(), "{bad:?}");
        }
        fn auto(count: Option<usize>, vars: &[(&str, &str)]) -> Result<ShardSpec, ShardError> {
            ShardRequest::Auto.resolve(count, &|k| {
                vars.iter()
                    .find(|(n, _)| *n == k)
                    .map(|(_, v)| v.to_string())
            })
        }
        let slurm = [
            ("SLURM_ARRAY_TASK_ID", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_MAX", "3"),
        ];
        assert_eq!(auto(None, &slurm).unwrap(), ShardSpec::new(2, 4).unwrap());
        // --array=1-4: task 4 is the last shard.
        let one_based = [
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_MAX", "4"),
        ];
        assert_eq!(
            auto(None, &one_based).unwrap(),
            ShardSpec::new(3, 4).unwrap()
        );
        // A re-submitted subset (--array=2) with the count given.
        let subset = [
            ("SLURM_ARRAY_TASK_ID", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "1"),
            ("SLURM_ARRAY_TASK_MIN", "2"),
            ("SLURM_ARRAY_TASK_MAX", "2"),
        ];
        assert_eq!(
            auto(Some(4), &subset).unwrap(),
            ShardSpec::new(2, 4).unwrap()
        );
        // Without the count that subset is a one-task array of its own.
        assert_eq!(auto(None, &subset).unwrap(), ShardSpec::new(0, 1).unwrap());
        // A stepped array is refused without the count.
        let stepped = [
            ("SLURM_ARRAY_TASK_ID", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "2"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_MAX", "2"),
        ];
        assert!(auto(None, &stepped).is_err());
        let k8s = [("JOB_COMPLETION_INDEX", "5")];
        assert_eq!(auto(Some(8), &k8s).unwrap(), ShardSpec::new(5, 8).unwrap());
        let e = auto(None, &k8s).unwrap_err().to_string();
        assert!(e.contains("--shard-count"), "{e}");
        assert!(auto(Some(4), &k8s).is_err(), "index 5 of 4");
        let e = auto(None, &[]).unwrap_err().to_string();
        assert!(
            e.contains("SLURM_ARRAY_TASK_ID") && e.contains("JOB_COMPLETION_INDEX"),
            "{e}"
        );
        let e = auto(None, &[("SLURM_ARRAY_TASK_ID", "x")])
            .unwrap_err()
            .to_string();
        assert!(e.contains("SLURM_ARRAY_TASK_ID"), "{e}");
        assert!(fixed(1, 4).resolve(Some(5), &|_| None).is_err());
        assert_eq!(
            fixed(1, 4)
                .resolve(None, &|_| Some("2".into()))
                .unwrap()
                .index,
            1
        );
    }

    #[test]
    fn campaign_id_covers_the_spec_and_the_code() {
        let a = spec(1);
        let id = campaign_id(&a, CODE);
        assert_eq!(id.len(), 64);
        assert_eq!(id, campaign_id(&a.clone(), CODE));
        assert_ne!(id, campaign_id(&a, "test+1"));
        assert_ne!(id, campaign_id(&spec(2), CODE));
        let mut b = a.clone();
        b.config.record_interval_s *= 2.0;
        assert_ne!(id, campaign_id(&b, CODE), "a config field deep inside");
        let mut b = a.clone();
        b.generator.duration_s += 1e-9;
        assert_ne!(id, campaign_id(&b, CODE));
    }

    /// The merge of n shards equals the unsharded campaign bit for bit, for
    /// n = 1, 2, 3 (one arena each) and 5 (two empty shards); and the
    /// unsharded report does not depend on the thread count.
    #[test]
    fn merged_shards_equal_the_unsharded_campaign() {
        let s = spec(4);
        let pool = |n| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .unwrap()
        };
        let one = pool(1).install(|| crate::campaign::run_campaign(&s, &|| {}).unwrap());
        let two = pool(2).install(|| crate::campaign::run_campaign(&s, &|| {}).unwrap());
        let full = json(&one);
        assert_eq!(full, json(&two));
        assert_eq!(one.runs.len(), 6);
        // The flights differ from arena to arena (the equality is not vacuous).
        assert_ne!(
            one.runs[0].min_obstacle_clearance_m,
            one.runs[2].min_obstacle_clearance_m
        );
        assert!(
            one.runs.iter().any(|r| r.max_body_rate_rad_s > 1.0),
            "{full}"
        );
        assert!(one.modes.iter().all(|m| m.saccades.count > 0), "{full}");
        for n in [1, 2, 3, 5] {
            let dir = tempfile::tempdir().unwrap();
            let m = sharded(&s, n, dir.path());
            assert_eq!(m.shard_wall_s.len(), n);
            assert_eq!(json(&m.report), full, "{n} shards");
            assert_eq!(m.campaign_id, campaign_id(&s, CODE));
            if n == 2 {
                // One ulp in one stored flight changes the merged report: the
                // merge reads the shards' values.
                let p = dir.path().join("shard-1-of-2.json");
                let mut f = read_shard(&p).unwrap();
                let r = &mut f.runs[0].max_body_rate_rad_s;
                *r = Bits(f64::from_bits(r.0.to_bits() + 1));
                write_shard(dir.path(), &f).unwrap();
                let m = merge_paths(&[dir.path().to_path_buf()]).unwrap();
                assert_ne!(json(&m.report), full);
            }
        }
    }

    #[test]
    fn floats_read_back_bit_for_bit() {
        let odd = [
            f64::NAN,
            -f64::NAN,
            f64::INFINITY,
            -0.0,
            f64::MIN_POSITIVE / 3.0,
            0.1 + 0.2,
        ];
        for x in odd {
            let t = serde_json::to_string(&Bits(x)).unwrap();
            let y: Bits = serde_json::from_str(&t).unwrap();
            assert_eq!(x.to_bits(), y.0.to_bits(), "{x}");
        }
    }

    #[test]
    fn merge_refuses_bad_sets_naming_the_files() {
        let s = spec(10);
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("a");
        for i in 0..3 {
            write_shard(
                &a,
                &run_shard(&s, ShardSpec::new(i, 3).unwrap(), CODE, &|| {}).unwrap(),
            )
            .unwrap();
        }
        assert!(merge_paths(std::slice::from_ref(&a)).is_ok());
        let name = |i| a.join(ShardSpec { index: i, count: 3 }.file_name());

        // A shard given twice: the same directory twice.
        let e = merge_paths(&[a.clone(), a.clone()]).unwrap_err();
        assert!(matches!(e, MergeError::Duplicate { .. }), "{e}");
        assert!(
            e.to_string().contains(&name(0).display().to_string()),
            "{e}"
        );

        // A missing shard.
        let e = merge_paths(&[name(0), name(2)]).unwrap_err();
        assert!(matches!(e, MergeError::Missing { .. }), "{e}");
        assert!(e.to_string().contains("shard-1-of-3.json"), "{e}");

        // A shard of another campaign (other seed) and of another build.
        let other = dir.path().join("b");
        let f = run_shard(&spec(11), ShardSpec::new(1, 3).unwrap(), CODE, &|| {}).unwrap();
        let p = write_shard(&other, &f).unwrap();
        let e = merge_paths(&[name(0), p.clone(), name(2)]).unwrap_err();
        assert!(matches!(e, MergeError::DifferentCampaigns { .. }), "{e}");
        let msg = e.to_string();
        assert!(
            msg.contains(&p.display().to_string()) && msg.contains("seed 11"),
            "{msg}"
        );
        let other = dir.path().join("c");
        let f = run_shard(&s, ShardSpec::new(1, 3).unwrap(), "test+1", &|| {}).unwrap();
        let p = write_shard(&other, &f).unwrap();
        let e = merge_paths(&[name(0), p, name(2)]).unwrap_err();
        assert!(e.to_string().contains("test+1"), "{e}");

        // Shards of another split of the same campaign.
        let f = run_shard(&s, ShardSpec::new(1, 2).unwrap(), CODE, &|| {}).unwrap();
        let p = write_shard(&dir.path().join("d"), &f).unwrap();
        let e = merge_paths(&[name(0), p]).unwrap_err();
        assert!(matches!(e, MergeError::DifferentCounts { .. }), "{e}");

        // A truncated (half-copied) file names itself.
        let t = dir.path().join("e");
        std::fs::create_dir_all(&t).unwrap();
        let text = std::fs::read_to_string(name(1)).unwrap();
        std::fs::write(t.join("shard-1-of-3.json"), &text[..text.len() / 2]).unwrap();
        let e = merge_paths(&[name(0), t.clone(), name(2)]).unwrap_err();
        assert!(e.to_string().contains("e/shard-1-of-3.json"), "{e}");

        // A file whose flights are not its slice.
        let mut f: ShardFile = serde_json::from_str(&text).unwrap();
        f.runs.swap(0, 1);
        let g = dir.path().join("g");
        write_shard(&g, &f).unwrap();
        let e = merge_paths(&[name(0), g, name(2)]).unwrap_err();
        assert!(e.to_string().contains("expected seed"), "{e}");

        // An empty directory.
        let h = dir.path().join("h");
        std::fs::create_dir_all(&h).unwrap();
        assert!(matches!(
            merge_paths(&[h]).unwrap_err(),
            MergeError::NoShards(_)
        ));
    }

    #[test]
    fn finished_shards_are_reused_and_partial_ones_are_not() {
        let s = spec(20);
        let id = campaign_id(&s, CODE);
        let dir = tempfile::tempdir().unwrap();
        let sh = ShardSpec::new(0, 2).unwrap();
        assert!(matches!(
            existing_shard(dir.path(), &id, sh),
            Existing::Absent
        ));
        let f = run_shard(&s, sh, CODE, &|| {}).unwrap();
        let p = write_shard(dir.path(), &f).unwrap();
        // Only the final file is left behind (the temporary one was renamed).
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("shard-0-of-2.json")]);
        assert!(matches!(
            existing_shard(dir.path(), &id, sh),
            Existing::Finished(_)
        ));
        // Another campaign's file in the same place is not reused.
        let other = campaign_id(&spec(21), CODE);
        assert!(matches!(
            existing_shard(dir.path(), &other, sh),
            Existing::Stale(_)
        ));
        // Nor is a truncated one.
        let text = std::fs::read_to_string(&p).unwrap();
        std::fs::write(&p, &text[..text.len() - 10]).unwrap();
        assert!(matches!(
            existing_shard(dir.path(), &id, sh),
            Existing::Stale(_)
        ));
        // A leftover temporary file is not taken for a shard by the merge.
        std::fs::write(dir.path().join(".shard-1-of-2.json.tmp-1"), "{").unwrap();
        write_shard(dir.path(), &f).unwrap();
        let e = merge_paths(&[dir.path().to_path_buf()]).unwrap_err();
        assert!(e.to_string().contains("shard-1-of-2.json"), "{e}");
    }
}
