//! map_server YAML + image pairs. Input layout: two bytes of YAML length (little endian), the
//! YAML text, then the image bytes. A loaded map is a valid grid of the image's size; written
//! back the way map_saver does and read again, it has the same classes and known cells.
#![no_main]
use libfuzzer_sys::fuzz_target;
use mapmae::mapio::decode::dimensions;
use mapmae::mapio::map_server::{load_map_server, write_map_server};
use mapmae::mapio::occupancy::{grid_to_classes, Convention, Thresholds};
use mapmae_fuzz::LIMITS;

fuzz_target!(|data: &[u8]| {
    if data.len() < 2 {
        return;
    }
    let len = u16::from_le_bytes([data[0], data[1]]) as usize;
    let rest = &data[2..];
    let (yaml, image) = rest.split_at(len.min(rest.len()));
    let Ok(yaml) = std::str::from_utf8(yaml) else {
        return;
    };
    let Ok(map) = load_map_server(yaml, image, &LIMITS) else {
        return;
    };
    let (w, h) = dimensions(image).expect("a loaded image has a header");
    assert_eq!((map.grid.info.width, map.grid.info.height), (w, h));
    map.grid
        .validate(&LIMITS)
        .expect("a loaded map is a valid grid");
    assert!(map.free_thresh_used <= map.yaml.free_thresh);
    assert_eq!(map.grid.info.resolution, map.yaml.resolution);
    let t = Thresholds {
        convention: Convention::Percent,
        ..Thresholds::default()
    };
    let classes = grid_to_classes(&map.grid, &t, &LIMITS).expect("a valid grid reads");
    let files = write_map_server(&map.grid, "map.pgm").expect("a valid grid writes");
    let back = load_map_server(&files.yaml, &files.pgm, &LIMITS).expect("written pair loads");
    let again = grid_to_classes(&back.grid, &t, &LIMITS).expect("re-read grid reads");
    assert_eq!(
        again.known, classes.known,
        "known cells changed in a map_saver round trip"
    );
    for (i, k) in classes.known.iter().enumerate() {
        if *k {
            assert_eq!(
                again.classes.data[i], classes.classes.data[i],
                "class of pixel {i}"
            );
        }
    }
});
