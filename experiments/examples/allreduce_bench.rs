//! What summing a step's gradients over MPI ranks costs: the all-reduce of one step's
//! gradient values for the `tiny`, `small` and PaliGemma-3B + pi0-expert models, in
//! buckets of `[train.distributed] bucket_mib` (16 MiB by default), as the trainer does
//! it. Run it under mpirun on the ranks to measure (one machine: loopback / shared
//! memory; several: the network between them):
//!
//! ```sh
//! cargo build --release --workspace --features experiments/mpi --examples
//! mpirun -np 2 target/release/examples/allreduce_bench [BUCKET_MIB]
//! ```
//!
//! The model sizes are counted on lazily built models (nothing allocated); the 3B
//! model's 13 GB of gradients are sent as that many buckets of one reused buffer.

use std::time::Instant;

use burn::module::Module;
use burn::prelude::Device;
use vlia_backbones::PaliGemmaConfig;
use vlia_heads::flow_expert::FlowExpertConfig;
use vlia_heads::vlia::VliaConfig;
use vlia_train::config::DistributedConfig;

const HORIZON: usize = 16;

fn parameters(preset: &str) -> usize {
    let (vlm, expert) = match preset {
        "tiny" => (
            PaliGemmaConfig::tiny(257),
            FlowExpertConfig::tiny(HORIZON, 2),
        ),
        "small" => (
            PaliGemmaConfig::small(257),
            FlowExpertConfig::small(HORIZON, 2),
        ),
        _ => (
            PaliGemmaConfig::paligemma_3b_224(),
            FlowExpertConfig::gemma_300m(HORIZON, 2),
        ),
    };
    VliaConfig::new(vlm, expert, 2, 32, 12)
        .init(&Device::flex())
        .expect("the preset's model builds")
        .num_params()
}

fn main() -> Result<(), String> {
    let mut distributed = DistributedConfig::default();
    if let Some(arg) = std::env::args().nth(1) {
        distributed.bucket_mib = arg
            .parse()
            .map_err(|_| format!("BUCKET_MIB `{arg}`: give a number of MiB"))?;
    }
    let (bucket_mib, bucket_len) = (distributed.bucket_mib, distributed.bucket_len());
    let (_job, ranks) = vlia_train::mpi_collective::start().map_err(|e| e.to_string())?;
    let Some(collective) = ranks.collective() else {
        return Err("run it under mpirun with at least 2 ranks: mpirun -np 2 ...".into());
    };
    let mut buffer = vec![1.0f32; bucket_len];
    if ranks.is_root() {
        println!(
            "all-reduce (sum) over {} ranks, buckets of {bucket_mib} MiB",
            ranks.size()
        );
        println!(
            "| model | gradient values | MiB | ms per step (median of runs) | GB/s per rank |"
        );
        println!("|---|---|---|---|---|");
    }
    for preset in ["tiny", "small", "paligemma-3b-224"] {
        let values = parameters(preset);
        let runs = if values > 100_000_000 { 1 } else { 20 };
        let mut times = Vec::with_capacity(runs);
        // One untimed step first: connections and buffers are set up on first use.
        for run in 0..=runs {
            let started = Instant::now();
            let mut left = values;
            while left > 0 {
                let len = left.min(bucket_len);
                collective.sum_f32(&mut buffer[..len]);
                left -= len;
            }
            if run > 0 {
                times.push(started.elapsed().as_secs_f64());
            }
        }
        times.sort_by(f64::total_cmp);
        let median = times[times.len() / 2];
        if ranks.is_root() {
            let mib = values as f64 * 4.0 / (1024.0 * 1024.0);
            println!(
                "| {preset} | {values} | {mib:.1} | {:.2} | {:.2} |",
                1e3 * median,
                values as f64 * 4.0 / median / 1e9
            );
        }
    }
    Ok(())
}
