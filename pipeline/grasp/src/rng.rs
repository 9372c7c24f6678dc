//! Random streams: every draw derives from (dataset seed, domain, index).
//!
//! A stream is ChaCha8 keyed by SHA-256 of a domain tag and the seed, with the index as the
//! ChaCha stream number. Streams of different indices never overlap, so an example's draws do
//! not depend on which thread made it, in which order, or whether the run was resumed.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sha2::{Digest, Sha256};

/// What a stream is for; each domain has independent streams.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Domain {
    /// A pose group: which mesh and how it lies.
    Pose,
    /// One example: radius, centre, keep decision, noise level and noise seed.
    Example,
    /// The train/test assignment of an example or a mesh.
    Split,
    /// Which source fills a slot of a mixed dataset (scenes or objects).
    Slot,
}

impl Domain {
    fn tag(self) -> &'static [u8] {
        match self {
            Self::Pose => b"suction-grasp/v1/pose",
            Self::Example => b"suction-grasp/v1/example",
            Self::Split => b"suction-grasp/v1/split",
            Self::Slot => b"suction-grasp/v1/slot",
        }
    }
}

/// Precomputed keys of one dataset seed.
#[derive(Debug, Clone)]
pub struct Streams {
    pose: [u8; 32],
    example: [u8; 32],
    split: [u8; 32],
    slot: [u8; 32],
}

impl Streams {
    /// Keys for a dataset seed.
    pub fn new(seed: u64) -> Self {
        let key = |d: Domain| -> [u8; 32] {
            let mut h = Sha256::new();
            h.update(d.tag());
            h.update(seed.to_le_bytes());
            h.finalize().into()
        };
        Self {
            pose: key(Domain::Pose),
            example: key(Domain::Example),
            split: key(Domain::Split),
            slot: key(Domain::Slot),
        }
    }

    /// The stream of `index` in `domain`.
    pub fn stream(&self, domain: Domain, index: u64) -> ChaCha8Rng {
        let key = match domain {
            Domain::Pose => self.pose,
            Domain::Example => self.example,
            Domain::Split => self.split,
            Domain::Slot => self.slot,
        };
        let mut rng = ChaCha8Rng::from_seed(key);
        rng.set_stream(index);
        rng
    }
}

/// The noise stream of a stored noise seed (so a patch can be re-rendered from its row).
pub fn noise_stream(noise_seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(noise_seed)
}
