//! nav_msgs/OccupancyGrid JSON (bare, or the `/v1/occupancy/predict` request object), read
//! under fuzzed thresholds. A grid that reads has one class and one known flag per cell, and
//! writing any prediction back keeps every observed cell and the georeferencing verbatim.
#![no_main]
use libfuzzer_sys::fuzz_target;
use mapmae::grid::{Class, ClassMap};
use mapmae::mapio::occupancy::{
    classes_to_grid, grid_to_classes, Convention, OccupancyGrid, Thresholds, ToGridOptions,
};
use mapmae::server::wire::OccupancyBody;
use mapmae_fuzz::LIMITS;

fuzz_target!(|data: &[u8]| {
    let Some((&sel, json)) = data.split_first() else {
        return;
    };
    let (grid, thresholds) = match serde_json::from_slice::<OccupancyBody>(json) {
        Ok(OccupancyBody::Grid(g)) => (g, None),
        Ok(OccupancyBody::Request(r)) => match r.occupancy_grid {
            Some(g) => (g, r.thresholds),
            None => return,
        },
        Err(_) => match serde_json::from_slice::<OccupancyGrid>(json) {
            Ok(g) => (g, None),
            Err(_) => return,
        },
    };
    let t = thresholds.unwrap_or(Thresholds {
        convention: [Convention::Auto, Convention::Percent, Convention::Binary][sel as usize % 3],
        ..Thresholds::default()
    });
    let Ok(gc) = grid_to_classes(&grid, &t, &LIMITS) else {
        return;
    };
    let (w, h) = (grid.width(), grid.height());
    assert!(w * h <= LIMITS.max_pixels as usize);
    assert_eq!((gc.classes.width, gc.classes.height), (w, h));
    assert_eq!(gc.classes.data.len(), w * h);
    assert_eq!(gc.known.len(), w * h);
    assert_ne!(gc.convention, Convention::Auto, "Auto must resolve");
    for y in 0..h {
        for x in 0..w {
            if grid.data[grid.cell_index(x, y)] < 0 {
                assert!(
                    !gc.known[y * w + x],
                    "unknown cell ({x}, {y}) read as known"
                );
            }
        }
    }
    let predicted = ClassMap::filled(w, h, [Class::Free, Class::Occupied][sel as usize & 1]);
    let out = classes_to_grid(
        &grid,
        &predicted,
        &gc.known,
        None,
        &ToGridOptions::default(),
    )
    .expect("a grid that reads takes a prediction of its size");
    assert_eq!(out.header, grid.header);
    assert_eq!(out.info, grid.info);
    for y in 0..h {
        for x in 0..w {
            let i = grid.cell_index(x, y);
            if gc.known[y * w + x] {
                assert_eq!(
                    out.data[i], grid.data[i],
                    "observed cell ({x}, {y}) rewritten"
                );
            } else {
                assert!(
                    out.data[i] == 0 || out.data[i] == 100,
                    "predicted cell {}",
                    out.data[i]
                );
            }
        }
    }
});
