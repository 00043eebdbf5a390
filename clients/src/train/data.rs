//! Where training maps come from: fixed lists of real maps (the permissive training split), one
//! per source and drawn with equal weight so the biggest source does not drown the others, and
//! an optional seeded generator of fresh maps, mixed per sample, each map put through a random
//! flip/rotation and the optional scale and wall-thickness jitter. Every draw takes the caller's RNG, so a step's batch is a pure function of the
//! run seed and the step number, which is what makes resume exact.

use std::sync::Arc;

use rand::Rng;
use sha2::{Digest, Sha256};

use super::augment::{Dihedral, Jitter};
use super::error::{Result, TrainError};
use mapmae::grid::{Class, ClassMap};
use mapmae::model::imaging::{IMAGENET_MEAN, IMAGENET_STD};

/// Makes the map for a seed; the same seed must give the same map.
pub type Generator = Arc<dyn Fn(u64) -> std::result::Result<ClassMap, String> + Send + Sync>;

/// The training maps.
#[derive(Clone)]
pub struct TrainData {
    /// Real maps, one non-empty group per source.
    groups: Vec<Vec<ClassMap>>,
    generator: Option<Generator>,
    generated_fraction: f64,
    augment: bool,
    jitter: Jitter,
    size: usize,
}

impl std::fmt::Debug for TrainData {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TrainData")
            .field(
                "real",
                &self.groups.iter().map(Vec::len).collect::<Vec<_>>(),
            )
            .field("generator", &self.generator.is_some())
            .field("generated_fraction", &self.generated_fraction)
            .field("augment", &self.augment)
            .field("jitter", &self.jitter)
            .field("size", &self.size)
            .finish()
    }
}

impl TrainData {
    /// `real` maps must all be `size x size`; `generated_fraction` is the probability that a
    /// sample comes from `generator` (1 when there are no real maps, 0 without a generator).
    pub fn new(
        real: Vec<ClassMap>,
        generator: Option<Generator>,
        generated_fraction: f64,
        augment: bool,
        size: usize,
    ) -> Result<Self> {
        Self::grouped(vec![real], generator, generated_fraction, augment, size)
    }

    /// [`TrainData::new`] with the real maps in groups (one per source): a real sample picks
    /// a group uniformly, then a map of it. Empty groups are dropped.
    pub fn grouped(
        groups: Vec<Vec<ClassMap>>,
        generator: Option<Generator>,
        generated_fraction: f64,
        augment: bool,
        size: usize,
    ) -> Result<Self> {
        let groups: Vec<Vec<ClassMap>> = groups.into_iter().filter(|g| !g.is_empty()).collect();
        if let Some((i, m)) = groups
            .iter()
            .flatten()
            .enumerate()
            .find(|(_, m)| m.width != size || m.height != size || m.data.len() != size * size)
        {
            return Err(TrainError::Data(format!(
                "real map {i} is {}x{}, the model takes {size}x{size}",
                m.width, m.height
            )));
        }
        let real = &groups;
        if !(0.0..=1.0).contains(&generated_fraction) {
            return Err(TrainError::Invalid(format!(
                "generated fraction {generated_fraction} is not in [0, 1]"
            )));
        }
        let generated_fraction = match (&generator, real.is_empty()) {
            (None, true) => {
                return Err(TrainError::Data(
                    "no real maps and no generator: nothing to train on".into(),
                ))
            }
            (None, false) => 0.0,
            (Some(_), true) => 1.0,
            (Some(_), false) => generated_fraction,
        };
        Ok(TrainData {
            groups,
            generator,
            generated_fraction,
            augment,
            jitter: Jitter::default(),
            size,
        })
    }

    /// The same data with scale / wall-thickness jitter after the symmetry.
    pub fn with_jitter(mut self, jitter: Jitter) -> Result<Self> {
        jitter.validate().map_err(TrainError::Invalid)?;
        self.jitter = jitter;
        Ok(self)
    }

    pub fn real_len(&self) -> usize {
        self.groups.iter().map(Vec::len).sum()
    }

    pub fn generated_fraction(&self) -> f64 {
        self.generated_fraction
    }

    /// A hash of everything that decides the batches (real maps in order, mixing settings), so
    /// a resumed run can refuse data that differs from the interrupted run's.
    pub fn fingerprint(&self) -> String {
        let mut h = Sha256::new();
        h.update(b"mapmae-train-data-v1\0");
        h.update((self.real_len() as u64).to_le_bytes());
        for m in self.groups.iter().flatten() {
            h.update((m.width as u64).to_le_bytes());
            h.update((m.height as u64).to_le_bytes());
            let bytes: Vec<u8> = m.data.iter().map(|&c| c as u8).collect();
            h.update(&bytes);
        }
        h.update([self.generator.is_some() as u8, self.augment as u8]);
        h.update(self.generated_fraction.to_le_bytes());
        h.update((self.size as u64).to_le_bytes());
        // Added later: absent from the hash when they do not change the batches, so older
        // single-source runs keep their fingerprints.
        if self.groups.len() > 1 {
            h.update(b"groups\0");
            for g in &self.groups {
                h.update((g.len() as u64).to_le_bytes());
            }
        }
        if !self.jitter.is_off() {
            h.update(b"jitter\0");
            h.update(self.jitter.scale.to_le_bytes());
            h.update(self.jitter.thicken.to_le_bytes());
            if self.jitter.shift != 0.0 {
                h.update(b"shift\0");
                h.update(self.jitter.shift.to_le_bytes());
            }
            if self.jitter.crop != 0.0 {
                h.update(b"crop\0");
                h.update(self.jitter.crop.to_le_bytes());
            }
        }
        let d = h.finalize();
        d.iter().map(|b| format!("{b:02x}")).collect()
    }

    /// One training map.
    pub fn draw<R: Rng>(&self, rng: &mut R) -> Result<ClassMap> {
        let use_generator =
            self.generated_fraction > 0.0 && rng.random_bool(self.generated_fraction);
        let map = match (&self.generator, use_generator) {
            (Some(g), true) => {
                let seed: u64 = rng.random();
                let m = g(seed)
                    .map_err(|e| TrainError::Data(format!("generator (seed {seed}): {e}")))?;
                if m.width != self.size
                    || m.height != self.size
                    || m.data.len() != self.size * self.size
                {
                    return Err(TrainError::Data(format!(
                        "generator made a {}x{} map, the model takes {}x{}",
                        m.width, m.height, self.size, self.size
                    )));
                }
                m
            }
            _ => {
                let g = match self.groups.len() {
                    1 => &self.groups[0],
                    n => &self.groups[rng.random_range(0..n)],
                };
                g[rng.random_range(0..g.len())].clone()
            }
        };
        let map = if self.augment {
            Dihedral::from_index(rng.random_range(0..8)).apply(&map)
        } else {
            map
        };
        if self.jitter.is_off() {
            return Ok(map);
        }
        self.jitter.apply(&map, rng).map_err(TrainError::Data)
    }
}

/// The model's normalised input for a class map, (3, H, W) channel-major.
pub fn normalised_chw(map: &ClassMap) -> Vec<f32> {
    let hw = map.width * map.height;
    let value =
        |c: Class, ch: usize| (c.rgb()[ch] as f32 / 255.0 - IMAGENET_MEAN[ch]) / IMAGENET_STD[ch];
    let table: [[f32; 3]; 3] = Class::ALL.map(|c| [value(c, 0), value(c, 1), value(c, 2)]);
    let mut out = vec![0f32; 3 * hw];
    for (i, &c) in map.data.iter().enumerate() {
        for ch in 0..3 {
            out[ch * hw + i] = table[c as usize][ch];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use mapmae::model::imaging::normalise;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn striped(size: usize, k: usize) -> ClassMap {
        let mut m = ClassMap::filled(size, size, Class::Free);
        for x in 0..size {
            m.set(x, k % size, Class::Occupied);
        }
        m
    }

    #[test]
    fn mixing_follows_the_fraction_and_is_seeded() {
        let gen: Generator = Arc::new(|_| Ok(ClassMap::filled(8, 8, Class::Outside)));
        let d = TrainData::new(
            vec![striped(8, 1), striped(8, 5)],
            Some(gen),
            0.25,
            false,
            8,
        )
        .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let n = 2000;
        let generated = (0..n)
            .filter(|_| d.draw(&mut rng).unwrap().counts()[2] == 64)
            .count();
        assert!((400..600).contains(&generated), "{generated} of {n}");
        let a: Vec<ClassMap> = (0..5)
            .map(|_| d.draw(&mut ChaCha8Rng::seed_from_u64(1)).unwrap())
            .collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
    }

    #[test]
    fn groups_are_drawn_equally_whatever_their_size() {
        let big: Vec<ClassMap> = (0..30)
            .map(|_| ClassMap::filled(8, 8, Class::Free))
            .collect();
        let small = vec![ClassMap::filled(8, 8, Class::Outside)];
        let d = TrainData::grouped(vec![big, small, vec![]], None, 0.0, true, 8).unwrap();
        assert_eq!(d.real_len(), 31);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let n = 2000;
        let small_drawn = (0..n)
            .filter(|_| d.draw(&mut rng).unwrap().counts()[2] == 64)
            .count();
        assert!((850..1150).contains(&small_drawn), "{small_drawn} of {n}");
        let jittered = d
            .clone()
            .with_jitter(Jitter {
                scale: 0.2,
                thicken: 0.5,
                ..Jitter::default()
            })
            .unwrap();
        assert_ne!(d.fingerprint(), jittered.fingerprint());
        assert!(d
            .with_jitter(Jitter {
                scale: -1.0,
                thicken: 0.0,
                ..Jitter::default()
            })
            .is_err());
    }

    #[test]
    fn bad_data_is_refused_and_fingerprints_tell_data_apart() {
        assert!(TrainData::new(vec![striped(8, 1)], None, 0.5, true, 16).is_err());
        assert!(TrainData::new(vec![], None, 0.5, true, 8).is_err());
        let a = TrainData::new(vec![striped(8, 1)], None, 0.5, true, 8).unwrap();
        let b = TrainData::new(vec![striped(8, 2)], None, 0.5, true, 8).unwrap();
        assert_eq!(a.generated_fraction(), 0.0);
        assert_ne!(a.fingerprint(), b.fingerprint());
        assert_eq!(a.fingerprint(), a.clone().fingerprint());
    }

    #[test]
    fn normalised_input_equals_the_image_path() {
        let m = striped(6, 2);
        let direct = normalised_chw(&m);
        let via_image = normalise(&m.to_rgb());
        assert_eq!(direct, via_image);
    }
}
