//! One training step's losses and gradients on several threads of one process: the batch
//! is cut into contiguous shards, each thread runs a fork of the model on its shard, and
//! the gradients are added before clipping and the optimiser step, so that clipping sees
//! the whole batch's gradient and there is still one model, one EMA and one checkpoint.
//!
//! The random draws of the loss (intention dropout, flow noise and times) are drawn for
//! the whole batch from the step's generator and then split, and each shard's losses are
//! weighted by its share of the counted elements (`LossShare`), so the shards add up to
//! the whole batch's losses: the thread count changes floating-point summation order
//! only. One thread takes exactly the single-threaded path (bit-identical to a build
//! without this module).
//!
//! Threads of one process rather than Burn's collective operations: on one CPU the
//! replicas share the weights' memory (a fork only detaches the autodiff leaves) and the
//! reduction is an addition of tensors in memory, which needs no communication layer.
//! Across processes (`distributed`), the batch is cut into `ranks x threads` shards the
//! same way, each rank takes its `threads` consecutive shards, and the ranks' sums are
//! added by an all-reduce: 2 ranks of 1 thread compute what 1 process of 2 threads does.
//! Across the GPUs of one process (`device_allreduce`), each shard runs on a device of
//! its own and the shards' gradients are summed by Burn's collective.

use std::ops::Range;

use burn::optim::GradientsParams;
use burn::prelude::*;
use rand::rngs::StdRng;
use vlia_core::grad_sum::add_gradients;
use vlia_core::{Batch, UNIFIED_DIM};
use vlia_heads::vlia::{LossDraws, LossShare, Vlia, VliaLoss, VliaSettings};

use crate::RunSetup;
use crate::device_allreduce::all_reduce_across_devices;
use crate::distributed::Ranks;
use crate::error::{Result, RunError};
use crate::grad_allreduce::all_reduce_gradients;

/// A step's loss values (the whole batch's).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepLoss {
    pub total: f32,
    pub action: f32,
    pub intent: f32,
}

impl StepLoss {
    fn of(loss: &VliaLoss) -> Self {
        StepLoss {
            total: loss.total.clone().into_scalar::<f32>(),
            action: loss.action.clone().into_scalar::<f32>(),
            intent: loss.intent.clone().into_scalar::<f32>(),
        }
    }

    pub fn is_finite(&self) -> bool {
        self.total.is_finite() && self.action.is_finite() && self.intent.is_finite()
    }
}

/// `size` samples cut into at most `workers` contiguous, non-empty shards whose sizes
/// differ by at most one.
pub fn shards(size: usize, workers: usize) -> Vec<Range<usize>> {
    let n = workers.clamp(1, size.max(1));
    let (base, extra) = (size / n, size % n);
    let mut start = 0;
    (0..n)
        .map(|i| {
            let len = base + usize::from(i < extra);
            let range = start..start + len;
            start += len;
            range
        })
        .filter(|r| !r.is_empty())
        .collect()
}

/// The gradients of `loss` for `model`'s parameters; a loss that no trained weight
/// reaches (every part the step touches is frozen) is an error, not Burn's panic.
fn gradients(loss: &Tensor<1>, model: &Vlia) -> Result<GradientsParams> {
    if !loss.is_tracked() {
        return Err(RunError::Invalid(
            "no weight this step reaches trains (every part it uses is frozen): check train.frozen_backbone_steps and [train.lora]".into(),
        ));
    }
    Ok(GradientsParams::from_grads(loss.backward(), model))
}

/// How a step is computed: threads of this process, and the ranks of a job.
#[derive(Clone, Copy, Debug)]
pub struct Split<'a> {
    pub threads: usize,
    pub ranks: &'a Ranks,
    /// Gradient values per all-reduce call.
    pub bucket_len: usize,
    /// The autodiff devices of `engine = "burn"`, one shard each (empty: every shard on
    /// the step's device).
    pub devices: &'a [Device],
}

/// The losses and gradients of `model` (on the autodiff `device`) on the whole of
/// `batch`: this rank computes its share of the batch's `ranks x threads` shards on
/// `threads` threads, and the ranks' sums are added with an all-reduce.
pub fn loss_and_gradients(
    setup: &RunSetup,
    model: &Vlia,
    batch: &Batch,
    settings: &VliaSettings,
    rng: &mut StdRng,
    split: Split<'_>,
    device: &Device,
) -> Result<(StepLoss, GradientsParams)> {
    let (world, threads) = (split.ranks.size(), split.threads.max(1));
    let threads = if split.devices.is_empty() {
        threads
    } else {
        split.devices.len()
    };
    let all = shards(batch.size, world * threads);
    if world == 1 && all.len() <= 1 && split.devices.len() <= 1 {
        let inputs = setup.builder.inputs(batch, device)?;
        let targets = setup.builder.targets(batch, device)?;
        let loss = model.loss(&inputs, &targets, settings, rng);
        let values = StepLoss::of(&loss);
        let grads = gradients(&loss.total, model)?;
        return Ok((values, grads));
    }
    let draws = LossDraws::draw(
        rng,
        batch.size,
        batch.horizon * UNIFIED_DIM,
        settings.intention_dropout,
    );
    let labelled = setup.builder.head.tokens_per_intention() > 0;
    let counts = |b: &Batch| {
        let action: f64 = b.action_loss_mask.iter().map(|&v| f64::from(v)).sum();
        let intent = if labelled {
            b.gaze_mask.iter().filter(|&&v| v > 0.5).count() as f64
        } else {
            0.0
        };
        (action, intent)
    };
    let (batch_action, batch_intent) = counts(batch);
    let rank = split.ranks.rank();
    let ranges: Vec<Range<usize>> = all.into_iter().skip(rank * threads).take(threads).collect();
    if ranges.is_empty() {
        return Err(RunError::Invalid(format!(
            "rank {rank} has no sample of the batch of {}: the batch size must be at least ranks x threads ({world} x {threads})",
            batch.size
        )));
    }
    if !split.devices.is_empty() && ranges.len() != split.devices.len() {
        return Err(RunError::Invalid(format!(
            "{} samples for {} devices: every device needs a shard of each batch",
            batch.size,
            split.devices.len()
        )));
    }
    let mut work = Vec::with_capacity(ranges.len());
    for (i, range) in ranges.iter().enumerate() {
        let shard = batch.rows(range.clone())?;
        let (action, intent) = counts(&shard);
        let share = LossShare::of(action, batch_action, intent, batch_intent);
        let device = split.devices.get(i).unwrap_or(device);
        // A fork has fresh autodiff leaves (so each thread records its own graph) over
        // the same weights (copied to its device), and the same parameter ids.
        let replica = model.fork_for_loss(settings, device);
        work.push((shard, draws.rows(range.clone()), share, replica, device));
    }
    let results: Vec<Result<(StepLoss, GradientsParams)>> = std::thread::scope(|scope| {
        let handles: Vec<_> = work
            .into_iter()
            .map(|(shard, draws, share, replica, device)| {
                scope.spawn(move || -> Result<(StepLoss, GradientsParams)> {
                    let inputs = setup.builder.inputs(&shard, device)?;
                    let targets = setup.builder.targets(&shard, device)?;
                    let loss = replica.loss_with(&inputs, &targets, settings, &draws, share);
                    let values = StepLoss::of(&loss);
                    let grads = gradients(&loss.total, &replica)?;
                    Ok((values, grads))
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join().unwrap_or_else(|_| {
                    Err(RunError::Invalid(
                        "a data-parallel training thread panicked".into(),
                    ))
                })
            })
            .collect()
    });
    let mut values: Option<StepLoss> = None;
    let mut shard_grads = Vec::with_capacity(results.len());
    for result in results {
        let (shard, grads) = result?;
        values = Some(match values {
            None => shard,
            Some(sum) => StepLoss {
                total: sum.total + shard.total,
                action: sum.action + shard.action,
                intent: sum.intent + shard.intent,
            },
        });
        shard_grads.push(grads);
    }
    let mut values =
        values.ok_or_else(|| RunError::Invalid("an empty batch has no loss".into()))?;
    let mut grads = if split.devices.is_empty() {
        let mut shard_grads = shard_grads.into_iter();
        let mut sum = shard_grads.next().expect("one set of gradients per loss");
        for grads in shard_grads {
            add_gradients(model, &mut sum, grads);
        }
        sum
    } else {
        let inner: Vec<Device> = split.devices.iter().map(|d| d.clone().inner()).collect();
        all_reduce_across_devices(model, shard_grads, &inner)
    };
    if let Some(collective) = split.ranks.collective() {
        all_reduce_gradients(model, &mut grads, collective, split.bucket_len);
        let mut sums = [values.total, values.action, values.intent];
        collective.sum_f32(&mut sums);
        values = StepLoss {
            total: sums[0],
            action: sums[1],
            intent: sums[2],
        };
    }
    Ok((values, grads))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_the_batch_evenly() {
        assert_eq!(shards(32, 2), vec![0..16, 16..32]);
        assert_eq!(shards(7, 3), vec![0..3, 3..5, 5..7]);
        assert_eq!(shards(2, 8), vec![0..1, 1..2]);
        assert_eq!(shards(5, 1), vec![0..5]);
        assert_eq!(shards(5, 0), vec![0..5]);
    }
}
