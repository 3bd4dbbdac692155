//! Summing the shards' gradients across the GPUs of one process with Burn's collective
//! (`burn::tensor::distributed::all_reduce`: NCCL through CubeCL on CUDA, the only
//! backend of Burn 0.22 with a transport between devices). Each shard's model is a fork
//! of one model on its own device, so the gradients match by parameter id; every device
//! takes part in every parameter's all-reduce (zeros where a shard has no gradient, as
//! the ranks of `grad_allreduce` do), and the first device's sums are kept, where the
//! model and its optimiser live.
//!
//! The explicit all-reduce rather than Burn's gradient-sync server (parameters marked
//! with `set_distributed`, synced inside `backward`): it keeps one model, one optimiser
//! and one EMA as the other engines do, and the step stays the same code path.

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::prelude::*;
use burn::tensor::distributed::{ReduceOperation, all_reduce};

use crate::config::{DistributedEngine, TrainConfig};
use crate::distributed::Ranks;
use crate::error::{Result, RunError};

/// The autodiff devices the shards of a step run on: the CUDA devices of `engine =
/// "burn"` (none for the other engines, whose shards share the step's device). Refuses a
/// job Burn's collective cannot run: without the `cuda` feature, a model that would not
/// live on the first device, several MPI ranks, or a batch smaller than the device count.
pub fn shard_devices(train: &TrainConfig, device: &Device, ranks: &Ranks) -> Result<Vec<Device>> {
    if train.distributed.engine != DistributedEngine::Burn {
        return Ok(Vec::new());
    }
    let invalid = |message: String| RunError::Invalid(message);
    if ranks.size() > 1 {
        return Err(invalid(format!(
            "train.distributed.engine = \"burn\" is the GPUs of one process, but this is rank {} of an MPI job of {}: set engine = \"mpi\", or start one process",
            ranks.rank(),
            ranks.size()
        )));
    }
    let devices = vlia_core::device::cuda_devices(&train.distributed.devices)
        .map_err(|e| invalid(format!("train.distributed.engine = \"burn\": {e}")))?;
    if devices.first() != Some(&device.clone().inner()) {
        return Err(invalid(format!(
            "train.distributed.engine = \"burn\" keeps the model on the first of its devices ({:?}), but the training's device is {device:?}: run with --device cuda and list CUDA device 0 first",
            devices.first()
        )));
    }
    let smallest = crate::trainer::smallest_batch(train);
    if smallest < devices.len() {
        return Err(invalid(format!(
            "a batch of {smallest} cannot be shared by {} devices: raise train.batch_size (and train.grounding_batch_size) to at least {}, or list fewer train.distributed.devices",
            devices.len(),
            devices.len()
        )));
    }
    Ok(devices.into_iter().map(|d| d.autodiff()).collect())
}

struct AllReduce<'a> {
    /// One set of gradients per device, in the order of `devices`.
    shards: &'a mut [GradientsParams],
    devices: &'a [Device],
    sums: GradientsParams,
}

impl ModuleVisitor for AllReduce<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let grads: Vec<Option<Tensor<D>>> = self
            .shards
            .iter_mut()
            .map(|g| g.remove::<D>(param.id))
            .collect();
        let Some(shape) = grads.iter().flatten().next().map(|g| g.shape()) else {
            return;
        };
        // Submit every device's part before waiting on any: the collective completes
        // only once all devices have joined it.
        let pending: Vec<_> = grads
            .into_iter()
            .zip(self.devices)
            .map(|(grad, device)| {
                let grad = grad.unwrap_or_else(|| Tensor::zeros(shape.clone(), device));
                all_reduce(grad, ReduceOperation::Sum, self.devices.to_vec())
            })
            .collect();
        let mut reduced = pending.into_iter().map(|p| p.resolve());
        let first = reduced.next().expect("at least one device");
        // The other devices' copies are not needed: the optimiser steps on the first.
        reduced.for_each(drop);
        self.sums.register(param.id, first);
    }
}

/// The sum of `shards` (one per device of `devices`, the inner devices the gradients
/// are on) for `model`'s parameters, on the first device.
pub fn all_reduce_across_devices<M: Module>(
    model: &M,
    mut shards: Vec<GradientsParams>,
    devices: &[Device],
) -> GradientsParams {
    assert_eq!(
        shards.len(),
        devices.len(),
        "one set of gradients per device"
    );
    let mut visitor = AllReduce {
        shards: &mut shards,
        devices,
        sums: GradientsParams::new(),
    };
    model.visit(&mut visitor);
    visitor.sums
}
