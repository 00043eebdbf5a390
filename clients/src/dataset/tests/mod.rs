//! Loader tests on the committed fixtures (`tests/fixtures/data`), on synthetic maps written
//! to a temporary folder, and on the whole real dataset in `../shared/data`, which sits beside
//! the checkout (in CI too).

use std::path::{Path, PathBuf};

use super::*;

mod selection;
mod sources;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/data")
}

/// The real dataset beside the checkout; its absence is a broken set-up, not a reason to pass.
fn shared_data() -> PathBuf {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    assert!(
        p.join("README.md").is_file(),
        "{} is missing: the real-data checks need the shared dataset beside the checkout",
        p.display()
    );
    p
}

fn any_licence() -> LoadOptions {
    LoadOptions {
        licences: LicenceFilter::Any,
        ..Default::default()
    }
}

fn only(source: Source) -> LoadOptions {
    LoadOptions {
        sources: vec![source],
        ..any_licence()
    }
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let dst = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_dir(&p, &dst);
        } else {
            std::fs::copy(&p, &dst).unwrap();
        }
    }
}

/// Raw samples of a binary PGM, parsed independently of the loader: the raster is the last
/// `w * h` bytes.
fn pgm_samples(path: &Path, w: usize, h: usize) -> Vec<u8> {
    let bytes = std::fs::read(path).unwrap();
    bytes[bytes.len() - w * h..].to_vec()
}
