//! The agents' maps: a seeded procgen pool or a folder of 224x224 class-colour PNGs.

use std::path::PathBuf;

use mapmae::grid::{ClassMap, MAP_SIZE};

use super::{LoadError, MapSource};

/// Seeds of independent streams from one run seed (splitmix64 finaliser).
pub(super) fn mix(seed: u64, stream: u64) -> u64 {
    let mut z = seed ^ stream.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The agents' map pool, made before the clock starts so generation never competes with the
/// server during the measurement.
pub fn load_maps(source: &MapSource, seed: u64) -> Result<Vec<ClassMap>, LoadError> {
    let maps = match source {
        MapSource::Procgen { pool } => (0..*pool)
            .map(|i| {
                crate::procgen::generate(
                    &crate::procgen::GeneratorParams::default(),
                    mix(seed, 1_000_000 + i as u64),
                )
                .map_err(|e| LoadError::Maps(format!("procgen map {i}: {e}")))
            })
            .collect::<Result<Vec<_>, _>>()?,
        MapSource::Folder(dir) => {
            let rd = std::fs::read_dir(dir)
                .map_err(|e| LoadError::Maps(format!("{}: {e}", dir.display())))?;
            let mut paths: Vec<PathBuf> = rd
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("png")))
                .collect();
            paths.sort();
            let mut maps = Vec::new();
            for p in paths.iter().take(10_000) {
                let img = image::open(p)
                    .map_err(|e| LoadError::Maps(format!("{}: {e}", p.display())))?
                    .to_rgb8();
                if img.dimensions() != (MAP_SIZE as u32, MAP_SIZE as u32) {
                    return Err(LoadError::Maps(format!(
                        "{} is {}x{}; the load generator takes {MAP_SIZE}x{MAP_SIZE} maps \
                         (the dataset module's output)",
                        p.display(),
                        img.width(),
                        img.height()
                    )));
                }
                maps.push(ClassMap::from_rgb_nearest(&img));
            }
            maps
        }
    };
    let usable: Vec<ClassMap> = maps
        .into_iter()
        .filter(|m| m.counts()[mapmae::grid::Class::Free as usize] > 0)
        .collect();
    if usable.is_empty() {
        return Err(LoadError::Maps("no map with free space to stand on".into()));
    }
    Ok(usable)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_give_distinct_deterministic_streams() {
        assert_eq!(mix(1, 2), mix(1, 2));
        assert_ne!(mix(1, 2), mix(1, 3));
        assert_ne!(mix(1, 2), mix(2, 2));
    }

    #[test]
    fn procgen_pool_is_deterministic_and_standable() {
        let a = load_maps(&MapSource::Procgen { pool: 2 }, 9).unwrap();
        let b = load_maps(&MapSource::Procgen { pool: 2 }, 9).unwrap();
        assert_eq!(a, b);
        assert_ne!(a[0], a[1]);
        assert!(a.iter().all(|m| m.width == 224 && m.counts()[0] > 0));
    }

    #[test]
    fn folder_maps_must_be_224_pngs() {
        let dir = std::env::temp_dir().join(format!("mapmae-load-maps-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let good = mapmae::grid::ClassMap::filled(224, 224, mapmae::grid::Class::Free).to_rgb();
        good.save(dir.join("a.png")).unwrap();
        std::fs::write(dir.join("notes.txt"), "ignored").unwrap();
        let maps = load_maps(&MapSource::Folder(dir.clone()), 0).unwrap();
        assert_eq!(maps.len(), 1);
        image::RgbImage::new(10, 10)
            .save(dir.join("b.png"))
            .unwrap();
        let e = load_maps(&MapSource::Folder(dir.clone()), 0).unwrap_err();
        assert!(e.to_string().contains("10x10"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(load_maps(&MapSource::Folder(dir), 0).is_err());
    }
}
