//! Training batches drawn on a second thread, ahead of the model.
//!
//! Rendering, augmenting and normalising a batch took about 12% of a `tiny` training
//! step on one core (perf, the lab notebook, 2026-12-15). A worker thread overlaps that with
//! the model's step. Each batch is drawn from its step's own generator (`step_rng`),
//! which travels to the trainer with the batch, so the flow noise and dropout draws
//! continue the same stream: a run is bit-identical to drawing batches inline.

use std::ops::Range;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use crate::config::TrainConfig;
use rand::rngs::StdRng;
use vlia_core::Batch;

use crate::batches::TrainingData;
use crate::error::{Result, RunError};
use crate::phase::{batch_size, phase_of};
use crate::step_rng::step_rng;

/// Batches the worker may have ready before the trainer takes them.
const LOOK_AHEAD: usize = 2;

/// One step's batch and the generator it was drawn from, positioned after the batch.
pub struct PreparedBatch {
    pub step: usize,
    pub batch: Batch,
    pub rng: StdRng,
}

type Message = Result<PreparedBatch>;

/// The worker thread and the end of its channel.
pub struct BatchPrefetcher {
    receiver: Option<Receiver<Message>>,
    worker: Option<JoinHandle<()>>,
}

impl BatchPrefetcher {
    /// Starts drawing the batches of `steps` of a run seeded with `seed`.
    pub fn spawn(
        data: TrainingData,
        train: TrainConfig,
        seed: u64,
        steps: Range<usize>,
    ) -> Result<Self> {
        let (sender, receiver) = sync_channel(LOOK_AHEAD);
        let worker = std::thread::Builder::new()
            .name("vlia-batches".into())
            .spawn(move || draw_batches(data, &train, seed, steps, &sender))
            .map_err(|e| RunError::Invalid(format!("cannot start the batch thread: {e}")))?;
        Ok(BatchPrefetcher {
            receiver: Some(receiver),
            worker: Some(worker),
        })
    }

    /// The batch of `step`; steps are taken in order.
    pub fn next(&mut self, step: usize) -> Result<PreparedBatch> {
        let received = self.receiver.as_ref().and_then(|r| r.recv().ok());
        match received {
            Some(Ok(prepared)) if prepared.step == step => Ok(prepared),
            Some(Ok(prepared)) => Err(RunError::Invalid(format!(
                "internal error: the batch thread drew step {} where step {step} was due",
                prepared.step
            ))),
            Some(Err(e)) => Err(e),
            None => Err(self.stopped()),
        }
    }

    /// Why the worker stopped without sending: its panic, if it panicked.
    fn stopped(&mut self) -> RunError {
        let panic = self.worker.take().and_then(|w| w.join().err());
        let reason = panic
            .as_ref()
            .and_then(|p| {
                p.downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
            })
            .unwrap_or_else(|| "it ended early".into());
        RunError::Invalid(format!("the batch thread stopped: {reason}"))
    }
}

impl Drop for BatchPrefetcher {
    fn drop(&mut self) {
        // Closing the channel first unblocks a worker waiting to send.
        drop(self.receiver.take());
        if let Some(worker) = self.worker.take() {
            let _ = worker.join();
        }
    }
}

fn draw_batches(
    mut data: TrainingData,
    train: &TrainConfig,
    seed: u64,
    steps: Range<usize>,
    sender: &SyncSender<Message>,
) {
    for step in steps {
        let message = match phase_of(train, step) {
            Some(at) => {
                let mut rng = step_rng(seed, step);
                data.batch(at.phase, batch_size(train, at.phase), &mut rng)
                    .map(|batch| PreparedBatch { step, batch, rng })
            }
            None => Err(RunError::Invalid(format!(
                "internal error: step {step} is past the end of training"
            ))),
        };
        let failed = message.is_err();
        // A closed channel means the trainer stopped: nothing left to do.
        if sender.send(message).is_err() || failed {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dropped_prefetcher_stops_its_worker_even_while_it_waits_to_send() {
        // No TrainingData is needed to test the channel's shutdown: a worker that only
        // sends errors behaves like one blocked on a full channel.
        let (sender, receiver) = sync_channel::<Message>(1);
        let worker = std::thread::spawn(move || {
            for _ in 0..100 {
                if sender.send(Err(RunError::Invalid("x".into()))).is_err() {
                    return;
                }
            }
        });
        let prefetcher = BatchPrefetcher {
            receiver: Some(receiver),
            worker: Some(worker),
        };
        drop(prefetcher); // would hang if the worker were not released
    }
}
