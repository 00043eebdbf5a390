//! Where a study's maps come from, and which of them it uses.

use std::path::PathBuf;

use crate::dataset::{folder, Dataset, Licence, LoadOptions, MapSample, Source};

use crate::studies::StudyError;

/// Where a study reads its maps.
#[derive(Debug, Clone, PartialEq)]
pub enum MapSource {
    /// The validation split (held-out buildings) of the shared data root, the default: the
    /// default model never trained on these buildings. With `door_gaps` the R2V plans have
    /// their doors cut open (as a robot's sensor sees them), so their rooms connect and the
    /// apartments join the navigation and exploration map sets.
    Validation { data_root: PathBuf, door_gaps: bool },
    /// Any folder of 3-class colour PNGs (fitted into 224x224).
    Folder(PathBuf),
    /// `count` floor plans from the procedural generator, seeds `seed..seed + count`: licence
    /// free, and with doors, so every room is reachable.
    Procgen { count: usize, seed: u64 },
}

impl MapSource {
    /// `--maps` wins over `--data`; the data root defaults to `../shared/data`, where the repo's
    /// checkout and CI find the shared maps.
    pub fn from_args(data: Option<PathBuf>, maps: Option<PathBuf>, door_gaps: bool) -> Self {
        match maps {
            Some(dir) => MapSource::Folder(dir),
            None => MapSource::Validation {
                data_root: data.unwrap_or_else(|| PathBuf::from("../shared/data")),
                door_gaps,
            },
        }
    }

    /// Seeds of generated maps start here, far from the small seeds a trainer draws from.
    pub const PROCGEN_SEED: u64 = 1 << 40;

    pub fn describe(&self) -> String {
        match self {
            MapSource::Validation {
                data_root,
                door_gaps,
            } => format!(
                "validation split of {} (R2V doors {})",
                data_root.display(),
                if *door_gaps { "open" } else { "closed" }
            ),
            MapSource::Folder(d) => format!("folder {}", d.display()),
            MapSource::Procgen { count, seed } => {
                format!("{count} generated floor plans (seeds from {seed})")
            }
        }
    }

    /// Every map of the source, sorted by id (load order differs by source; sorting makes the
    /// subset a study takes independent of it).
    pub fn load(&self) -> Result<Vec<MapSample>, StudyError> {
        let mut maps = match self {
            MapSource::Validation {
                data_root,
                door_gaps,
            } => Dataset::load(
                data_root,
                &LoadOptions {
                    r2v_door_gaps: *door_gaps,
                    ..LoadOptions::validation()
                },
            )?,
            MapSource::Folder(dir) => folder::load(dir, Source::Folder, Licence::Generated, None)?,
            MapSource::Procgen { count, seed } => {
                let params = crate::procgen::GeneratorParams::default();
                (0..*count as u64)
                    .map(|i| {
                        let s = seed.wrapping_add(i);
                        crate::procgen::generate(&params, s)
                            .map(|map| MapSample {
                                id: format!("generated/{s}"),
                                source: Source::Generated,
                                building: s.to_string(),
                                licence: Licence::Generated,
                                map,
                            })
                            .map_err(|e| StudyError::invalid(format!("procgen seed {s}: {e}")))
                    })
                    .collect::<Result<Vec<_>, _>>()?
            }
        };
        maps.sort_by(|a, b| a.id.cmp(&b.id));
        if maps.is_empty() {
            return Err(StudyError::invalid(format!(
                "no maps in the {}",
                self.describe()
            )));
        }
        Ok(maps)
    }
}

/// `n` maps spread evenly over the list (every source and building family represented, not
/// the first `n` of one), all of them when `n` is at least the list's length.
pub fn spread(maps: &[MapSample], n: usize) -> Vec<MapSample> {
    if n >= maps.len() {
        return maps.to_vec();
    }
    (0..n).map(|i| maps[i * maps.len() / n].clone()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::studies::common::free_connectivity;
    use mapmae::grid::{Class, ClassMap};

    #[test]
    fn generated_maps_are_seeded_and_named_by_seed() {
        let src = MapSource::Procgen { count: 2, seed: 5 };
        let a = src.load().unwrap();
        let ids: Vec<&str> = a.iter().map(|m| m.id.as_str()).collect();
        assert_eq!(ids, ["generated/5", "generated/6"]);
        assert_eq!(a, src.load().unwrap());
        assert_ne!(a[0].map, a[1].map);
        // Generated plans have doors: their free space is one region.
        assert!(a.iter().all(|m| free_connectivity(&m.map).1 > 0.9));
        assert!(MapSource::Procgen { count: 0, seed: 0 }.load().is_err());
    }

    #[test]
    fn spread_takes_evenly_spaced_maps() {
        let maps: Vec<MapSample> = (0..10)
            .map(|i| MapSample {
                id: format!("m{i}"),
                source: Source::Generated,
                building: format!("b{i}"),
                licence: Licence::Generated,
                map: ClassMap::filled(2, 2, Class::Free),
            })
            .collect();
        let ids: Vec<String> = spread(&maps, 3).into_iter().map(|m| m.id).collect();
        assert_eq!(ids, ["m0", "m3", "m6"]);
        assert_eq!(spread(&maps, 20).len(), 10);
    }
}
