//! The generator's invariants, checked on many seeds: connectivity, closed walls, doors in
//! walls, furniture off door mouths, sizes and the parameter checks.

use super::*;

/// 4-connected components of the pixels of class `c`: (component id per pixel, count).
fn components(map: &ClassMap, c: Class) -> (Vec<Option<usize>>, usize) {
    let (w, h) = (map.width, map.height);
    let mut label = vec![None; w * h];
    let mut n = 0;
    for start in 0..w * h {
        if map.data[start] != c || label[start].is_some() {
            continue;
        }
        let mut stack = vec![start];
        label[start] = Some(n);
        while let Some(i) = stack.pop() {
            let (x, y) = (i % w, i / w);
            let mut next = Vec::with_capacity(4);
            if x > 0 {
                next.push(i - 1);
            }
            if x + 1 < w {
                next.push(i + 1);
            }
            if y > 0 {
                next.push(i - w);
            }
            if y + 1 < h {
                next.push(i + w);
            }
            for j in next {
                if map.data[j] == c && label[j].is_none() {
                    label[j] = Some(n);
                    stack.push(j);
                }
            }
        }
        n += 1;
    }
    (label, n)
}

fn plan(seed: u64) -> FloorPlan {
    generate_plan(&GeneratorParams::default(), seed).unwrap()
}

#[test]
fn same_seed_same_map_and_different_seeds_differ() {
    let p = GeneratorParams::default();
    assert_eq!(generate(&p, 42).unwrap(), generate(&p, 42).unwrap());
    assert_eq!(plan(7), plan(7));
    let maps: Vec<ClassMap> = (0..12).map(|s| generate(&p, s).unwrap()).collect();
    for i in 0..maps.len() {
        for j in i + 1..maps.len() {
            assert_ne!(maps[i], maps[j], "seeds {i} and {j} gave the same map");
        }
    }
    let m = &maps[0];
    assert_eq!((m.width, m.height, m.data.len()), (224, 224, 224 * 224));
}

#[test]
fn all_free_space_is_one_component() {
    for seed in 0..150 {
        let p = plan(seed);
        let (_, n) = components(&p.map, Class::Free);
        assert_eq!(n, 1, "seed {seed}: free space has {n} components");
    }
}

#[test]
fn walls_close_the_building_free_never_touches_outside() {
    for seed in 0..100 {
        let m = plan(seed).map;
        for y in 0..m.height {
            for x in 0..m.width {
                if m.get(x, y) != Class::Free {
                    continue;
                }
                assert!(x > 0 && y > 0 && x + 1 < m.width && y + 1 < m.height);
                for (dx, dy) in [
                    (-1i64, -1i64),
                    (0, -1),
                    (1, -1),
                    (-1, 0),
                    (1, 0),
                    (-1, 1),
                    (0, 1),
                    (1, 1),
                ] {
                    let (nx, ny) = ((x as i64 + dx) as usize, (y as i64 + dy) as usize);
                    assert_ne!(
                        m.get(nx, ny),
                        Class::Outside,
                        "seed {seed}: free ({x},{y}) touches outside at ({nx},{ny})"
                    );
                }
            }
        }
    }
}

#[test]
fn class_fractions_are_plausible_for_indoor_maps() {
    let mut mean = [0.0f64; 3];
    let seeds = 80;
    for seed in 0..seeds {
        let n = plan(seed).map.counts();
        let f: Vec<f64> = n.iter().map(|&c| c as f64 / (224.0 * 224.0)).collect();
        // Margins >= 4 px per side leave at least 1 - (216/224)^2 = 7 % outside.
        assert!(f[2] >= 0.07, "seed {seed}: outside {:.3}", f[2]);
        // Walls 2-3 px around >= 20 px rooms plus ~7 % furniture cannot exceed ~40 %.
        assert!(
            (0.04..0.40).contains(&f[1]),
            "seed {seed}: occupied {:.3}",
            f[1]
        );
        // A footprint keeps >= half the bbox, the bbox >= (224-56)^2 / 224^2 = 56 % of the map.
        assert!(f[0] >= 0.15, "seed {seed}: free {:.3}", f[0]);
        for c in 0..3 {
            mean[c] += f[c] / seeds as f64;
        }
    }
    // Free dominates, as in every real plan in shared/data.
    assert!(
        mean[0] > mean[1] && mean[0] > mean[2],
        "mean fractions {mean:?}"
    );
}

#[test]
fn doors_are_gaps_in_walls_between_their_two_spaces() {
    let params = GeneratorParams::default();
    for seed in 0..40 {
        let p = plan(seed);
        assert!(
            p.doors.len() + 1 >= p.spaces.len(),
            "seed {seed}: too few doors"
        );
        for d in &p.doors {
            let g = d.gap;
            let vertical = p.spaces[d.spaces.0].interior.x1 == g.x0
                || p.spaces[d.spaces.1].interior.x1 == g.x0;
            let (thick, width) = if vertical {
                (g.width(), g.height())
            } else {
                (g.height(), g.width())
            };
            assert!(
                (params.wall_thickness.0..=params.wall_thickness.1).contains(&thick),
                "seed {seed}: wall {thick} px"
            );
            assert!(
                (params.door_width.0..=params.door_width.1).contains(&width),
                "seed {seed}: door {width} px"
            );
            for y in g.y0..g.y1 {
                for x in g.x0..g.x1 {
                    assert_eq!(p.map.get(x, y), Class::Free);
                }
            }
            // The wall continues on both sides of the gap.
            let flanks = if vertical {
                [(g.x0, g.y0 - 1), (g.x0, g.y1)]
            } else {
                [(g.x0 - 1, g.y0), (g.x1, g.y0)]
            };
            for (x, y) in flanks {
                assert_eq!(p.map.get(x, y), Class::Occupied, "seed {seed}: door flank");
            }
            // The pixels just past each end of the gap are free interior of the two spaces.
            let ends = if vertical {
                [(g.x0 - 1, g.y0), (g.x1, g.y0)]
            } else {
                [(g.x0, g.y0 - 1), (g.x0, g.y1)]
            };
            let (a, b) = (
                &p.spaces[d.spaces.0].interior,
                &p.spaces[d.spaces.1].interior,
            );
            for (x, y) in ends {
                assert_eq!(p.map.get(x, y), Class::Free);
                assert!(a.contains(x, y) || b.contains(x, y));
            }
        }
    }
}

#[test]
fn furniture_stays_inside_rooms_and_off_door_mouths() {
    let mut pieces = 0;
    for seed in 0..40 {
        let p = plan(seed);
        pieces += p.furniture.len();
        for f in &p.furniture {
            let room = p
                .spaces
                .iter()
                .find(|s| s.interior.contains(f.x0, f.y0))
                .expect("furniture outside every space");
            assert_eq!(room.kind, SpaceKind::Room);
            assert!(f.x1 <= room.interior.x1 && f.y1 <= room.interior.y1);
            for d in &p.doors {
                assert!(
                    !f.grown(1).intersects(&d.gap),
                    "seed {seed}: furniture at a door"
                );
            }
        }
    }
    assert!(
        pieces > 40 * 3,
        "only {pieces} furniture pieces in 40 plans"
    );

    let bare = GeneratorParams {
        furniture_density: 0.0,
        ..GeneratorParams::default()
    };
    let p = generate_plan(&bare, 3).unwrap();
    assert!(p.furniture.is_empty());
    for s in &p.spaces {
        let r = s.interior;
        for y in r.y0..r.y1 {
            for x in r.x0..r.x1 {
                assert_eq!(p.map.get(x, y), Class::Free);
            }
        }
    }
}

#[test]
fn rectangular_footprint_when_shapes_and_courtyards_are_off() {
    let p = GeneratorParams {
        shape_prob: 0.0,
        courtyard_prob: 0.0,
        ..GeneratorParams::default()
    };
    for seed in 0..20 {
        let m = generate(&p, seed).unwrap();
        let inside: Vec<(usize, usize)> = (0..224 * 224)
            .map(|i| (i % 224, i / 224))
            .filter(|&(x, y)| m.get(x, y) != Class::Outside)
            .collect();
        let x0 = inside.iter().map(|p| p.0).min().unwrap();
        let x1 = inside.iter().map(|p| p.0).max().unwrap();
        let y0 = inside.iter().map(|p| p.1).min().unwrap();
        let y1 = inside.iter().map(|p| p.1).max().unwrap();
        assert_eq!(inside.len(), (x1 - x0 + 1) * (y1 - y0 + 1), "seed {seed}");
    }
}

#[test]
fn shapes_and_courtyards_appear_when_asked() {
    let p = GeneratorParams {
        shape_prob: 1.0,
        courtyard_prob: 1.0,
        ..GeneratorParams::default()
    };
    let (mut notched, mut courtyards) = (0, 0);
    for seed in 0..30 {
        let m = generate(&p, seed).unwrap();
        let inside = m.data.iter().filter(|&&c| c != Class::Outside).count();
        let (x0, x1, y0, y1) = (0..224 * 224)
            .filter(|&i| m.data[i] != Class::Outside)
            .fold((224, 0, 224, 0), |(a, b, c, d), i| {
                (
                    a.min(i % 224),
                    b.max(i % 224),
                    c.min(i / 224),
                    d.max(i / 224),
                )
            });
        if inside < (x1 - x0 + 1) * (y1 - y0 + 1) {
            notched += 1;
        }
        // A courtyard is outside space not connected to the map border.
        let (label, n) = components(&m, Class::Outside);
        let border: std::collections::BTreeSet<usize> = (0..224)
            .flat_map(|k| [k, 223 * 224 + k, k * 224, k * 224 + 223])
            .filter_map(|i| label[i])
            .collect();
        if n > border.len() {
            courtyards += 1;
        }
    }
    assert!(
        notched >= 20,
        "only {notched}/30 footprints were non-rectangular"
    );
    assert!(
        courtyards >= 5,
        "only {courtyards}/30 plans had a courtyard"
    );
}

#[test]
fn corridors_are_long_and_rooms_respect_sizes() {
    let params = GeneratorParams::default();
    let mut corridors = 0;
    for seed in 0..40 {
        for s in &plan(seed).spaces {
            let (w, h) = (s.interior.width(), s.interior.height());
            match s.kind {
                SpaceKind::Corridor => {
                    corridors += 1;
                    let (short, long) = (w.min(h), w.max(h));
                    assert!((params.corridor_width.0..=params.corridor_width.1).contains(&short));
                    assert!(long >= 2 * params.min_room_size, "corridor {w}x{h}");
                }
                SpaceKind::Room => {
                    assert!(w >= params.min_room_size && h >= params.min_room_size);
                    assert!(w <= params.max_room_size && h <= params.max_room_size);
                }
            }
        }
    }
    assert!(corridors >= 20, "only {corridors} corridors in 40 plans");
}

#[test]
fn invalid_parameters_are_errors_not_panics() {
    let d = GeneratorParams::default();
    let cases = [
        GeneratorParams {
            wall_thickness: (3, 2),
            ..d.clone()
        },
        GeneratorParams {
            wall_thickness: (0, 2),
            ..d.clone()
        },
        GeneratorParams {
            stop_prob: 1.5,
            ..d.clone()
        },
        GeneratorParams {
            furniture_density: f64::NAN,
            ..d.clone()
        },
        GeneratorParams {
            size: 16,
            ..d.clone()
        },
        GeneratorParams {
            size: 1 << 20,
            ..d.clone()
        },
        GeneratorParams {
            min_room_size: 8,
            ..d.clone()
        },
        GeneratorParams {
            max_room_size: 30,
            ..d.clone()
        },
        GeneratorParams {
            outside_margin: (0, 100),
            ..d.clone()
        },
    ];
    for (k, p) in cases.iter().enumerate() {
        assert!(p.validate().is_err(), "case {k} accepted");
        assert!(generate(p, 1).is_err(), "case {k} generated");
    }
    assert_eq!(d.validate(), Ok(()));
    // A small but valid map still works.
    let small = GeneratorParams {
        size: 64,
        outside_margin: (2, 4),
        ..d
    };
    let m = generate(&small, 5).unwrap();
    assert_eq!(m.data.len(), 64 * 64);
    assert_eq!(components(&m, Class::Free).1, 1);
}
