//! A batch's samples grouped by the cameras they have, so that each group's prefix runs
//! over its own cameras' blocks only, and the groups' caches merged back into the
//! batch's layout (the blocks a group lacks filled with zero keys and values, which its
//! masks never attend to).

use burn::prelude::*;

use crate::kv_cache::{KvCache, LayerCache};

/// One set of cameras and the samples (batch rows, in order) that have exactly it.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraGroup {
    pub cameras: Vec<bool>,
    pub rows: Vec<usize>,
}

/// The samples of `present` (per sample, which cameras it has) grouped by camera set,
/// in order of first appearance. A sample with no camera at all keeps the first camera's
/// block (masked), so that every group has a block to run.
pub fn camera_groups(present: &[Vec<bool>]) -> Vec<CameraGroup> {
    let mut groups: Vec<CameraGroup> = Vec::new();
    for (row, cameras) in present.iter().enumerate() {
        let mut cameras = cameras.clone();
        if !cameras.contains(&true)
            && let Some(first) = cameras.first_mut()
        {
            *first = true;
        }
        match groups.iter_mut().find(|g| g.cameras == cameras) {
            Some(group) => group.rows.push(row),
            None => groups.push(CameraGroup {
                cameras,
                rows: vec![row],
            }),
        }
    }
    groups
}

/// Every camera that some group runs.
pub fn union(groups: &[CameraGroup]) -> Vec<bool> {
    let cameras = groups.first().map_or(0, |g| g.cameras.len());
    (0..cameras)
        .map(|c| groups.iter().any(|g| g.cameras[c]))
        .collect()
}

/// A group's cache, laid out as `[its cameras' blocks][text]`, in the layout of the
/// cameras `kept` (`[kept blocks][text]`): each block the group lacks becomes zeros of
/// `patches` positions.
pub fn pad_to_layout(cache: KvCache, group: &[bool], kept: &[bool], patches: usize) -> KvCache {
    let layers = cache
        .layers
        .into_iter()
        .map(|layer| LayerCache {
            keys: pad_tensor(layer.keys, group, kept, patches),
            values: pad_tensor(layer.values, group, kept, patches),
        })
        .collect();
    KvCache { layers }
}

fn pad_tensor(t: Tensor<4>, group: &[bool], kept: &[bool], patches: usize) -> Tensor<4> {
    let [b, heads, seq, dim] = t.dims();
    let device = t.device();
    let mut parts = Vec::new();
    let mut offset = 0;
    for (c, &wanted) in kept.iter().enumerate() {
        if !wanted {
            continue;
        }
        if group[c] {
            parts.push(t.clone().narrow(2, offset, patches));
            offset += patches;
        } else {
            parts.push(Tensor::zeros([b, heads, patches, dim], &device));
        }
    }
    parts.push(t.narrow(2, offset, seq - offset));
    Tensor::cat(parts, 2)
}

/// The groups' caches (each over its rows, in the same layout) as one cache over the
/// whole batch, rows back in batch order.
pub fn merge_rows(caches: Vec<KvCache>, groups: &[CameraGroup]) -> KvCache {
    let order: Vec<usize> = groups.iter().flat_map(|g| g.rows.iter().copied()).collect();
    let mut back = vec![0i64; order.len()];
    for (position, &row) in order.iter().enumerate() {
        back[row] = position as i64;
    }
    let layers = caches.first().map_or(0, |c| c.layers.len());
    let mut per_layer: Vec<(Vec<Tensor<4>>, Vec<Tensor<4>>)> =
        (0..layers).map(|_| (Vec::new(), Vec::new())).collect();
    for cache in caches {
        for (slot, layer) in per_layer.iter_mut().zip(cache.layers) {
            slot.0.push(layer.keys);
            slot.1.push(layer.values);
        }
    }
    let layers = per_layer
        .into_iter()
        .map(|(keys, values)| {
            let device = keys[0].device();
            let back = Tensor::<1, Int>::from_ints(back.as_slice(), &device);
            LayerCache {
                keys: Tensor::cat(keys, 0).select(0, back.clone()),
                values: Tensor::cat(values, 0).select(0, back),
            }
        })
        .collect();
    KvCache { layers }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_are_grouped_by_their_exact_camera_set() {
        let t = true;
        let f = false;
        let groups = camera_groups(&[vec![t, f, f], vec![t, t, t], vec![t, f, f], vec![f, f, f]]);
        assert_eq!(
            groups,
            vec![
                CameraGroup {
                    cameras: vec![t, f, f],
                    rows: vec![0, 2, 3]
                },
                CameraGroup {
                    cameras: vec![t, t, t],
                    rows: vec![1]
                },
            ]
        );
        assert_eq!(union(&groups), vec![t, t, t]);
    }

    #[test]
    fn padding_puts_zero_blocks_where_a_group_lacks_a_camera() {
        let device = Device::flex();
        // Two positions per block, one text position; the group has cameras 0 and 2.
        let keys =
            Tensor::<1>::from_floats([1.0, 2.0, 3.0, 4.0, 5.0], &device).reshape([1, 1, 5, 1]);
        let cache = KvCache {
            layers: vec![LayerCache {
                keys: keys.clone(),
                values: keys * 10.0,
            }],
        };
        let padded = pad_to_layout(cache, &[true, false, true], &[true, true, true], 2);
        let keys: Vec<f32> = padded.layers[0]
            .keys
            .clone()
            .into_data()
            .try_to_vec()
            .unwrap();
        assert_eq!(keys, vec![1.0, 2.0, 0.0, 0.0, 3.0, 4.0, 5.0]);
        let values: Vec<f32> = padded.layers[0]
            .values
            .clone()
            .into_data()
            .try_to_vec()
            .unwrap();
        assert_eq!(values, vec![10.0, 20.0, 0.0, 0.0, 30.0, 40.0, 50.0]);
    }

    #[test]
    fn merged_rows_come_back_in_batch_order() {
        let device = Device::flex();
        let row = |v: f32| Tensor::<1>::from_floats([v], &device).reshape([1, 1, 1, 1]);
        let cache = |rows: Vec<f32>| KvCache {
            layers: vec![LayerCache {
                keys: Tensor::cat(rows.iter().map(|&v| row(v)).collect(), 0),
                values: Tensor::cat(rows.iter().map(|&v| row(-v)).collect(), 0),
            }],
        };
        let groups = [
            CameraGroup {
                cameras: vec![true],
                rows: vec![0, 2],
            },
            CameraGroup {
                cameras: vec![true],
                rows: vec![1],
            },
        ];
        let merged = merge_rows(vec![cache(vec![0.0, 2.0]), cache(vec![1.0])], &groups);
        let keys: Vec<f32> = merged.layers[0]
            .keys
            .clone()
            .into_data()
            .try_to_vec()
            .unwrap();
        assert_eq!(keys, vec![0.0, 1.0, 2.0]);
        let values: Vec<f32> = merged.layers[0]
            .values
            .clone()
            .into_data()
            .try_to_vec()
            .unwrap();
        assert_eq!(values, vec![0.0, -1.0, -2.0]);
    }
}
