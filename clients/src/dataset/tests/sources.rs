//! One loader per source on its committed fixture or a synthetic map, plus plain folders of
//! class-colour maps.

use std::path::Path;

use super::super::*;
use super::{fixtures, only, pgm_samples};
use mapmae::grid::{Class, ClassMap, MAP_SIZE};

#[test]
fn r2v_fixture_plans() {
    let dir = fixtures().join("r2v-floorplans");
    let (samples, stats) = r2v::load_with_stats(&dir, &only(Source::R2v)).unwrap();
    let ids: Vec<&str> = samples.iter().map(|s| s.id.as_str()).collect();
    assert_eq!(
        ids,
        [
            "r2v/00_04_3683ef8c7d3d97b5d9231ea1566b/0001",
            "r2v/00_0e_03dcfe5bf7c30a6b1a4a594dc6fa/0002",
            "r2v/09_ec_84fddc3b9e2acb4f43d450f23c99/0002",
        ]
    );
    // Two plans are flagged; both have a seed outside; the pocket fill resolves one of them
    // (the other's balcony has no walls at all).
    assert_eq!(
        stats,
        r2v::LeakStats {
            flagged: 2,
            detected: 2,
            resolved: 1
        }
    );
    for s in &samples {
        assert_eq!((s.map.width, s.map.height), (MAP_SIZE, MAP_SIZE));
        assert_eq!(s.licence, Licence::Mit);
        // The padding (8 px minus the 1 px of the wall stamp) is always outside.
        for i in 0..MAP_SIZE {
            for (x, y) in [(i, 0), (i, 6), (0, i), (6, i), (223, i), (218, i), (i, 218)] {
                assert_eq!(s.map.get(x, y), Class::Outside, "{} ({x},{y})", s.id);
            }
        }
    }
    // Regression counts (free, occupied, outside) of the current recipe.
    let counts: Vec<[usize; 3]> = samples.iter().map(|s| s.map.counts()).collect();
    assert_eq!(
        counts,
        [
            [8196, 2860, 39120],
            [9031, 2499, 38646],
            [13181, 2602, 34393]
        ]
    );
    // Furniture only ever turns pixels occupied.
    let furn = r2v::load(
        &dir,
        &LoadOptions {
            r2v_furniture: true,
            ..only(Source::R2v)
        },
    )
    .unwrap();
    for (a, b) in samples.iter().zip(&furn) {
        assert!(b.id.ends_with("/furniture"));
        assert!(b.map.counts()[1] > a.map.counts()[1], "{}", b.id);
        for (&ca, &cb) in a.map.data.iter().zip(&b.map.data) {
            assert!(ca == cb || cb == Class::Occupied);
        }
    }
}

#[test]
fn kth_fixture_map() {
    let dir = fixtures().join("kth-mapex");
    let native = kth::read_map(&dir.join("50052752")).unwrap();
    // Independent reading of the literal recipe.
    let occ = image::open(dir.join("50052752/occ_map.png"))
        .unwrap()
        .to_luma8();
    let val = image::open(dir.join("50052752/valid_space.png"))
        .unwrap()
        .to_luma8();
    assert_eq!(
        (native.width, native.height),
        (occ.width() as usize, occ.height() as usize)
    );
    let mut literal = [0usize; 3];
    for (i, (o, v)) in occ.as_raw().iter().zip(val.as_raw()).enumerate() {
        let c = native.data[i];
        if *o == 0 {
            literal[1] += 1;
            assert_eq!(c, Class::Occupied);
        } else if *v > 0 {
            literal[0] += 1;
            assert_eq!(c, Class::Free);
        } else {
            // The repairs only ever touch these pixels.
            literal[2] += 1;
        }
    }
    assert_eq!(literal, [163454, 26364, 11398]);
    let c = native.counts();
    // The repairs move outside pixels to free (separators) and occupied (wall cores).
    assert!(
        c[0] > literal[0] && c[1] > literal[1] && c[2] < literal[2],
        "{c:?}"
    );
    assert_eq!(c.iter().sum::<usize>(), literal.iter().sum::<usize>());
    let windows = kth::load(&dir, &only(Source::Kth)).unwrap();
    assert!(!windows.is_empty());
    for w in &windows {
        assert_eq!(w.building, "500527");
        assert_eq!(w.licence, Licence::Bsd3Clear);
        assert!(w.id.starts_with("kth/500527/50052752/x"));
        assert_eq!((w.map.width, w.map.height), (MAP_SIZE, MAP_SIZE));
    }
}

#[test]
fn slam_fixture_map_matches_map_server_thresholds() {
    let dir = fixtures().join("slam-maps");
    let folder = dir.join("yujin_yujin_inno_room");
    let (native, res) = read_one(&folder);
    assert_eq!((native.width, native.height, res), (184, 193, 0.05));
    // map_server with occupied 0.65 / free 0.196: p = (255 - v) / 255, so free is v >= 206
    // and occupied is v <= 89; the border is unknown (205), so no exterior rule applies.
    let raw = pgm_samples(&folder.join("yujin_inno_room.pgm"), 184, 193);
    let mut expect = [0usize; 3];
    for &v in &raw {
        let c = if v >= 206 {
            0
        } else if v <= 89 {
            1
        } else {
            2
        };
        expect[c] += 1;
    }
    assert_eq!(expect, [16550, 1899, 17063]);
    // The server's reader gives exactly these classes, but for marks no robot saw (occupied
    // with no free pixel within 1 m), which become outside.
    let got = native.counts();
    assert_eq!(got[0], expect[0]);
    assert_eq!(got[1] + got[2], expect[1] + expect[2]);
    assert!(
        got[1] <= expect[1] && got[1] * 100 >= expect[1] * 95,
        "{got:?} vs {expect:?}"
    );
    // 0.1 m/px: 92x97, one letterboxed window.
    let opts = LoadOptions {
        window: WindowOptions {
            min_free: 0.0,
            min_occupied: 0.0,
            ..WindowOptions::default()
        },
        ..only(Source::Slam)
    };
    let w = slam::load_source(&dir, Source::Slam, &opts).unwrap();
    assert_eq!(w.len(), 1);
    assert_eq!(w[0].id, "slam/yujin_yujin_inno_room/x0000_y0000");
    assert_eq!(w[0].licence, Licence::Bsd);
    let pooled = pool::rescale_to_resolution(&native, 0.05, 0.1).unwrap();
    assert_eq!((pooled.width, pooled.height), (92, 97));
    let c = pooled.counts();
    assert_eq!(w[0].map.counts(), [c[0], c[1], c[2] + 224 * 224 - 92 * 97]);
}

/// The one map of a map_server (or Stage) folder, read as a real robot's SLAM run.
fn read_one(dir: &Path) -> (ClassMap, f64) {
    let entry = slam::manifest::Entry {
        kind: slam::manifest::Kind::Real,
        licence: Licence::Bsd,
    };
    let mut maps = slam::read_folder(dir, "test", &entry).unwrap();
    assert_eq!(maps.len(), 1);
    let m = maps.pop().unwrap();
    assert_eq!(m.source, Source::Slam);
    (m.map, m.resolution)
}

/// Writes a P5 PGM.
fn write_pgm(path: &Path, w: usize, h: usize, px: &[u8]) {
    let mut b = format!("P5\n# test\n{w} {h}\n255\n").into_bytes();
    b.extend_from_slice(px);
    std::fs::write(path, b).unwrap();
}

#[test]
fn slam_special_cases_on_synthetic_maps() {
    let tmp = tempfile::tempdir().unwrap();
    let (w, h) = (40usize, 30usize);
    // Unknown 205 everywhere, a free 20x10 block, a 20-px wall row below it.
    let mut px = vec![205u8; w * h];
    for y in 10..20 {
        for x in 10..30 {
            px[y * w + x] = 254;
        }
    }
    for x in 10..30 {
        px[20 * w + x] = 0;
    }
    // Trinary with free_thresh 0.25: 205 must stay unknown (the cap), not become free.
    let a = tmp.path().join("trinary");
    std::fs::create_dir_all(&a).unwrap();
    write_pgm(&a.join("m.pgm"), w, h, &px);
    std::fs::write(
        a.join("m.yaml"),
        "image: m.pgm\nmode: trinary\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.25\n",
    )
    .unwrap();
    let (m, _) = read_one(&a);
    assert_eq!(m.counts(), [200, 20, 1200 - 220]);
    // Negate flips the reading: 254 -> p 0.996 occupied, 0 -> p 0 free, 205 -> 0.804 occupied.
    std::fs::write(
        a.join("m.yaml"),
        "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 1\noccupied_thresh: 0.9\nfree_thresh: 0.196\n",
    )
    .unwrap();
    let (m, _) = read_one(&a);
    assert_eq!(m.counts(), [20, 200, 980]);
    // A yaml naming a missing image falls back to the folder's only image (porto.yaml).
    std::fs::write(
        a.join("m.yaml"),
        "image: map.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
    )
    .unwrap();
    assert_eq!(read_one(&a).0.counts(), [200, 20, 980]);
    std::fs::write(
        a.join("m.yaml"),
        "image: m.pgm\nresolution: -1\norigin: [0, 0, 0]\n",
    )
    .unwrap();
    let real = slam::manifest::Entry {
        kind: slam::manifest::Kind::Real,
        licence: Licence::Bsd,
    };
    assert!(matches!(
        slam::read_folder(&a, "a", &real),
        Err(DatasetError::Yaml { .. })
    ));
    // map_server needs the origin, and so does the server's parser the dataset reads with: a
    // map the trainer reads is one the server takes.
    std::fs::write(a.join("m.yaml"), "image: m.pgm\nresolution: 0.05\n").unwrap();
    match slam::read_folder(&a, "a", &real) {
        Err(DatasetError::Yaml { reason, .. }) => assert!(reason.contains("origin"), "{reason}"),
        other => panic!("a yaml without origin was read: {other:?}"),
    }

    // Stage world without yaml: resolution from the floorplan size, fixed gray rule, and
    // 206 is unknown.
    let s = tmp.path().join("stage");
    std::fs::create_dir_all(&s).unwrap();
    let stage: Vec<u8> = px.iter().map(|&v| if v == 205 { 206 } else { v }).collect();
    write_pgm(&s.join("world.pgm"), w, h, &stage);
    std::fs::write(
        s.join("x.world"),
        "floorplan\n(\n  name \"w\"\n  bitmap \"world.pgm\"\n  size [8.000 6.000 0.500]\n)\n",
    )
    .unwrap();
    let (m, res) = read_one(&s);
    assert!((res - 0.2).abs() < 1e-12);
    assert_eq!(m.counts(), [200, 20, 980]);

    // Black exterior (ASCII P2): 0 around a 10x10 free room with a 1-px wall of gray 0.
    let b = tmp.path().join("black");
    std::fs::create_dir_all(&b).unwrap();
    let (bw, bh) = (30usize, 20usize);
    let mut text = format!("P2\n{bw} {bh}\n255\n");
    for y in 0..bh {
        let row: Vec<String> = (0..bw)
            .map(|x| {
                if (10..20).contains(&x) && (5..15).contains(&y) {
                    "254"
                } else {
                    "0"
                }
                .to_string()
            })
            .collect();
        text.push_str(&row.join(" "));
        text.push('\n');
    }
    std::fs::write(b.join("b.pgm"), text).unwrap();
    std::fs::write(
        b.join("b.yaml"),
        "image: b.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
    )
    .unwrap();
    let (m, _) = read_one(&b);
    // Rim of Euclidean radius 2 around the 10x10 room: 4 sides x 10 x 2 + 4 corners x 2
    // cells (dx, dy in 1..=2 with dx² + dy² <= 4: none... (1,1) only) = 80 + 4.
    assert_eq!(m.counts(), [100, 84, 600 - 184]);
    assert_eq!(m.get(9, 5), Class::Occupied);
    assert_eq!(m.get(7, 5), Class::Outside);
    assert_eq!(
        slam::classify::detect_exterior(&ClassMap::filled(3, 3, Class::Occupied)),
        slam::classify::Exterior::Black
    );
}

#[test]
fn slam_drawn_plan_with_white_exterior() {
    // 0.1 m/px drawing: a 60x40 room outlined by a 2 px black wall with a 6 px (0.6 m) door
    // gap, white everywhere else, plus a stray label blob and a gray dimension line outside.
    let (w, h) = (100usize, 80usize);
    let mut g = image::GrayImage::from_pixel(w as u32, h as u32, image::Luma([255]));
    let mut ink = |x: usize, y: usize, v: u8| g.put_pixel(x as u32, y as u32, image::Luma([v]));
    for x in 20..80 {
        for t in 0..2 {
            if !(45..51).contains(&x) {
                ink(x, 20 + t, 0);
            }
            ink(x, 58 + t, 0);
        }
    }
    for y in 20..60 {
        for t in 0..2 {
            ink(20 + t, y, 0);
            ink(78 + t, y, 0);
        }
    }
    for x in 5..9 {
        for y in 5..8 {
            ink(x, y, 0); // label: 12 px, under MIN_MARK_M2 (20 px at 0.1 m/px)
        }
    }
    for x in 20..80 {
        ink(x, 12, 150); // dimension line, unknown under map_server thresholds
    }
    // map_server's rule at 0.65 / 0.196: ink 0 occupied, the dimension line's 150 unknown.
    let classes = ClassMap {
        width: w,
        height: h,
        data: g
            .as_raw()
            .iter()
            .map(|&v| match v {
                0..=89 => Class::Occupied,
                206.. => Class::Free,
                _ => Class::Outside,
            })
            .collect(),
    };
    let white: Vec<bool> = g.as_raw().iter().map(|&v| v >= 250).collect();
    let m = slam::classify::classify_drawn(&classes, &white, 0.1);
    // Interior white: 56 x 36 = 2016 px plus the door gap's inner row. The outer row is
    // flush with the wall's outer face, so exterior disks reach it: it is not free, and the
    // wall rule makes it a 1 px wall across the opening.
    assert_eq!(m.counts()[0], 56 * 36 + 6);
    assert_eq!(m.get(50, 40), Class::Free);
    assert_eq!(m.get(48, 21), Class::Free);
    assert_eq!(m.get(48, 20), Class::Occupied);
    assert_eq!(m.get(10, 40), Class::Outside);
    assert_eq!(m.get(50, 12), Class::Outside);
    assert_eq!(m.get(6, 6), Class::Outside);
    assert_eq!(m.get(20, 30), Class::Occupied);
}

pub(super) fn write_ipa_png(path: &Path) {
    // Black 120x100 image, white 100x80 room at (10,10), a 56x44 dark courtyard at (40,30)
    // and a 10x10 dark table at (15,15) inside it.
    let mut g = image::GrayImage::new(120, 100);
    for y in 10..90 {
        for x in 10..110 {
            let courtyard = (40..96).contains(&x) && (30..74).contains(&y);
            let table = (15..25).contains(&x) && (15..25).contains(&y);
            if !courtyard && !table {
                g.put_pixel(x, y, image::Luma([255]));
            }
        }
    }
    g.save(path).unwrap();
}

#[test]
fn ipa_recipe_on_a_synthetic_map() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("office_z_furnitures.png");
    write_ipa_png(&p);
    let m = ipa::classify(&gray::read_gray(&p).unwrap()).unwrap();
    // Free: room minus courtyard minus table.
    let free = 100 * 80 - 56 * 44 - 100;
    // Walls: exterior pixels within 4 px of the room = 2 * (100 + 80) * 4 sides + 4 corners
    // of 8 cells (dx, dy >= 1, dx² + dy² <= 16); the courtyard's 4-px inner band; the whole
    // table (its 2x2 core is an enclosed blob under 1600 px).
    let ring = 2 * (100 + 80) * 4 + 4 * 8;
    let band = 56 * 44 - 48 * 36;
    let occupied = ring + band + 100;
    // Outside: the exterior beyond the ring, and the courtyard core (1728 px >= 1600).
    assert_eq!(m.counts(), [free, occupied, 120 * 100 - free - occupied]);
    assert_eq!(m.get(60, 50), Class::Outside);
    assert_eq!(m.get(20, 20), Class::Occupied);
    assert_eq!(
        ipa::building_of("office_z_furnitures_trashbins").as_deref(),
        Some("office_z")
    );
    assert_eq!(
        ipa::building_of("freiburg_building52").as_deref(),
        Some("Freiburg52")
    );
    assert_eq!(
        ipa::building_of("Freiburg52_scan").as_deref(),
        Some("Freiburg52")
    );
    assert_eq!(ipa::building_of("lab_a_scan_gt_segmentation"), None);
}

#[test]
fn folder_of_class_colour_maps() {
    let tmp = tempfile::tempdir().unwrap();
    // 448x224: left half free (slightly off-green), right half outside, one 2x2 wall block.
    let mut img = image::RgbImage::from_pixel(448, 224, image::Rgb([0, 0, 250]));
    for y in 0..224 {
        for x in 0..224 {
            img.put_pixel(x, y, image::Rgb([12, 240, 7]));
        }
    }
    for (x, y) in [(300, 100), (301, 100), (300, 101), (301, 101)] {
        img.put_pixel(x, y, image::Rgb([230, 20, 10]));
    }
    img.save(tmp.path().join("b.png")).unwrap();
    ClassMap::filled(10, 20, Class::Free)
        .to_rgb()
        .save(tmp.path().join("a.png"))
        .unwrap();
    std::fs::write(tmp.path().join("notes.txt"), "not a map").unwrap();
    let s = folder::load(tmp.path(), Source::Folder, Licence::Generated, None).unwrap();
    assert_eq!(
        s.iter().map(|s| s.id.as_str()).collect::<Vec<_>>(),
        ["folder/a", "folder/b"]
    );
    // a: 10x20 fits as is, centred on outside.
    assert_eq!(s[0].map.counts(), [200, 0, 224 * 224 - 200]);
    // b: halved by priority pooling (the 2x2 wall becomes one cell), letterboxed to 224.
    assert_eq!(s[1].map.counts(), [112 * 112, 1, 224 * 224 - 112 * 112 - 1]);
    assert_eq!(s[1].map.get(150, 56 + 50), Class::Occupied);
    std::fs::write(tmp.path().join("c.png"), "garbage").unwrap();
    assert!(matches!(
        folder::load(tmp.path(), Source::Folder, Licence::Generated, None),
        Err(DatasetError::Image { .. })
    ));
}

/// A `slam-maps/` folder the manifest does not list is refused by name; listed ones load as
/// the source their kind says, an RMF building's drawing as a drawn plan and its scan layer as
/// a real map, at the scales the building file gives.
#[test]
fn slam_folders_take_kind_and_licence_from_the_manifest() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("slam-maps");
    super::copy_dir(
        &fixtures().join("slam-maps/yujin_yujin_inno_room"),
        &dir.join("_simulated/sim_room"),
    );
    // An RMF building: a 40x30 drawing (white paper, a black room outline) at 0.1 m/px by
    // its measurement, and the yujin scan as its layer at 0.05 m/px.
    let b = dir.join("rmf_x");
    std::fs::create_dir_all(&b).unwrap();
    let mut g = image::GrayImage::from_pixel(200, 150, image::Luma([255]));
    for i in 40..160 {
        for t in 0..3 {
            g.put_pixel(i, 30 + t, image::Luma([0]));
            g.put_pixel(i, 117 + t, image::Luma([0]));
        }
    }
    for j in 30..120 {
        for t in 0..3 {
            g.put_pixel(40 + t, j, image::Luma([0]));
            g.put_pixel(157 + t, j, image::Luma([0]));
        }
    }
    g.save(b.join("plan.png")).unwrap();
    std::fs::copy(
        fixtures().join("slam-maps/yujin_yujin_inno_room/yujin_inno_room.pgm"),
        b.join("scan.pgm"),
    )
    .unwrap();
    std::fs::write(
        b.join("x.building.yaml"),
        "levels:\n  L1:\n    drawing: {filename: plan.png}\n    vertices: [[0, 0, 0, \"\"], [100, 0, 0, \"\"]]\n    measurements: [[0, 1, {distance: [3, 10.0]}]]\n    layers:\n      scan: {filename: scan.pgm, transform: {scale: 0.05}}\n",
    )
    .unwrap();
    let manifest = "folder,kind,licence,train,note\n_simulated/sim_room,simulated,MIT-0,yes,\nrmf_x,real+drawn,Apache-2.0,yes,\n";
    std::fs::write(dir.join("MANIFEST.csv"), manifest).unwrap();
    let loose = WindowOptions {
        min_free: 0.0,
        min_occupied: 0.0,
        ..WindowOptions::default()
    };
    let load = |source| {
        let opts = LoadOptions {
            window: loose,
            ..only(source)
        };
        slam::load_source(&dir, source, &opts)
    };
    let sim = load(Source::Simulated).unwrap();
    assert!(
        !sim.is_empty()
            && sim
                .iter()
                .all(|s| s.source == Source::Simulated && s.licence == Licence::Mit)
    );
    let drawn = load(Source::Drawn).unwrap();
    assert_eq!(drawn.len(), 1);
    assert_eq!(drawn[0].id, "drawn/rmf_x/plan/x0000_y0000");
    let scan = load(Source::Slam).unwrap();
    assert!(
        scan.iter().all(|s| s.id.starts_with("slam/rmf_x/scan/")),
        "{scan:?}"
    );
    // The drawing at 0.1 m/px is already at the load's scale: its room (114 x 84 px inside
    // the outline) is free, the paper around it outside.
    let c = drawn[0].map.counts();
    assert!((114 * 84..=118 * 88).contains(&c[0]), "{c:?}");
    // A folder with no manifest row is an error that names it.
    std::fs::create_dir_all(dir.join("mystery")).unwrap();
    let err = load(Source::Slam).unwrap_err().to_string();
    assert!(
        err.contains("mystery") && err.contains("MANIFEST.csv"),
        "{err}"
    );
}
