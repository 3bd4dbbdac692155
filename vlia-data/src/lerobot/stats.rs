//! `meta/stats.json` as LeRobot v3.0 writes it: per feature `min, max, mean, std, count`
//! and the quantiles `q01, q10, q50, q90, q99`, each a list over the feature's values;
//! cameras per colour channel in [0, 1], shaped `(3, 1, 1)`. LeRobot v2.1 writes `min,
//! max, mean, std, count`. Read back ([`embodiment_stats`]), a dataset's state and action
//! statistics become normalisation statistics in an embodiment's unified layout.

use std::path::Path;

use serde_json::{Value, json};
use vlia_core::normalization::{EmbodimentStats, NormMode, NormStats};
use vlia_core::{Embodiment, UNIFIED_DIM};

use crate::error::{DataError, Result};

/// LeRobot's quantiles and their keys.
const QUANTILES: [(f64, &str); 5] = [
    (0.01, "q01"),
    (0.10, "q10"),
    (0.50, "q50"),
    (0.90, "q90"),
    (0.99, "q99"),
];

/// Statistics of a vector feature, accumulated row by row (values kept for the exact
/// quantiles: `rows x width` floats).
#[derive(Debug, Default)]
pub struct VectorStats {
    columns: Vec<Vec<f64>>,
}

impl VectorStats {
    pub fn push(&mut self, row: &[f64]) {
        if self.columns.is_empty() {
            self.columns = vec![Vec::new(); row.len()];
        }
        for (c, v) in self.columns.iter_mut().zip(row) {
            c.push(*v);
        }
    }

    /// The stats object (`None` without rows).
    pub fn to_json(&mut self) -> Option<Value> {
        let count = self.columns.first()?.len();
        for c in &mut self.columns {
            c.sort_by(f64::total_cmp);
        }
        let per = |f: &dyn Fn(&[f64]) -> f64| -> Value {
            Value::from(self.columns.iter().map(|c| f(c)).collect::<Vec<_>>())
        };
        let mut out = json!({
            "min": per(&|c| c[0]),
            "max": per(&|c| c[c.len() - 1]),
            "mean": per(&|c| mean(c)),
            "std": per(&|c| std(c)),
            "count": [count],
        });
        for (q, key) in QUANTILES {
            out[key] = per(&|c| quantile(c, q));
        }
        Some(out)
    }
}

/// Per-channel statistics of RGB frames, from 256-bin histograms (exact for 8-bit
/// images), in [0, 1].
#[derive(Debug)]
pub struct ImageStats {
    histograms: [[u64; 256]; 3],
    frames: u64,
}

impl Default for ImageStats {
    fn default() -> Self {
        ImageStats {
            histograms: [[0; 256]; 3],
            frames: 0,
        }
    }
}

impl ImageStats {
    /// Adds one interleaved RGB frame.
    pub fn push(&mut self, rgb: &[u8]) {
        for px in rgb.chunks_exact(3) {
            for (h, &v) in self.histograms.iter_mut().zip(px) {
                h[v as usize] += 1;
            }
        }
        self.frames += 1;
    }

    pub fn to_json(&self) -> Option<Value> {
        if self.frames == 0 {
            return None;
        }
        let shaped = |f: &dyn Fn(&[u64; 256]) -> f64| -> Value {
            Value::from(
                self.histograms
                    .iter()
                    .map(|h| json!([[f(h)]]))
                    .collect::<Vec<_>>(),
            )
        };
        let total = |h: &[u64; 256]| h.iter().sum::<u64>() as f64;
        let mean = |h: &[u64; 256]| {
            h.iter()
                .enumerate()
                .map(|(v, &n)| v as f64 * n as f64)
                .sum::<f64>()
                / total(h)
                / 255.0
        };
        let hist_quantile = |h: &[u64; 256], q: f64| {
            let target = q * (total(h) - 1.0);
            let mut seen = 0u64;
            for (v, &n) in h.iter().enumerate() {
                seen += n;
                if seen as f64 > target {
                    return v as f64 / 255.0;
                }
            }
            1.0
        };
        let mut out = json!({
            "min": shaped(&|h| h.iter().position(|&n| n > 0).unwrap_or(0) as f64 / 255.0),
            "max": shaped(&|h| h.iter().rposition(|&n| n > 0).unwrap_or(0) as f64 / 255.0),
            "mean": shaped(&mean),
            "std": shaped(&|h| {
                let m = mean(h);
                (h.iter()
                    .enumerate()
                    .map(|(v, &n)| (v as f64 / 255.0 - m).powi(2) * n as f64)
                    .sum::<f64>()
                    / total(h))
                .sqrt()
            }),
            "count": [self.frames],
        });
        for (q, key) in QUANTILES {
            out[key] = shaped(&|h| hist_quantile(h, q));
        }
        Some(out)
    }
}

/// The statistics of features `state_key` and `action_key` in `path` (a LeRobot
/// `meta/stats.json`), placed in `embodiment`'s unified layout. Errors name the file and
/// key: a missing feature or statistic (`q01`/`q99` are needed by `mode = "quantile"`),
/// a length other than the embodiment's, a non-finite value, or an embodiment whose
/// unified layout is not a placement of its native values (a layout that converts
/// values, whose statistics do not carry over).
pub fn embodiment_stats(
    path: &Path,
    state_key: &str,
    action_key: &str,
    embodiment: &dyn Embodiment,
    mode: NormMode,
) -> Result<EmbodimentStats> {
    let json = read_json(path)?;
    let places = placement(embodiment).map_err(|why| DataError::invalid(path, "stats", why))?;
    let feature = |key: &str, width: usize| -> Result<NormStats> {
        let entry = json.get(key).ok_or_else(|| {
            let known: Vec<&str> = json
                .as_object()
                .map(|o| o.keys().map(String::as_str).collect())
                .unwrap_or_default();
            DataError::invalid(
                path,
                key,
                format!(
                    "no statistics of `{key}` (the file has: {})",
                    known.join(", ")
                ),
            )
        })?;
        let values = |stat: &str, needed: bool| -> Result<Option<Vec<f32>>> {
            let Some(list) = entry.get(stat) else {
                return if needed {
                    Err(DataError::invalid(
                        path,
                        format!("{key}.{stat}"),
                        if stat.starts_with('q') {
                            "missing; quantile normalisation needs q01 and q99 (LeRobot v3.0 writes them; v2.1 does not): recompute the statistics or use data.normalization = \"z_score\"".to_string()
                        } else {
                            "missing".to_string()
                        },
                    ))
                } else {
                    Ok(None)
                };
            };
            let parsed: Option<Vec<f32>> = list.as_array().and_then(|items| {
                items
                    .iter()
                    .map(|v| v.as_f64().map(|x| x as f32).filter(|x| x.is_finite()))
                    .collect()
            });
            match parsed {
                Some(v) if v.len() == width => Ok(Some(v)),
                Some(v) => Err(DataError::invalid(
                    path,
                    format!("{key}.{stat}"),
                    format!(
                        "{} values, but embodiment `{}` has {width}",
                        v.len(),
                        embodiment.name()
                    ),
                )),
                None => Err(DataError::invalid(
                    path,
                    format!("{key}.{stat}"),
                    "must be a list of finite numbers",
                )),
            }
        };
        let quantile = mode == NormMode::Quantile;
        let mean = values("mean", true)?.expect("required");
        let std = values("std", true)?.expect("required");
        let q01 = values("q01", quantile)?;
        let q99 = values("q99", quantile)?;
        let count = entry
            .get("count")
            .and_then(|c| c.as_array()?.first()?.as_u64())
            .unwrap_or(0);
        let mut stats = NormStats::identity(UNIFIED_DIM);
        for (native, &unified) in places.iter().enumerate().take(width) {
            stats.mean[unified] = mean[native];
            stats.std[unified] = std[native];
            if let (Some(lo), Some(hi)) = (&q01, &q99) {
                stats.q01[unified] = lo[native];
                stats.q99[unified] = hi[native];
            }
            stats.count[unified] = count;
        }
        Ok(stats)
    };
    Ok(EmbodimentStats {
        state: feature(state_key, embodiment.state_dim())?,
        action: feature(action_key, embodiment.action_dim())?,
    })
}

/// One line per vector feature of a `meta/stats.json` (cameras left out): its name, the
/// statistics it has, its width and frame count. What `vlia dataset info` shows.
pub fn describe(path: &Path) -> Result<Vec<String>> {
    let json = read_json(path)?;
    let Some(features) = json.as_object() else {
        return Err(DataError::invalid(path, "stats", "must be a JSON object"));
    };
    Ok(features
        .iter()
        .filter_map(|(key, entry)| {
            let mean = entry.get("mean")?.as_array()?;
            // Cameras' statistics are per channel, nested `(3, 1, 1)`.
            if mean.first().is_some_and(Value::is_array) {
                return None;
            }
            let stats: Vec<&str> = ["mean", "std", "min", "max", "q01", "q99"]
                .into_iter()
                .filter(|s| entry.get(*s).is_some())
                .collect();
            let count = entry
                .get("count")
                .and_then(|c| c.as_array()?.first()?.as_u64())
                .map_or_else(|| "count not given".to_string(), |n| format!("{n} frames"));
            Some(format!(
                "{key}: {} over {} values ({count})",
                stats.join(", "),
                mean.len()
            ))
        })
        .collect())
}

fn read_json(path: &Path) -> Result<Value> {
    let text = std::fs::read_to_string(path).map_err(|source| DataError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| DataError::Json {
        path: path.to_path_buf(),
        source,
    })
}

/// The unified index of each native dimension, found by converting one-hot vectors; an
/// error unless every native value lands unchanged in a slot of its own.
fn placement(embodiment: &dyn Embodiment) -> std::result::Result<Vec<usize>, String> {
    let dim = embodiment.state_dim().max(embodiment.action_dim());
    let not_placed = || {
        format!(
            "embodiment `{}` ({} layout) converts its native values into the unified layout, so a dataset's statistics do not carry over: set data.norm_stats = \"recompute\"",
            embodiment.name(),
            embodiment.layout().as_str()
        )
    };
    let zero = embodiment
        .to_unified(&vec![0.0; dim])
        .map_err(|_| not_placed())?;
    if zero.iter().any(|&v| v != 0.0) {
        return Err(not_placed());
    }
    let mut places = Vec::with_capacity(dim);
    for i in 0..dim {
        let mut one_hot = vec![0.0; dim];
        one_hot[i] = 0.5;
        let unified = embodiment.to_unified(&one_hot).map_err(|_| not_placed())?;
        let hits: Vec<usize> = (0..UNIFIED_DIM).filter(|&j| unified[j] != 0.0).collect();
        match hits[..] {
            [j] if unified[j] == 0.5 && !places.contains(&j) => places.push(j),
            _ => return Err(not_placed()),
        }
    }
    Ok(places)
}

fn mean(sorted: &[f64]) -> f64 {
    sorted.iter().sum::<f64>() / sorted.len() as f64
}

/// Population standard deviation (numpy's default, which LeRobot uses).
fn std(sorted: &[f64]) -> f64 {
    let m = mean(sorted);
    (sorted.iter().map(|v| (v - m).powi(2)).sum::<f64>() / sorted.len() as f64).sqrt()
}

/// numpy's default (linear) quantile of sorted values.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vector_stats_match_numpy() {
        // numpy: np.quantile([0, 1, 2, 3, 10], 0.1) = 0.4, std (ddof 0) = 3.5440...
        let mut s = VectorStats::default();
        for v in [3.0, 0.0, 10.0, 1.0, 2.0] {
            s.push(&[v, -v]);
        }
        let j = s.to_json().unwrap();
        assert_eq!(j["min"], json!([0.0, -10.0]));
        assert_eq!(j["count"], json!([5]));
        assert!((j["q10"][0].as_f64().unwrap() - 0.4).abs() < 1e-12);
        assert!((j["q50"][1].as_f64().unwrap() + 2.0).abs() < 1e-12);
        assert!((j["std"][0].as_f64().unwrap() - 3.544_009_029_333_87).abs() < 1e-12);
    }

    #[test]
    fn image_stats_are_per_channel_in_unit_range() {
        let mut s = ImageStats::default();
        s.push(&[0, 255, 51, 255, 255, 51]);
        let j = s.to_json().unwrap();
        assert_eq!(j["mean"], json!([[[0.5]], [[1.0]], [[0.2]]]));
        assert_eq!(j["min"][0], json!([[0.0]]));
        assert_eq!(j["std"][2], json!([[0.0]]));
    }
}
