//! `vlia train`: one training run of a config (pre-training and/or post-training), in
//! one process or as the ranks of an MPI job (`[train.distributed] engine = "mpi"`).

use std::path::Path;

use vlia_core::{DeviceChoice, Registry};
use vlia_train::ProgressOutput;
use vlia_train::config::DistributedEngine;
use vlia_train::distributed::Ranks;
use vlia_train::{TrainOptions, train};

pub fn run(
    registry: &Registry,
    config_path: &Path,
    resume: bool,
    stop_after: Option<usize>,
    device: DeviceChoice,
    threads: Option<usize>,
) -> Result<(), String> {
    let threads = super::thread_count(threads, 1)?;
    let (config, setup) = super::load_run(registry, config_path)?;
    let (_job, ranks) = start_ranks(config.train.distributed.engine)?;
    let root = ranks.is_root();
    // One progress bar and one set of messages: rank 0's.
    let progress = if root {
        ProgressOutput::Terminal
    } else {
        ProgressOutput::Hidden
    };
    let out_dir = config.run.output_dir.join(&config.run.name);
    let outcome = train(
        &setup,
        &TrainOptions {
            out_dir: out_dir.clone(),
            resume,
            stop_after,
            device: device.device().map_err(|e| e.to_string())?,
            progress: progress.clone(),
            threads,
            on_checkpoint: vlia_eval::figures::loss_curve_refresh(progress),
            ranks: ranks.clone(),
        },
    );
    let outcome = match (outcome, ranks.collective()) {
        (Ok(outcome), _) => outcome,
        (Err(e), None) => return Err(e.to_string()),
        // The other ranks would wait for this one in their next all-reduce: end the job.
        (Err(e), Some(collective)) => {
            eprintln!("error: rank {} of {}: {e}", ranks.rank(), ranks.size());
            collective.abort(1)
        }
    };
    if !root {
        return Ok(());
    }
    vlia_eval::figures::draw_run_loss_curve(&out_dir).map_err(|e| e.to_string())?;
    println!(
        "trained {} steps in {:.1} s{}; checkpoint {}; metrics {}; loss curve {}",
        outcome.steps_done,
        outcome.train_seconds,
        match (config.train.distributed.engine, ranks.size()) {
            (DistributedEngine::Burn, _) if config.train.distributed.devices.is_empty() =>
                " on every CUDA device".to_string(),
            (DistributedEngine::Burn, _) =>
                format!(" on CUDA devices {:?}", config.train.distributed.devices),
            (_, 1) => String::new(),
            (_, size) => format!(" on {size} ranks x {threads} threads"),
        },
        outcome.checkpoint.display(),
        out_dir.join("metrics.jsonl").display(),
        out_dir.join("loss_curve.png").display()
    );
    Ok(())
}

/// The ranks a training runs on, and the MPI job to keep alive while it does.
fn start_ranks(engine: DistributedEngine) -> Result<(Option<MpiJob>, Ranks), String> {
    match engine {
        DistributedEngine::Threads | DistributedEngine::Burn => {
            if let Some(size) = launcher_world_size().filter(|&n| n > 1) {
                return Err(format!(
                    "started by mpirun as one of {size} ranks, but train.distributed.engine is {:?}: every rank would train on its own; set [train.distributed] engine = \"mpi\"",
                    engine.as_str()
                ));
            }
            Ok((None, Ranks::single()))
        }
        DistributedEngine::Mpi => start_mpi(),
    }
}

/// The world size an MPI launcher gave this process (OpenMPI's, or the PMI variable
/// MPICH and Slurm set), if it was started by one.
fn launcher_world_size() -> Option<usize> {
    ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE"]
        .iter()
        .find_map(|name| std::env::var(name).ok()?.parse().ok())
}

#[cfg(feature = "mpi")]
type MpiJob = vlia_train::mpi_collective::MpiJob;
#[cfg(not(feature = "mpi"))]
type MpiJob = ();

#[cfg(feature = "mpi")]
fn start_mpi() -> Result<(Option<MpiJob>, Ranks), String> {
    let (job, ranks) = vlia_train::mpi_collective::start().map_err(|e| e.to_string())?;
    if ranks.size() == 1 && ranks.is_root() {
        eprintln!(
            "train.distributed.engine = \"mpi\" in a job of one rank (not started by mpirun): training as one process"
        );
    }
    Ok((Some(job), ranks))
}

#[cfg(not(feature = "mpi"))]
fn start_mpi() -> Result<(Option<MpiJob>, Ranks), String> {
    Err("train.distributed.engine = \"mpi\" needs a build with the `mpi` feature: cargo build --release -p experiments --features mpi (it links OpenMPI: apt-get install libopenmpi-dev openmpi-bin libclang-dev)".into())
}
