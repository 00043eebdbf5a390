//! Real top-down maps turned into 224x224 three-class [`ClassMap`]s (free / occupied /
//! outside), shared by the trainer and the experiment clients.
//!
//! One module per folder of `../shared/data` ([`r2v`], [`kth`], [`ipa`], [`slam`], which holds
//! three sources: SLAM runs, drawn plans and simulated maps) plus
//! [`folder`] for any folder of maps already drawn in the class colours. Every resize goes
//! through [`pool`] (class-priority pooling, never averaging) and every big raster is cut by
//! [`window`] at a fixed scale. Each sample carries its licence, because the default model may
//! only learn from permissive data, and its building, because [`split`] keeps whole buildings
//! on one side of the train/validation split.

pub mod error;
pub mod folder;
pub mod gray;
pub mod ipa;
pub mod kth;
pub mod morph;
pub mod pool;
pub mod r2v;
pub mod slam;
pub mod split;
pub mod window;

use std::path::{Path, PathBuf};

use mapmae::grid::ClassMap;

pub use error::DatasetError;
pub use pool::{pool_priority, resample_priority};
pub use split::{split_of, Split};
pub use window::{WindowOptions, METRIC_RESOLUTION};

/// Where a sample came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Source {
    /// Raster-to-Vector apartment plans (vector annotations rasterised here).
    R2v,
    /// KTH campus floor plans as preprocessed by MapEx.
    Kth,
    /// Fraunhofer IPA room-segmentation maps (non-commercial).
    Ipa,
    /// ROS map_server grids from real robots' SLAM runs.
    Slam,
    /// Drawn floor plans (architectural drawings, CAD layouts) from the same folder.
    Drawn,
    /// Maps of simulated worlds (Gazebo, MORSE, Stage) from the same folder.
    Simulated,
    /// A user folder of maps in the class colours.
    Folder,
    /// Maps made by our own generators.
    Generated,
}

impl Source {
    /// Sources that live under the shared data root, in load order.
    pub const SHARED: [Source; 6] = [
        Source::R2v,
        Source::Kth,
        Source::Ipa,
        Source::Slam,
        Source::Drawn,
        Source::Simulated,
    ];

    /// Short stable name, used in ids and in the split hash.
    pub fn name(self) -> &'static str {
        match self {
            Source::R2v => "r2v",
            Source::Kth => "kth",
            Source::Ipa => "ipa",
            Source::Slam => "slam",
            Source::Drawn => "drawn",
            Source::Simulated => "simulated",
            Source::Folder => "folder",
            Source::Generated => "generated",
        }
    }

    /// The source a [`Source::name`] names.
    pub fn from_name(name: &str) -> Option<Source> {
        [Source::Folder, Source::Generated]
            .into_iter()
            .chain(Source::SHARED)
            .find(|s| s.name() == name)
    }

    /// Whether the source is read from `slam-maps/` (at a chosen metric resolution).
    pub fn is_metric(self) -> bool {
        matches!(self, Source::Slam | Source::Drawn | Source::Simulated)
    }

    /// Sub-folder of the shared data root holding this source, if it has one.
    pub fn dir_name(self) -> Option<&'static str> {
        match self {
            Source::R2v => Some("r2v-floorplans"),
            Source::Kth => Some("kth-mapex"),
            Source::Ipa => Some("ipa-room-segmentation"),
            Source::Slam | Source::Drawn | Source::Simulated => Some("slam-maps"),
            Source::Folder | Source::Generated => None,
        }
    }
}

/// Licence of a sample's source data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Licence {
    Mit,
    /// The MapEx repo's licence. The underlying KTH plans were released for research use with
    /// attribution and ship no licence file of their own.
    Bsd3Clear,
    /// BSD in any clause count (package.xml "BSD", BSD-3-Clause).
    Bsd,
    Apache2,
    /// Academic and non-commercial use only (IPA): evaluation, never shipped weights.
    NonCommercial,
    /// Copyleft: training on it would put the weights under question. Evaluation only.
    Gpl3,
    /// A licence whose data's manifest says weights may not be trained on it.
    EvaluationOnly,
    /// Made by our own generators.
    Generated,
}

impl Licence {
    /// Whether a model that ships may be trained on data under this licence.
    pub fn is_permissive(self) -> bool {
        matches!(
            self,
            Licence::Mit
                | Licence::Bsd3Clear
                | Licence::Bsd
                | Licence::Apache2
                | Licence::Generated
        )
    }
}

/// Which licences a load keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LicenceFilter {
    /// Only [`Licence::is_permissive`] data: what the default model trains on.
    Permissive,
    /// Everything, for evaluation.
    Any,
}

/// One 224x224 map.
#[derive(Debug, Clone, PartialEq)]
pub struct MapSample {
    /// `source/building/...`, unique within a load and stable across runs.
    pub id: String,
    pub source: Source,
    /// The unit of the split: all samples of one building share it.
    pub building: String,
    pub licence: Licence,
    pub map: ClassMap,
}

impl MapSample {
    pub fn split(&self) -> Split {
        split_of(self.source, &self.building)
    }
}

/// What [`Dataset::load`] reads.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadOptions {
    /// Sources to read, in this order (only those in [`Source::SHARED`]).
    pub sources: Vec<Source>,
    /// Keep one side of the split, or both when `None`.
    pub split: Option<Split>,
    pub licences: LicenceFilter,
    /// Stop after this many samples (in load order).
    pub limit: Option<usize>,
    /// Draw R2V icon rectangles (furniture, fixtures) as occupied instead of walls only.
    pub r2v_furniture: bool,
    /// Open the R2V doors (gaps in their walls), as a robot's sensor sees them.
    pub r2v_door_gaps: bool,
    /// Metres per pixel that SLAM maps are brought to before windows are cut (several values
    /// give crops of one big map at several scales).
    pub slam_resolution: f64,
    /// How KTH, IPA and SLAM rasters are cut.
    pub window: WindowOptions,
}

impl Default for LoadOptions {
    /// Everything that may train the shipped model, both splits. Permissive by default so a
    /// forgotten option can never leak non-commercial data into training.
    fn default() -> Self {
        LoadOptions {
            sources: Source::SHARED.to_vec(),
            split: None,
            licences: LicenceFilter::Permissive,
            limit: None,
            r2v_furniture: false,
            r2v_door_gaps: false,
            slam_resolution: METRIC_RESOLUTION,
            window: WindowOptions::default(),
        }
    }
}

impl LoadOptions {
    /// The default model's training set.
    pub fn train() -> Self {
        LoadOptions {
            split: Some(Split::Train),
            ..Default::default()
        }
    }

    /// The held-out buildings of the permissive data.
    pub fn validation() -> Self {
        LoadOptions {
            split: Some(Split::Validation),
            ..Default::default()
        }
    }

    /// Every map of every licence, both splits: evaluation only.
    pub fn everything() -> Self {
        LoadOptions {
            licences: LicenceFilter::Any,
            ..Default::default()
        }
    }

    /// Whether a building passes the split and licence filters; loaders ask before doing the
    /// (expensive) conversion.
    pub fn accepts(&self, source: Source, building: &str, licence: Licence) -> bool {
        if self.licences == LicenceFilter::Permissive && !licence.is_permissive() {
            return false;
        }
        match self.split {
            Some(s) => split_of(source, building) == s,
            None => true,
        }
    }

    /// True once `n` samples reach the limit.
    pub fn full(&self, n: usize) -> bool {
        self.limit.is_some_and(|l| n >= l)
    }
}

/// Entry point over the shared data root.
pub struct Dataset;

impl Dataset {
    /// Loads the requested sources from `root` (the folder holding `r2v-floorplans/`,
    /// `kth-mapex/`, ...). A requested source whose folder is missing is an error.
    pub fn load(root: &Path, opts: &LoadOptions) -> Result<Vec<MapSample>, DatasetError> {
        let mut out = Vec::new();
        for &source in &opts.sources {
            if opts.full(out.len()) {
                break;
            }
            type Loader = fn(&Path, &LoadOptions) -> Result<Vec<MapSample>, DatasetError>;
            let loader: Loader = match source {
                Source::R2v => r2v::load,
                Source::Kth => kth::load,
                Source::Ipa => ipa::load,
                Source::Slam => |d, o| slam::load_source(d, Source::Slam, o),
                Source::Drawn => |d, o| slam::load_source(d, Source::Drawn, o),
                Source::Simulated => |d, o| slam::load_source(d, Source::Simulated, o),
                Source::Folder | Source::Generated => {
                    return Err(DatasetError::InvalidArgument(format!(
                        "source {} is not under the data root; use folder::load",
                        source.name()
                    )))
                }
            };
            let dir = source_dir(root, source)?;
            let mut sub = opts.clone();
            sub.limit = opts.limit.map(|l| l - out.len());
            let samples = loader(&dir, &sub)?;
            out.extend(samples);
        }
        if let Some(l) = opts.limit {
            out.truncate(l);
        }
        Ok(out)
    }
}

/// The folder of a shared source under `root`, checked to exist.
pub fn source_dir(root: &Path, source: Source) -> Result<PathBuf, DatasetError> {
    let name = source.dir_name().ok_or_else(|| {
        DatasetError::InvalidArgument(format!(
            "source {} has no folder under the data root; use folder::load",
            source.name()
        ))
    })?;
    let dir = root.join(name);
    if !dir.is_dir() {
        return Err(DatasetError::MissingSource { path: dir });
    }
    Ok(dir)
}

/// Sorted entries of a directory (deterministic order on every file system).
pub(crate) fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>, DatasetError> {
    let rd = std::fs::read_dir(dir).map_err(|e| DatasetError::io(dir, e))?;
    let mut v = Vec::new();
    for e in rd {
        v.push(e.map_err(|e| DatasetError::io(dir, e))?.path());
    }
    v.sort();
    Ok(v)
}

/// Turns windows of one map into samples with ids `source/building[/stem]/xXXXX_yYYYY`
/// (the stem names the file when a building has several maps).
pub(crate) fn window_samples(
    map: &ClassMap,
    source: Source,
    building: &str,
    stem: Option<&str>,
    licence: Licence,
    opts: &WindowOptions,
) -> Result<Vec<MapSample>, DatasetError> {
    Ok(window::cut_windows(map, opts)?
        .into_iter()
        .map(|w| MapSample {
            id: match stem {
                Some(stem) => format!(
                    "{}/{building}/{stem}/x{:04}_y{:04}",
                    source.name(),
                    w.x,
                    w.y
                ),
                None => format!("{}/{building}/x{:04}_y{:04}", source.name(), w.x, w.y),
            },
            source,
            building: building.to_string(),
            licence,
            map: w.map,
        })
        .collect())
}

#[cfg(test)]
mod tests;
