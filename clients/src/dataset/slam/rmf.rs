//! Open-RMF `*.building.yaml` (the traffic editor's file), which is not a map_server yaml: each
//! level names its drawing, and the drawing's scale is given by `measurements`, pairs of the
//! level's vertices (in drawing pixels) with their distance in metres. A level may also carry
//! image layers, such as a laser scan of the floor, each with its own metres per pixel.

use std::path::{Path, PathBuf};

use serde_yaml::Value;

use super::super::DatasetError;

/// One image of a building file.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub path: PathBuf,
    /// Metres per pixel.
    pub resolution: f64,
    /// A level's drawing (a plan), or one of its image layers (a scan).
    pub is_layer: bool,
}

fn bad(path: &Path, reason: impl Into<String>) -> DatasetError {
    DatasetError::Yaml {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

fn number(v: &Value) -> Option<f64> {
    v.as_f64().or_else(|| v.as_i64().map(|i| i as f64))
}

/// The drawing scale of one level: the mean over its measurements of metres per pixel.
fn level_scale(level: &Value, path: &Path, name: &str) -> Result<f64, DatasetError> {
    let vertices = level["vertices"]
        .as_sequence()
        .ok_or_else(|| bad(path, format!("level {name} has no vertices")))?;
    let xy = |i: &Value| -> Option<(f64, f64)> {
        let v = vertices.get(i.as_u64()? as usize)?.as_sequence()?;
        Some((number(v.first()?)?, number(v.get(1)?)?))
    };
    let mut scales = Vec::new();
    for m in level["measurements"].as_sequence().into_iter().flatten() {
        let (Some(a), Some(b)) = (m.get(0).and_then(xy), m.get(1).and_then(xy)) else {
            return Err(bad(
                path,
                format!("level {name}: a measurement names a missing vertex"),
            ));
        };
        // `distance: [3, metres]`: the traffic editor's (type, value) pair.
        let metres = m
            .get(2)
            .and_then(|p| p["distance"].get(1))
            .and_then(number)
            .ok_or_else(|| bad(path, format!("level {name}: a measurement has no distance")))?;
        let px = ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt();
        if px > 0.0 && metres > 0.0 {
            scales.push(metres / px);
        }
    }
    if scales.is_empty() {
        return Err(bad(
            path,
            format!("level {name} has no measurement to take its scale from"),
        ));
    }
    Ok(scales.iter().sum::<f64>() / scales.len() as f64)
}

/// Every image of the building file at `path`, each once (levels may share a drawing), in
/// level order.
pub fn images(path: &Path) -> Result<Vec<Image>, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(|e| DatasetError::io(path, e))?;
    let doc: Value = serde_yaml::from_str(&text).map_err(|e| bad(path, e.to_string()))?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let levels = doc["levels"]
        .as_mapping()
        .ok_or_else(|| bad(path, "no `levels` mapping: not an RMF building file"))?;
    let mut out: Vec<Image> = Vec::new();
    let mut push = |img: Image| {
        if !out.iter().any(|o| o.path == img.path) {
            out.push(img);
        }
    };
    for (name, level) in levels {
        let name = name.as_str().unwrap_or("?");
        if let Some(file) = level["drawing"]["filename"].as_str() {
            push(Image {
                path: dir.join(file),
                resolution: level_scale(level, path, name)?,
                is_layer: false,
            });
        }
        for (_, layer) in level["layers"].as_mapping().into_iter().flatten() {
            let (Some(file), Some(scale)) = (
                layer["filename"].as_str(),
                number(&layer["transform"]["scale"]),
            ) else {
                continue;
            };
            if scale > 0.0 {
                push(Image {
                    path: dir.join(file),
                    resolution: scale,
                    is_layer: true,
                });
            }
        }
    }
    if out.is_empty() {
        return Err(bad(path, "no level names a drawing"));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scales_come_from_measurements_and_layers_from_their_transform() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("b.building.yaml");
        std::fs::write(
            &p,
            "levels:\n  L1:\n    drawing:\n      filename: a.png\n    vertices:\n      - [0, 0, 0, \"\"]\n      - [300, 400, 0, \"x\"]\n      - [10, 0, 0, \"\"]\n    measurements:\n      - [0, 1, {distance: [3, 25.0]}]\n    layers:\n      scan:\n        filename: s.png\n        transform: {scale: 0.05, yaw: 1.0}\n  L2:\n    drawing:\n      filename: a.png\n    vertices: [[0, 0, 0], [0, 100, 0]]\n    measurements: [[0, 1, {distance: [3, 9.0]}]]\n",
        )
        .unwrap();
        let imgs = images(&p).unwrap();
        assert_eq!(imgs.len(), 2, "L2's drawing is L1's: read once");
        assert_eq!(imgs[0].path, dir.path().join("a.png"));
        assert!(
            (imgs[0].resolution - 0.05).abs() < 1e-12,
            "25 m over 500 px"
        );
        assert!(!imgs[0].is_layer);
        assert_eq!((imgs[1].resolution, imgs[1].is_layer), (0.05, true));
        std::fs::write(
            &p,
            "levels:\n  L1:\n    drawing: {filename: a.png}\n    vertices: []\n",
        )
        .unwrap();
        assert!(images(&p).unwrap_err().to_string().contains("measurement"));
        std::fs::write(&p, "image: a.png\nresolution: 0.05\n").unwrap();
        assert!(images(&p).unwrap_err().to_string().contains("levels"));
    }
}
