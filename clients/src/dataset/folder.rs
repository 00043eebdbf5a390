//! Any folder of maps already drawn in the three class colours (free green, occupied red,
//! outside blue): user data, exported predictions, generated maps. Pixels take the nearest
//! class colour (so mild compression noise is harmless) and each map is fitted into 224x224
//! by class-priority pooling and letterboxed with outside.

use std::path::Path;

use super::pool::fit_square;
use super::{sorted_entries, DatasetError, Licence, MapSample, Source};
use mapmae::grid::{ClassMap, MAP_SIZE};

/// Reads one class-colour PNG and fits it into 224x224.
pub fn read_map(path: &Path) -> Result<ClassMap, DatasetError> {
    let bytes = std::fs::read(path).map_err(|e| DatasetError::io(path, e))?;
    let img =
        image::load_from_memory_with_format(&bytes, image::ImageFormat::Png).map_err(|e| {
            DatasetError::Image {
                path: path.to_path_buf(),
                source: e,
            }
        })?;
    if img.width() == 0 || img.height() == 0 {
        return Err(DatasetError::invalid(path, "empty image"));
    }
    let map = ClassMap::from_rgb_nearest(&img.to_rgb8());
    fit_square(&map, MAP_SIZE)
}

/// Every `*.png` directly in `dir`, in file-name order. The folder's provenance is the
/// caller's to know, so the caller says which licence the maps carry; each file is its own
/// building (the split cannot know better).
pub fn load(
    dir: &Path,
    source: Source,
    licence: Licence,
    limit: Option<usize>,
) -> Result<Vec<MapSample>, DatasetError> {
    if !dir.is_dir() {
        return Err(DatasetError::MissingSource {
            path: dir.to_path_buf(),
        });
    }
    let mut out = Vec::new();
    for path in sorted_entries(dir)? {
        if limit.is_some_and(|l| out.len() >= l) {
            break;
        }
        if !path.is_file()
            || path
                .extension()
                .is_none_or(|e| !e.eq_ignore_ascii_case("png"))
        {
            continue;
        }
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        out.push(MapSample {
            id: format!("{}/{stem}", source.name()),
            source,
            building: stem,
            licence,
            map: read_map(&path)?,
        });
    }
    Ok(out)
}
