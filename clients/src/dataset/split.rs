//! The train/validation split, decided per building so that windows, floors and furniture
//! variants of one building never straddle it (they share walls, and a model that saw one
//! would be graded on a near copy).
//!
//! Rule: `h = first 8 bytes (big-endian) of sha256("mapmae-split-v1\0" + source + "\0" +
//! building)`; the building is validation when `h % 100 < 20`, i.e. about 20 % of buildings.
//! The salt is fixed so the split is the same on every machine and every run; changing it (or
//! the building naming of a source) is a new split and invalidates earlier validation numbers.

use sha2::{Digest, Sha256};

use super::Source;

/// Salt of the split hash; see the module docs before changing it.
pub const SPLIT_SALT: &str = "mapmae-split-v1";

/// Percentage of buildings that go to validation.
pub const VALIDATION_PERCENT: u64 = 20;

/// Which side of the split a building is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Split {
    Train,
    Validation,
}

/// The 0..100 bucket of a building.
pub fn split_bucket(source: Source, building: &str) -> u64 {
    let mut h = Sha256::new();
    h.update(SPLIT_SALT.as_bytes());
    h.update([0u8]);
    h.update(source.name().as_bytes());
    h.update([0u8]);
    h.update(building.as_bytes());
    let d = h.finalize();
    let mut b = [0u8; 8];
    b.copy_from_slice(&d[..8]);
    u64::from_be_bytes(b) % 100
}

/// Split of a building (deterministic, see the module docs).
pub fn split_of(source: Source, building: &str) -> Split {
    if split_bucket(source, building) < VALIDATION_PERCENT {
        Split::Validation
    } else {
        Split::Train
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_is_deterministic_and_near_twenty_percent() {
        let names: Vec<String> = (0..2000).map(|i| format!("b{i:04}")).collect();
        let first: Vec<Split> = names.iter().map(|n| split_of(Source::R2v, n)).collect();
        let again: Vec<Split> = names.iter().map(|n| split_of(Source::R2v, n)).collect();
        assert_eq!(first, again);
        let val = first.iter().filter(|&&s| s == Split::Validation).count();
        // Binomial(2000, 0.2): mean 400, sd ~18.
        assert!((330..470).contains(&val), "{val} validation buildings");
    }

    #[test]
    fn bucket_follows_the_documented_hash() {
        let mut h = Sha256::new();
        h.update(b"mapmae-split-v1\0slam\0uos_avz");
        let d = h.finalize();
        let v = u64::from_be_bytes([d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7]]) % 100;
        assert_eq!(split_bucket(Source::Slam, "uos_avz"), v);
    }

    #[test]
    fn source_is_part_of_the_key() {
        let differ = (0..200)
            .map(|i| format!("x{i}"))
            .filter(|n| split_bucket(Source::Kth, n) != split_bucket(Source::Ipa, n))
            .count();
        assert!(differ > 150);
    }
}
