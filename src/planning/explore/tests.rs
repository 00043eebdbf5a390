use super::*;

/// Two rooms joined by a door, left room explored.
fn two_rooms() -> (ClassMap, Vec<bool>) {
    let (w, h) = (60, 30);
    let mut m = ClassMap::filled(w, h, Class::Free);
    for y in 0..h {
        if !(12..18).contains(&y) {
            m.set(30, y, Class::Occupied);
        }
    }
    let explored = (0..w * h).map(|i| i % w <= 30).collect();
    (m, explored)
}

fn state(robots: Vec<Cell>) -> ExploreState {
    let (known, explored) = two_rooms();
    ExploreState {
        known,
        explored,
        robots,
        prev_centres: vec![],
        phase: ExplorePhase::Explore,
        variance: None,
    }
}

/// Defaults with a footprint that fits the 60x30 test map.
fn params() -> ExploreParams {
    ExploreParams {
        footprint: 16,
        ..ExploreParams::default()
    }
}

fn distinct(v: &[Cell]) -> bool {
    let mut s = v.to_vec();
    s.sort();
    s.dedup();
    s.len() == v.len()
}

#[test]
fn kmeans_u_targets_are_distinct_unexplored_cells() {
    let s = state(vec![Cell::new(2, 2), Cell::new(5, 25), Cell::new(20, 15)]);
    let p = params();
    let d = explore_step(&s, &p).unwrap();
    assert_eq!(d.targets.len(), 3);
    assert!(distinct(&d.targets));
    assert_eq!(d.centres.len(), 3);
    assert_eq!(d.candidates, 29 * 30);
    for t in &d.targets {
        assert!(!s.explored[t.index(60)], "target {t} already explored");
    }
    assert!(!d.stabilised && !d.done);
    // Same state, previous centres fed back: nothing changed, so the centres are stable.
    let again = ExploreState {
        prev_centres: d.centres.clone(),
        ..s.clone()
    };
    let d2 = explore_step(&again, &p).unwrap();
    assert_eq!(d2.centre_shift, Some(0.0));
    assert!(d2.stabilised && d2.done);
    assert_eq!(d2.targets, d.targets, "deterministic for a seed");
}

#[test]
fn walled_off_space_is_never_a_target() {
    let mut s = state(vec![Cell::new(2, 2)]);
    // Close the door: the right room is unexplored but unreachable.
    for y in 12..18 {
        s.known.set(30, y, Class::Occupied);
    }
    for p in [ExploreAlgorithm::KMeansU, ExploreAlgorithm::Lawnmower] {
        let d = explore_step(
            &s,
            &ExploreParams {
                algorithm: p,
                ..params()
            },
        )
        .unwrap();
        assert!(d.done, "{p:?}");
        assert_eq!(d.targets, s.robots);
    }
}

#[test]
fn kmeans_u2_adds_uncertain_explored_cells() {
    let mut s = state(vec![Cell::new(2, 2), Cell::new(3, 3)]);
    let mut var = vec![0.0f32; 60 * 30];
    // A high-variance patch in the explored left room.
    for y in 0..6 {
        for x in 0..6 {
            var[y * 60 + x] = 0.5;
        }
    }
    s.variance = Some(var);
    let u = explore_step(&s, &params()).unwrap();
    let p2 = ExploreParams {
        algorithm: ExploreAlgorithm::KMeansU2,
        u2_rule: U2Rule::NonZero,
        variance_threshold: Some(0.1),
        ..params()
    };
    let u2 = explore_step(&s, &p2).unwrap();
    // 36 variance cells minus the two robot cells.
    assert_eq!(u2.candidates, u.candidates + 34);
    let strict = ExploreParams {
        variance_threshold: Some(0.6),
        ..p2
    };
    assert_eq!(explore_step(&s, &strict).unwrap().candidates, u.candidates);
    assert!(distinct(&u2.targets));
    // `non_zero` without a threshold: every explored free cell of non-zero variance.
    let nz = ExploreParams {
        variance_threshold: None,
        ..p2
    };
    let d = explore_step(&s, &nz).unwrap();
    assert_eq!(
        (d.candidates, d.variance_threshold),
        (u.candidates + 34, Some(0.0))
    );
    let no_var = ExploreState {
        variance: None,
        ..s
    };
    assert!(explore_step(&no_var, &p2).is_err());
    assert!(no_var.validate_before_variance(&p2).is_ok());
}

#[test]
fn kmeans_u2_defaults_to_the_top_decile_of_the_variance() {
    let mut s = state(vec![Cell::new(2, 2)]);
    // Variance rising with x: the 0.9 quantile cuts at x = 54 of 0..60.
    s.variance = Some((0..60 * 30).map(|i| (i % 60) as f32).collect());
    let p = ExploreParams {
        algorithm: ExploreAlgorithm::KMeansU2,
        u2_rule: U2Rule::Quantile,
        ..params()
    };
    let d = explore_step(&s, &p).unwrap();
    assert_eq!(d.variance_threshold, Some(53.0));
    let explicit = ExploreParams {
        variance_threshold: Some(53.0),
        ..p
    };
    assert_eq!(
        explore_step(&s, &explicit).unwrap().candidates,
        d.candidates
    );
    let u = explore_step(&s, &params()).unwrap();
    assert_eq!(u.variance_threshold, None);
    for q in [0.0, 1.0, f32::NAN] {
        let bad = ExploreParams {
            variance_quantile: q,
            ..p
        };
        assert!(s.validate_before_variance(&bad).is_err(), "{q}");
    }
}

#[test]
fn weighted_kmeans_u2_clusters_unexplored_cells_pulled_by_their_variance() {
    // One robot: the single centre is the weighted mean of the unexplored right room.
    let mut s = state(vec![Cell::new(2, 2)]);
    let mut var = vec![0.0f32; 60 * 30];
    for y in 0..30 {
        for x in 31..60 {
            var[y * 60 + x] = if x >= 55 { 1.0 } else { 0.01 };
        }
        // Explored cells are never candidates under `weighted`, however uncertain.
        var[y * 60 + 3] = 5.0;
    }
    s.variance = Some(var);
    let u = explore_step(&s, &params()).unwrap();
    let p = ExploreParams {
        algorithm: ExploreAlgorithm::KMeansU2,
        ..params()
    };
    assert_eq!(p.u2_rule, U2Rule::Weighted, "the default reading");
    let d = explore_step(&s, &p).unwrap();
    assert_eq!(d.candidates, u.candidates);
    assert_eq!(d.variance_threshold, None);
    assert!(u.centres[0].x < 46.0, "{:?}", u.centres);
    assert!(d.centres[0].x > 52.0, "{:?}", d.centres);
    assert!(!s.explored[d.targets[0].index(60)]);
    // Everything explored: no candidate left, so it is done on its own.
    let seen = ExploreState {
        explored: vec![true; 60 * 30],
        ..s
    };
    let end = explore_step(&seen, &p).unwrap();
    assert!(end.done && end.candidates == 0, "{end:?}");
}

#[test]
fn aerial_teams_reach_walled_off_space_and_may_hover_over_walls() {
    let mut s = state(vec![Cell::new(2, 2)]);
    // The door closed: a ground team is done, a flying one is not.
    for y in 12..18 {
        s.known.set(30, y, Class::Occupied);
    }
    let aerial = ExploreParams {
        motion: Motion::Aerial,
        ..params()
    };
    let d = explore_step(&s, &aerial).unwrap();
    assert!(!d.done && d.candidates == 29 * 30, "{d:?}");
    assert!(d.targets[0].x > 30);
    // A robot over the (explored) wall is accepted only in the air.
    let over = ExploreState {
        robots: vec![Cell::new(30, 5)],
        ..s.clone()
    };
    assert!(explore_step(&over, &params()).is_err());
    assert!(explore_step(&over, &aerial).is_ok());
    // Lawnmower strips split the whole map, walls included: two robots, 30 columns each.
    let lm = ExploreParams {
        algorithm: ExploreAlgorithm::Lawnmower,
        ..aerial
    };
    let two = ExploreState {
        robots: vec![Cell::new(2, 2), Cell::new(40, 2)],
        ..s
    };
    let d = explore_step(&two, &lm).unwrap();
    assert!(
        d.targets[0].x < 30 && d.targets[1].x >= 30,
        "{:?}",
        d.targets
    );
    assert!(
        d.targets[1].x > 30,
        "the right robot sweeps the unexplored room"
    );
}

#[test]
fn kmeans_r_returns_to_the_centre_once_stable() {
    let s = state(vec![Cell::new(2, 2), Cell::new(5, 25), Cell::new(20, 15)]);
    let p = ExploreParams {
        algorithm: ExploreAlgorithm::KMeansR,
        ..params()
    };
    let d = explore_step(&s, &p).unwrap();
    assert_eq!(d.phase, ExplorePhase::Explore);
    let stable = ExploreState {
        prev_centres: d.centres.clone(),
        ..s.clone()
    };
    let r = explore_step(&stable, &p).unwrap();
    assert_eq!(r.phase, ExplorePhase::Return);
    assert!(r.stabilised && !r.done);
    assert!(distinct(&r.targets));
    let mid = Point { x: 29.5, y: 14.5 };
    for t in &r.targets {
        assert!(t.to_point().dist(mid) < 2.0, "{t} is not by the centre");
    }
    // Robots standing on their return cells: done.
    let there = ExploreState {
        robots: r.targets.clone(),
        phase: ExplorePhase::Return,
        ..s
    };
    let fin = explore_step(&there, &p).unwrap();
    assert!(fin.done);
    assert_eq!(fin.targets, r.targets);
}

#[test]
fn lawnmower_targets_follow_strips_and_finish() {
    let (known, _) = two_rooms();
    let explored = vec![false; 60 * 30];
    let s = ExploreState {
        known,
        explored,
        robots: vec![Cell::new(5, 5), Cell::new(50, 5)],
        prev_centres: vec![],
        phase: ExplorePhase::Explore,
        variance: None,
    };
    let p = ExploreParams {
        algorithm: ExploreAlgorithm::Lawnmower,
        footprint: 10,
        ..params()
    };
    let d = explore_step(&s, &p).unwrap();
    // Nothing explored: each robot starts its strip's first tile, at the top-left.
    assert_eq!(
        d.centres,
        vec![Point { x: 4.0, y: 4.0 }, Point { x: 34.0, y: 4.0 }]
    );
    assert_eq!(d.targets, vec![Cell::new(4, 4), Cell::new(34, 4)]);
    // Explore robot 0's first tile: its next tile is the one below.
    let mut e = s.explored.clone();
    for y in 0..10 {
        for x in 0..10 {
            e[y * 60 + x] = true;
        }
    }
    let d2 = explore_step(
        &ExploreState {
            explored: e,
            ..s.clone()
        },
        &p,
    )
    .unwrap();
    assert_eq!(d2.targets[0], Cell::new(4, 14));
    assert!(!d2.done);
    let all = ExploreState {
        explored: vec![true; 60 * 30],
        ..s
    };
    assert!(explore_step(&all, &p).unwrap().done);
}

#[test]
fn rejects_bad_teams_and_parameters() {
    let p = params();
    let none = state(vec![]);
    assert!(explore_step(&none, &p)
        .unwrap_err()
        .to_string()
        .contains("robots"));
    let many = state(vec![Cell::new(0, 0); 10_000]);
    assert!(explore_step(&many, &p).is_err());
    let wall = state(vec![Cell::new(30, 0)]);
    assert_eq!(
        explore_step(&wall, &p),
        Err(PlanError::RobotBlocked {
            robot: 0,
            cell: Cell::new(30, 0)
        })
    );
    let out = state(vec![Cell::new(60, 0)]);
    assert!(matches!(
        explore_step(&out, &p),
        Err(PlanError::OutOfBounds { .. })
    ));
    let ok = state(vec![Cell::new(1, 1)]);
    let big = ExploreParams { footprint: 31, ..p };
    assert!(explore_step(&ok, &big)
        .unwrap_err()
        .to_string()
        .contains("footprint"));
    let nan = ExploreParams {
        stable_tol: f64::NAN,
        ..p
    };
    assert!(explore_step(&ok, &nan).is_err());
    let nan_var = ExploreParams {
        variance_threshold: Some(f32::NAN),
        ..p
    };
    assert!(explore_step(&ok, &nan_var).is_err());
    let bad_prev = ExploreState {
        prev_centres: vec![Point {
            x: f64::NAN,
            y: 0.0,
        }],
        ..ok.clone()
    };
    assert!(explore_step(&bad_prev, &p).is_err());
    let short = ExploreState {
        explored: vec![true; 5],
        ..ok
    };
    assert!(matches!(
        explore_step(&short, &p),
        Err(PlanError::SizeMismatch { .. })
    ));
}

#[test]
fn decision_serialises_with_stable_names() {
    let s = serde_json::to_string(&ExploreAlgorithm::KMeansU2).unwrap();
    assert_eq!(s, r#""kmeans_u2""#);
    let p: ExploreParams =
        serde_json::from_str(r#"{"algorithm":"kmeans_r","footprint":32}"#).unwrap();
    assert_eq!(p.algorithm, ExploreAlgorithm::KMeansR);
    assert_eq!(p.stable_tol, 1.0);
}
