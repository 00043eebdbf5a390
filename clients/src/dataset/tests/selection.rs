//! Which maps a load keeps: the licence filter, the split by building, and the whole real
//! dataset.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use super::super::*;
use super::sources::write_ipa_png;
use super::{copy_dir, fixtures, shared_data};
use mapmae::grid::MAP_SIZE;

/// A data root with the fixtures, a synthetic IPA map and a GPL-named SLAM folder.
fn mixed_root() -> tempfile::TempDir {
    let tmp = tempfile::tempdir().unwrap();
    copy_dir(&fixtures(), tmp.path());
    let ipa = tmp.path().join("ipa-room-segmentation");
    std::fs::create_dir_all(&ipa).unwrap();
    write_ipa_png(&ipa.join("office_z.png"));
    write_ipa_png(&ipa.join("office_z_gt_segmentation.png"));
    copy_dir(
        &fixtures().join("slam-maps/yujin_yujin_inno_room"),
        &tmp.path().join("slam-maps/hbrs_brsu-c069"),
    );
    tmp
}

#[test]
fn licence_filter_keeps_non_commercial_and_gpl_out_of_training() {
    let root = mixed_root();
    let tiny = WindowOptions {
        min_free: 0.0,
        ..WindowOptions::default()
    };
    let all = Dataset::load(
        root.path(),
        &LoadOptions {
            window: tiny,
            ..LoadOptions::everything()
        },
    )
    .unwrap();
    let per_source: BTreeMap<Source, usize> = all.iter().fold(BTreeMap::new(), |mut m, s| {
        *m.entry(s.source).or_default() += 1;
        m
    });
    assert_eq!(per_source[&Source::R2v], 3);
    assert_eq!(per_source[&Source::Ipa], 1, "gt_segmentation is skipped");
    assert_eq!(per_source[&Source::Slam], 2);
    assert!(all.iter().any(|s| s.licence == Licence::Gpl3));
    assert!(all.iter().any(|s| s.licence == Licence::NonCommercial));
    let permissive = Dataset::load(
        root.path(),
        &LoadOptions {
            window: tiny,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(permissive.iter().all(|s| s.licence.is_permissive()));
    assert_eq!(
        permissive.len(),
        all.iter().filter(|s| s.licence.is_permissive()).count()
    );
    assert!(!Licence::Gpl3.is_permissive() && !Licence::NonCommercial.is_permissive());
    assert!(Licence::Generated.is_permissive() && Licence::Apache2.is_permissive());
    // Limit stops early and keeps load order.
    let two = Dataset::load(
        root.path(),
        &LoadOptions {
            limit: Some(2),
            ..LoadOptions::everything()
        },
    )
    .unwrap();
    assert_eq!(two, all[..2].to_vec());
    // A missing source folder is an error, not an empty set.
    let err = Dataset::load(&root.path().join("nope"), &LoadOptions::everything());
    assert!(matches!(err, Err(DatasetError::MissingSource { .. })));
    let err = Dataset::load(
        root.path(),
        &LoadOptions {
            sources: vec![Source::Folder],
            ..Default::default()
        },
    );
    assert!(matches!(err, Err(DatasetError::InvalidArgument(_))));
}

/// Every building lands on one side, the sides partition the set, and the loader's split
/// filter agrees with `split_of`.
fn check_split(root: &Path, opts: &LoadOptions) -> (usize, usize) {
    let all = Dataset::load(
        root,
        &LoadOptions {
            split: None,
            ..opts.clone()
        },
    )
    .unwrap();
    let train = Dataset::load(
        root,
        &LoadOptions {
            split: Some(Split::Train),
            ..opts.clone()
        },
    )
    .unwrap();
    let val = Dataset::load(
        root,
        &LoadOptions {
            split: Some(Split::Validation),
            ..opts.clone()
        },
    )
    .unwrap();
    let key = |s: &MapSample| (s.source, s.building.clone());
    let tb: BTreeSet<_> = train.iter().map(key).collect();
    let vb: BTreeSet<_> = val.iter().map(key).collect();
    assert!(tb.is_disjoint(&vb), "a building straddles the split");
    assert!(train.iter().all(|s| s.split() == Split::Train));
    assert!(val.iter().all(|s| s.split() == Split::Validation));
    let mut ids: Vec<&str> = train.iter().chain(&val).map(|s| s.id.as_str()).collect();
    ids.sort_unstable();
    let mut all_ids: Vec<&str> = all.iter().map(|s| s.id.as_str()).collect();
    all_ids.sort_unstable();
    assert_eq!(ids, all_ids);
    let unique: BTreeSet<&str> = all_ids.iter().copied().collect();
    assert_eq!(unique.len(), all_ids.len(), "ids are unique");
    (train.len(), val.len())
}

#[test]
fn split_by_building_on_fixtures() {
    let root = mixed_root();
    let opts = LoadOptions {
        window: WindowOptions {
            min_free: 0.0,
            min_occupied: 0.0,
            ..WindowOptions::default()
        },
        ..LoadOptions::everything()
    };
    let (t, v) = check_split(root.path(), &opts);
    assert!(t + v > 0);
    assert_eq!(split_of(Source::R2v, "x"), split_of(Source::R2v, "x"));
}

#[test]
fn the_real_shared_data_loads_into_plausible_maps() {
    let root = shared_data();
    let t = std::time::Instant::now();
    let all = Dataset::load(&root, &LoadOptions::everything()).unwrap();
    let elapsed = t.elapsed();
    let mut table: BTreeMap<(Source, Split), (usize, BTreeSet<String>)> = BTreeMap::new();
    for s in &all {
        assert_eq!(
            (s.map.width, s.map.height),
            (MAP_SIZE, MAP_SIZE),
            "{}",
            s.id
        );
        let c = s.map.counts();
        let free = c[0] as f64 / (MAP_SIZE * MAP_SIZE) as f64;
        assert!((0.05..=0.95).contains(&free), "{} free {free}", s.id);
        assert!(c[1] > 0, "{} has no walls", s.id);
        let e = table.entry((s.source, s.split())).or_default();
        e.0 += 1;
        e.1.insert(s.building.clone());
    }
    for ((src, split), (n, b)) in &table {
        eprintln!(
            "{:5} {:?}: {n} samples from {} buildings",
            src.name(),
            split,
            b.len()
        );
    }
    eprintln!("loaded {} samples in {elapsed:?}", all.len());
    let count = |src: Source| all.iter().filter(|s| s.source == src).count();
    assert_eq!(count(Source::R2v), 1229);
    assert!(count(Source::Kth) > 50 && count(Source::Ipa) > 50 && count(Source::Slam) > 50);
    assert!(all
        .iter()
        .filter(|s| s.source == Source::Ipa)
        .all(|s| s.licence == Licence::NonCommercial));
    assert!(all
        .iter()
        .filter(|s| s.building == "hbrs_brsu-c069")
        .all(|s| s.licence == Licence::Gpl3));
    // The default (training) load never sees them.
    let train = Dataset::load(&root, &LoadOptions::train()).unwrap();
    assert!(train
        .iter()
        .all(|s| s.licence.is_permissive() && s.split() == Split::Train));
    assert!(!train
        .iter()
        .any(|s| s.source == Source::Ipa || s.building == "hbrs_brsu-c069"));
    // One side per building (the loader's split filter itself is checked on the fixtures;
    // three more full loads would triple this test's time).
    let mut side: BTreeMap<(Source, &str), Split> = BTreeMap::new();
    for s in &all {
        assert_eq!(
            *side.entry((s.source, &s.building)).or_insert(s.split()),
            s.split()
        );
    }
    let v = all
        .iter()
        .filter(|s| s.split() == Split::Validation)
        .count();
    eprintln!(
        "split: {} train / {v} validation samples ({:.1} % validation); training load {}",
        all.len() - v,
        100.0 * v as f64 / all.len() as f64,
        train.len()
    );
    let r2v_val = table
        .get(&(Source::R2v, Split::Validation))
        .map_or(0, |e| e.1.len());
    let r2v_all: usize = [Split::Train, Split::Validation]
        .iter()
        .filter_map(|s| table.get(&(Source::R2v, *s)))
        .map(|e| e.1.len())
        .sum();
    let r2v_frac = r2v_val as f64 / r2v_all as f64;
    assert!(
        (0.15..0.25).contains(&r2v_frac),
        "R2V validation buildings {r2v_frac}"
    );
}
