use super::*;

pub(crate) fn grid(w: u32, h: u32, data: Vec<i8>) -> OccupancyGrid {
    OccupancyGrid {
        header: Header {
            frame_id: "map".into(),
            ..Default::default()
        },
        info: MapMetaData {
            map_load_time: None,
            resolution: 0.05,
            width: w,
            height: h,
            origin: Pose {
                position: Point {
                    x: -10.0,
                    y: -2.5,
                    z: 0.0,
                },
                orientation: Quaternion::from_yaw(0.3),
            },
        },
        data,
    }
}

#[test]
fn flip_puts_grid_row_zero_at_the_image_bottom() {
    // 3 wide, 2 tall. Grid row 0 (bottom): occupied at gx=0 only; row 1 (top): free, unknown.
    let g = grid(3, 2, vec![100, 0, 0, 0, -1, 0]);
    let gc = grid_to_classes(&g, &Thresholds::default(), &DecodeLimits::default()).unwrap();
    assert_eq!(gc.convention, Convention::Percent);
    // Image row 1 is the bottom.
    assert_eq!(gc.classes.get(0, 1), Class::Occupied);
    assert_eq!(gc.classes.get(0, 0), Class::Free);
    assert_eq!(gc.known, vec![true, false, true, true, true, true]);
    assert_eq!(g.cell_index(1, 0), 4);
}

#[test]
fn trinary_thresholds_at_their_edges() {
    let g = grid(6, 1, vec![19, 20, 65, 66, 100, 0]);
    let gc = grid_to_classes(&g, &Thresholds::default(), &DecodeLimits::default()).unwrap();
    assert_eq!(gc.known, vec![true, false, false, true, true, true]);
    assert_eq!(gc.classes.get(0, 0), Class::Free);
    assert_eq!(gc.classes.get(3, 0), Class::Occupied);
    let t = Thresholds {
        occupied: 0.5,
        free: 0.3,
        convention: Convention::Percent,
    };
    let gc = grid_to_classes(&g, &t, &DecodeLimits::default()).unwrap();
    assert_eq!(gc.known, vec![true, true, true, true, true, true]);
    assert_eq!(gc.classes.get(1, 0), Class::Free);
    assert_eq!(gc.classes.get(2, 0), Class::Occupied);
}

#[test]
fn zero_one_convention_is_detected_or_requested() {
    let g = grid(3, 1, vec![0, 1, -1]);
    let gc = grid_to_classes(&g, &Thresholds::default(), &DecodeLimits::default()).unwrap();
    assert_eq!(gc.convention, Convention::Binary);
    assert_eq!(gc.classes.get(1, 0), Class::Occupied);
    assert_eq!(gc.known, vec![true, true, false]);
    // Forced percent: 1 % is free.
    let pct = Thresholds {
        convention: Convention::Percent,
        ..Default::default()
    };
    let gc = grid_to_classes(&g, &pct, &DecodeLimits::default()).unwrap();
    assert_eq!(gc.classes.get(1, 0), Class::Free);
    // Forced binary with a 100 in it.
    let bin = Thresholds {
        convention: Convention::Binary,
        ..Default::default()
    };
    let g2 = grid(2, 1, vec![0, 100]);
    assert!(matches!(
        grid_to_classes(&g2, &bin, &DecodeLimits::default()),
        Err(MapIoError::BinaryGridValue {
            index: 1,
            value: 100
        })
    ));
}

#[test]
fn round_trip_keeps_header_info_and_observed_cells() {
    // Asymmetric 4x3 grid with every kind of value, including intermediate ones.
    let data = vec![0, 100, -1, 30, -1, -1, 5, 100, 70, -1, 0, -1];
    let mut g = grid(4, 3, data.clone());
    g.header.stamp = Some(serde_json::json!({"sec": 12, "nanosec": 5}));
    g.header.extra.insert("seq".into(), serde_json::json!(7));
    let gc = grid_to_classes(&g, &Thresholds::default(), &DecodeLimits::default()).unwrap();
    // Predict "occupied" everywhere except outside in the top-left image pixel.
    let mut pred = ClassMap::filled(4, 3, Class::Occupied);
    pred.set(0, 0, Class::Outside);
    let out = classes_to_grid(&g, &pred, &gc.known, None, &ToGridOptions::default()).unwrap();
    assert_eq!(out.header, g.header);
    assert_eq!(out.info, g.info);
    for (i, (&a, &b)) in data.iter().zip(&out.data).enumerate() {
        let observed = Thresholds::default().classify_percent(a).is_some();
        if observed {
            assert_eq!(a, b, "observed cell {i} changed");
        } else {
            assert_eq!(b, OCCUPIED, "cell {i}");
        }
    }
    // Image pixel (0,0) is grid cell (0, 2) = index 8 (value 70: observed, so kept).
    assert_eq!(out.data[8], 70);
    // Abstain and outside-as-unknown.
    let abstain: Vec<bool> = (0..12).map(|i| i == 5).collect(); // image (1,1) -> grid idx 5
    let mut pred2 = ClassMap::filled(4, 3, Class::Outside);
    pred2.set(1, 1, Class::Free);
    let opts = ToGridOptions {
        outside_as: OutsideAs::Unknown,
    };
    let out2 = classes_to_grid(&g, &pred2, &gc.known, Some(&abstain), &opts).unwrap();
    assert_eq!(out2.data[5], UNKNOWN);
    assert_eq!(out2.data[2], UNKNOWN);
    let out3 = classes_to_grid(&g, &pred2, &gc.known, None, &opts).unwrap();
    assert_eq!(out3.data[5], FREE);
    // JSON round trip keeps the extra header fields.
    let json = serde_json::to_string(&out).unwrap();
    let back: OccupancyGrid = serde_json::from_str(&json).unwrap();
    assert_eq!(back, out);
    assert!(json.contains("\"seq\":7"));
}

#[test]
fn json_mirrors_nav_msgs() {
    let text = r#"{"header":{"frame_id":"map","stamp":{"secs":1,"nsecs":2}},
        "info":{"map_load_time":{"secs":0,"nsecs":0},"resolution":0.05,"width":2,"height":1,
        "origin":{"position":{"x":-1.5,"y":2.25,"z":0.0},"orientation":{"x":0.0,"y":0.0,"z":0.0,"w":1.0}}},
        "data":[-1,100]}"#;
    let g: OccupancyGrid = serde_json::from_str(text).unwrap();
    g.validate(&DecodeLimits::default()).unwrap();
    assert_eq!(g.info.origin.position.y, 2.25);
    let v: serde_json::Value = serde_json::to_value(&g).unwrap();
    let orig: serde_json::Value = serde_json::from_str(text).unwrap();
    assert_eq!(v, orig);
    // Minimal form: no header, no orientation.
    let g: OccupancyGrid = serde_json::from_str(
        r#"{"info":{"resolution":0.1,"width":1,"height":1,"origin":{"position":{"x":0,"y":0}}},"data":[0]}"#,
    )
    .unwrap();
    assert_eq!(g.info.origin.orientation.w, 1.0);
    // Out of int8 range is a serde error, not a panic.
    assert!(serde_json::from_str::<OccupancyGrid>(
        r#"{"info":{"resolution":0.1,"width":1,"height":1},"data":[300]}"#
    )
    .is_err());
}

#[test]
fn validation_names_the_problem() {
    let lim = DecodeLimits::default();
    assert!(matches!(
        grid(2, 2, vec![0; 3]).validate(&lim),
        Err(MapIoError::GridLength { len: 3, .. })
    ));
    assert!(matches!(
        grid(2, 1, vec![0, -2]).validate(&lim),
        Err(MapIoError::GridValue {
            index: 1,
            value: -2
        })
    ));
    assert!(matches!(
        grid(2, 1, vec![0, 101]).validate(&lim),
        Err(MapIoError::GridValue { index: 1, .. })
    ));
    let mut g = grid(1, 1, vec![0]);
    g.info.resolution = f64::NAN;
    assert!(matches!(
        g.validate(&lim),
        Err(MapIoError::NotPositive { .. })
    ));
    g.info.resolution = -0.05;
    assert!(matches!(
        g.validate(&lim),
        Err(MapIoError::NotPositive { .. })
    ));
    g.info.resolution = 0.05;
    g.info.origin.position.x = f64::INFINITY;
    assert!(matches!(
        g.validate(&lim),
        Err(MapIoError::NotFinite { .. })
    ));
    assert!(matches!(
        grid(0, 0, vec![]).validate(&lim),
        Err(MapIoError::ZeroSize { .. })
    ));
    let small = DecodeLimits { max_pixels: 3 };
    assert!(matches!(
        grid(2, 2, vec![0; 4]).validate(&small),
        Err(MapIoError::TooLarge { .. })
    ));
    let bad_t = Thresholds {
        occupied: 0.1,
        free: 0.5,
        convention: Convention::Auto,
    };
    assert!(matches!(
        bad_t.validate(),
        Err(MapIoError::OutOfRange { .. })
    ));
    let nan_t = Thresholds {
        occupied: f64::NAN,
        ..Default::default()
    };
    assert!(nan_t.validate().is_err());
}

#[test]
fn mismatched_prediction_sizes_are_errors() {
    let g = grid(2, 2, vec![0; 4]);
    let pred = ClassMap::filled(2, 3, Class::Free);
    assert!(matches!(
        classes_to_grid(&g, &pred, &[false; 4], None, &ToGridOptions::default()),
        Err(MapIoError::SizeMismatch { .. })
    ));
    let pred = ClassMap::filled(2, 2, Class::Free);
    assert!(matches!(
        classes_to_grid(&g, &pred, &[false; 3], None, &ToGridOptions::default()),
        Err(MapIoError::LengthMismatch { .. })
    ));
    assert!(matches!(
        classes_to_grid(
            &g,
            &pred,
            &[false; 4],
            Some(&[true; 5]),
            &ToGridOptions::default()
        ),
        Err(MapIoError::LengthMismatch { .. })
    ));
}

#[test]
fn byte_data_and_yaw() {
    // 0xff is -1: the byte form rosbridge sends.
    assert_eq!(data_from_base64("/wBkJQ==").unwrap(), vec![-1, 0, 100, 37]);
    assert_eq!(data_from_base64("/wBk").unwrap(), vec![-1, 0, 100]);
    let q = Quaternion::from_yaw(1.2);
    assert!((q.yaw() - 1.2).abs() < 1e-12);
}

#[test]
fn uncertainty_grid_flips_rows_scales_to_percent_and_is_zero_where_known() {
    // 2 wide, 2 tall; image row 0 is grid row 1 (the top).
    let g = grid(2, 2, vec![0, -1, -1, 100]);
    // Image space: top row (grid row 1) then bottom row (grid row 0).
    let values = [0.5, 1.0, 0.25, 2.0];
    let known = [false, true, true, false];
    let u = uncertainty_to_grid(&g, &values, &known, 1.0).unwrap();
    assert_eq!(u.header, g.header);
    assert_eq!(u.info, g.info);
    // Grid row 0 (bottom) = image row 1: (0,1) known -> 0, (1,1) 2.0 clamps to 100.
    // Grid row 1 (top) = image row 0: (0,0) 0.5 -> 50, (1,0) known -> 0.
    assert_eq!(u.data, vec![0, 100, 50, 0]);
    // The method's full scale sets what 100 means.
    let u = uncertainty_to_grid(&g, &values, &[false; 4], 2.0).unwrap();
    assert_eq!(u.data, vec![13, 100, 25, 50]);
}

#[test]
fn uncertainty_grid_refuses_values_that_do_not_fit_the_grid() {
    let g = grid(2, 2, vec![-1; 4]);
    let e = uncertainty_to_grid(&g, &[0.0; 3], &[false; 4], 1.0).unwrap_err();
    assert!(e.to_string().contains("uncertainty values"), "{e}");
    let e = uncertainty_to_grid(&g, &[0.0; 4], &[false; 5], 1.0).unwrap_err();
    assert!(e.to_string().contains("known mask"), "{e}");
    for scale in [0.0, -1.0, f32::NAN, f32::INFINITY] {
        assert!(uncertainty_to_grid(&g, &[0.0; 4], &[false; 4], scale).is_err());
    }
    let mut short = g.clone();
    short.data.pop();
    assert!(uncertainty_to_grid(&short, &[0.0; 4], &[false; 4], 1.0).is_err());
}
