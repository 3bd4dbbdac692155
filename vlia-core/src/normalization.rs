//! Normalisation statistics per embodiment: mean/std (z-score, pi0) and q01/q99 quantiles
//! (mapped to [-1, 1], pi0.5), computed over a dataset with masks so that padded
//! dimensions and absent hands do not pollute the statistics.
//!
//! A near-constant dimension would make either normaliser divide by ~0 (openpi issue 814).
//! Following the authors' code, any scale below [`MIN_SCALE`] is replaced by 1, so such a
//! dimension is only shifted, never blown up.

use std::collections::BTreeMap;
use std::path::Path;

use crate::action_layout::UNIFIED_DIM;
use crate::error::{CoreError, Result};
use crate::io::atomic_write;
use crate::sample::Sample;
use crate::sample_source::SampleSource;

/// Scales (std, or half the q01..q99 range) below this are treated as 1.
pub const MIN_SCALE: f32 = 1e-4;

/// Which normaliser to apply.
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum NormMode {
    /// (x - mean) / std.
    #[default]
    ZScore,
    /// Maps q01..q99 linearly to -1..1.
    Quantile,
}

/// Per-dimension statistics of one vector stream.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NormStats {
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
    pub q01: Vec<f32>,
    pub q99: Vec<f32>,
    /// How many values each dimension's statistics were computed from.
    pub count: Vec<u64>,
}

impl NormStats {
    /// Number of dimensions.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Statistics that leave values unchanged.
    pub fn identity(dim: usize) -> Self {
        NormStats {
            mean: vec![0.0; dim],
            std: vec![1.0; dim],
            q01: vec![-1.0; dim],
            q99: vec![1.0; dim],
            count: vec![0; dim],
        }
    }

    fn offset_scale(&self, mode: NormMode, i: usize) -> (f32, f32) {
        let (offset, scale) = match mode {
            NormMode::ZScore => (self.mean[i], self.std[i]),
            NormMode::Quantile => (
                (self.q99[i] + self.q01[i]) / 2.0,
                (self.q99[i] - self.q01[i]) / 2.0,
            ),
        };
        (offset, if scale < MIN_SCALE { 1.0 } else { scale })
    }

    /// Normalises `values` in place.
    pub fn normalize(&self, mode: NormMode, values: &mut [f32]) -> Result<()> {
        self.check_dim(values.len())?;
        for (i, v) in values.iter_mut().enumerate() {
            let (offset, scale) = self.offset_scale(mode, i);
            *v = (*v - offset) / scale;
        }
        Ok(())
    }

    /// Inverse of [`NormStats::normalize`].
    pub fn unnormalize(&self, mode: NormMode, values: &mut [f32]) -> Result<()> {
        self.check_dim(values.len())?;
        for (i, v) in values.iter_mut().enumerate() {
            let (offset, scale) = self.offset_scale(mode, i);
            *v = *v * scale + offset;
        }
        Ok(())
    }

    fn check_dim(&self, got: usize) -> Result<()> {
        if got != self.dim() {
            return Err(CoreError::WrongLength {
                what: "vector to normalise".into(),
                expected: self.dim(),
                got,
            });
        }
        Ok(())
    }
}

/// Accumulates values dimension by dimension, then computes [`NormStats`]. Quantiles are
/// exact (all values are kept), which is affordable at the scale VLIA runs on one machine:
/// a million 48-D frames take ~190 MB.
#[derive(Clone, Debug)]
pub struct NormStatsBuilder {
    values: Vec<Vec<f32>>,
}

impl NormStatsBuilder {
    pub fn new(dim: usize) -> Self {
        NormStatsBuilder {
            values: vec![Vec::new(); dim],
        }
    }

    /// Adds one vector; dimensions where `mask` is false are skipped. Errors on a length
    /// mismatch or a non-finite unmasked value.
    pub fn push(&mut self, values: &[f32], mask: &[bool]) -> Result<()> {
        let dim = self.values.len();
        if values.len() != dim || mask.len() != dim {
            return Err(CoreError::invalid(format!(
                "statistics over {dim} dims got a vector of {} and a mask of {}",
                values.len(),
                mask.len()
            )));
        }
        for (i, (&v, &m)) in values.iter().zip(mask).enumerate() {
            if m {
                if !v.is_finite() {
                    return Err(CoreError::NotFinite {
                        what: "value for normalisation statistics".into(),
                        index: i,
                        value: f64::from(v),
                    });
                }
                self.values[i].push(v);
            }
        }
        Ok(())
    }

    /// Adds every value `other` received (the builders must have the same dimension).
    pub fn absorb(&mut self, other: NormStatsBuilder) {
        debug_assert_eq!(self.values.len(), other.values.len());
        for (mine, theirs) in self.values.iter_mut().zip(other.values) {
            mine.extend(theirs);
        }
    }

    /// The statistics. Dimensions that never received a value get identity statistics
    /// (mean 0, std 1, quantiles -1/1) and a count of 0.
    pub fn finish(mut self) -> NormStats {
        let dim = self.values.len();
        let mut stats = NormStats::identity(dim);
        for (i, column) in self.values.iter_mut().enumerate() {
            if column.is_empty() {
                continue;
            }
            let n = column.len() as f64;
            let mean = column.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
            let var = column
                .iter()
                .map(|&v| (f64::from(v) - mean).powi(2))
                .sum::<f64>()
                / n;
            column.sort_by(f32::total_cmp);
            stats.mean[i] = mean as f32;
            stats.std[i] = var.sqrt() as f32;
            stats.q01[i] = quantile_sorted(column, 0.01);
            stats.q99[i] = quantile_sorted(column, 0.99);
            stats.count[i] = column.len() as u64;
        }
        stats
    }
}

/// Linear-interpolation quantile of sorted data (NumPy's default method).
fn quantile_sorted(sorted: &[f32], q: f64) -> f32 {
    let pos = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    let frac = (pos - lo as f64) as f32;
    sorted[lo] + (sorted[hi] - sorted[lo]) * frac
}

/// Statistics of one embodiment's states and actions (both in the unified layout).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EmbodimentStats {
    pub state: NormStats,
    pub action: NormStats,
}

/// Statistics for every embodiment of a dataset, keyed by registry name.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DatasetStats {
    pub embodiments: BTreeMap<String, EmbodimentStats>,
}

impl DatasetStats {
    /// The statistics of `embodiment`, or an error naming the ones present.
    pub fn get(&self, embodiment: &str) -> Result<&EmbodimentStats> {
        self.embodiments.get(embodiment).ok_or_else(|| {
            CoreError::invalid(format!(
                "no normalisation statistics for embodiment `{embodiment}` (have: {})",
                self.embodiments
                    .keys()
                    .cloned()
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
        })
    }

    /// Statistics of states and actions per embodiment over every `stride`-th frame of
    /// `sources`, taken after `prepare` (e.g. turning actions into deltas) as training
    /// will see them. Only real dimensions count: the embodiment's action mask, and for
    /// humans the present hand (the samples' loss masks). `pooled`: every embodiment
    /// gets the statistics of all samples together.
    pub fn of_sources(
        sources: &mut [&mut dyn SampleSource],
        horizon: usize,
        stride: usize,
        prepare: &dyn Fn(&mut Sample),
        pooled: bool,
    ) -> Result<Self> {
        let mut builders: BTreeMap<String, (NormStatsBuilder, NormStatsBuilder)> = BTreeMap::new();
        for source in sources.iter_mut() {
            for (episode, n) in source.episode_lengths().into_iter().enumerate() {
                for t in (0..n).step_by(stride.max(1)) {
                    let mut sample = source.sample_without_image(episode, t, horizon)?;
                    prepare(&mut sample);
                    let (state, action) =
                        builders
                            .entry(sample.embodiment.clone())
                            .or_insert_with(|| {
                                (
                                    NormStatsBuilder::new(UNIFIED_DIM),
                                    NormStatsBuilder::new(UNIFIED_DIM),
                                )
                            });
                    state.push(&sample.state, &sample.loss_mask(0).0)?;
                    for (step, a) in sample.actions.iter().enumerate() {
                        action.push(a, &sample.loss_mask(step).0)?;
                    }
                }
            }
        }
        let finish = |(state, action): (NormStatsBuilder, NormStatsBuilder)| EmbodimentStats {
            state: state.finish(),
            action: action.finish(),
        };
        let embodiments = if pooled {
            let names: Vec<String> = builders.keys().cloned().collect();
            let mut all = (
                NormStatsBuilder::new(UNIFIED_DIM),
                NormStatsBuilder::new(UNIFIED_DIM),
            );
            for (state, action) in builders.into_values() {
                all.0.absorb(state);
                all.1.absorb(action);
            }
            let all = finish(all);
            names.into_iter().map(|name| (name, all.clone())).collect()
        } else {
            builders
                .into_iter()
                .map(|(name, parts)| (name, finish(parts)))
                .collect()
        };
        Ok(DatasetStats { embodiments })
    }

    /// Normalises a training sample's state and actions with its embodiment's statistics.
    pub fn normalize_sample(&self, mode: NormMode, sample: &mut Sample) -> Result<()> {
        let stats = self.get(&sample.embodiment)?;
        stats.state.normalize(mode, &mut sample.state)?;
        for action in &mut sample.actions {
            stats.action.normalize(mode, action)?;
        }
        Ok(())
    }

    /// Writes the statistics as pretty JSON, atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        let json = serde_json::to_vec_pretty(self).map_err(|source| CoreError::Json {
            path: path.to_path_buf(),
            source,
        })?;
        atomic_write(path, &json)
    }

    /// Reads statistics written by [`DatasetStats::save`], checking that every vector of
    /// an entry has the same length.
    pub fn load(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|source| CoreError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let stats: DatasetStats =
            serde_json::from_slice(&bytes).map_err(|source| CoreError::Json {
                path: path.to_path_buf(),
                source,
            })?;
        for (name, entry) in &stats.embodiments {
            for (which, s) in [("state", &entry.state), ("action", &entry.action)] {
                let d = s.dim();
                if [s.std.len(), s.q01.len(), s.q99.len(), s.count.len()] != [d; 4] {
                    return Err(CoreError::invalid(format!(
                        "{}: `{name}.{which}` has vectors of different lengths",
                        path.display()
                    )));
                }
                // A statistic of NaN or beyond any real quantity's scale would turn every
                // normalised value and every served action into garbage.
                for (stat, values) in [
                    ("mean", &s.mean),
                    ("std", &s.std),
                    ("q01", &s.q01),
                    ("q99", &s.q99),
                ] {
                    let what = format!("{}: `{name}.{which}.{stat}`", path.display());
                    crate::error::check_magnitude(&what, values)?;
                }
            }
        }
        Ok(stats)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics_match_numpy_and_respect_masks() {
        let mut b = NormStatsBuilder::new(3);
        for i in 0..101 {
            let v = i as f32;
            // Dim 2 is masked out on odd rows and is constant otherwise.
            b.push(&[v, -2.0 * v, 7.0], &[true, true, i % 2 == 0])
                .unwrap();
        }
        let s = b.finish();
        assert!((s.mean[0] - 50.0).abs() < 1e-5);
        // np.std(np.arange(101)) = 29.154759...
        assert!((s.std[0] - 29.154_76).abs() < 1e-3);
        // np.quantile(np.arange(101), [0.01, 0.99]) = [1, 99]
        assert_eq!((s.q01[0], s.q99[0]), (1.0, 99.0));
        assert_eq!((s.q01[1], s.q99[1]), (-198.0, -2.0));
        assert_eq!(s.count, vec![101, 101, 51]);
        assert_eq!(s.std[2], 0.0);
    }

    #[test]
    fn constant_dimensions_are_shifted_not_blown_up() {
        let mut b = NormStatsBuilder::new(2);
        for i in 0..10 {
            b.push(&[3.0, i as f32], &[true, true]).unwrap();
        }
        let s = b.finish();
        for mode in [NormMode::ZScore, NormMode::Quantile] {
            let mut v = [3.5, 4.0];
            s.normalize(mode, &mut v).unwrap();
            assert!((v[0] - 0.5).abs() < 1e-6, "{mode:?}: {v:?}");
            s.unnormalize(mode, &mut v).unwrap();
            assert!((v[0] - 3.5).abs() < 1e-6 && (v[1] - 4.0).abs() < 1e-5);
        }
        assert!(s.normalize(NormMode::ZScore, &mut [0.0]).is_err());
    }

    #[test]
    fn unseen_dimensions_get_identity_statistics() {
        let mut b = NormStatsBuilder::new(2);
        b.push(&[1.0, 9.0], &[true, false]).unwrap();
        let s = b.finish();
        let mut v = [1.0, 9.0];
        s.normalize(NormMode::Quantile, &mut v).unwrap();
        assert_eq!(v[1], 9.0);
    }

    #[test]
    fn bad_vectors_are_rejected() {
        let mut b = NormStatsBuilder::new(2);
        assert!(b.push(&[1.0], &[true]).is_err());
        assert!(b.push(&[f32::INFINITY, 0.0], &[true, true]).is_err());
        // A non-finite value in a masked-out dimension is ignored, not an error.
        assert!(b.push(&[f32::NAN, 0.0], &[false, true]).is_ok());
    }

    #[test]
    fn save_load_round_trip_and_clear_errors() {
        let dir = std::env::temp_dir().join(format!("vlia-norm-test-{}", std::process::id()));
        let path = dir.join("stats.json");
        let mut b = NormStatsBuilder::new(2);
        b.push(&[1.0, 2.0], &[true, true]).unwrap();
        let s = b.finish();
        let mut stats = DatasetStats::default();
        stats.embodiments.insert(
            "aloha".into(),
            EmbodimentStats {
                state: s.clone(),
                action: s,
            },
        );
        stats.save(&path).unwrap();
        assert_eq!(DatasetStats::load(&path).unwrap(), stats);
        assert!(
            stats
                .get("g1")
                .unwrap_err()
                .to_string()
                .contains("have: aloha")
        );
        std::fs::write(&path, b"{ not json").unwrap();
        let err = DatasetStats::load(&path).unwrap_err().to_string();
        assert!(
            err.contains("stats.json") && err.contains("invalid JSON"),
            "{err}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
