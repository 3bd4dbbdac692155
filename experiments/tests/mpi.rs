//! Data parallelism across processes with MPI (`--features mpi`, OpenMPI's `mpirun` on
//! localhost): 2 ranks of 1 thread train what 1 process of 2 threads trains, bit for
//! bit; a 2-rank run stopped and resumed (with 2 ranks, or with 1 process) ends where
//! the uninterrupted run does; a killed rank ends the job and its last checkpoint
//! resumes; and the bad inputs of a job are refused by name.
#![cfg(feature = "mpi")]

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

mod common;

use common::data_parallel::{config, final_checkpoint, losses, max_difference, text};

fn vlia() -> &'static str {
    env!("CARGO_BIN_EXE_vlia")
}

/// `mpirun` on localhost, allowed to start more ranks than cores and to run as root (CI).
fn mpirun(ranks: usize) -> Command {
    let mut command = Command::new("mpirun");
    command
        .args(["--oversubscribe", "-np", &ranks.to_string()])
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1");
    command
}

fn train_args<'a>(config: &'a Path, threads: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec![vlia(), "train", "--config", config.to_str().unwrap()];
    args.extend(["--threads", threads]);
    args.extend_from_slice(extra);
    args
}

fn single(config: &Path, threads: &str, extra: &[&str]) -> Output {
    let args = train_args(config, threads, extra);
    Command::new(args[0]).args(&args[1..]).output().unwrap()
}

fn ranks(n: usize, config: &Path, extra: &[&str]) -> Output {
    mpirun(n)
        .args(train_args(config, "1", extra))
        .output()
        .unwrap()
}

/// Two shards' sums added by an all-reduce of two ranks are the same f32 additions
/// (`a + b`) as two threads' sums added in memory, so the runs are bit-identical, not
/// merely close (one thread, without shards, differs from both by rounding: ~3e-6 in
/// the losses, ~2e-5 in the weights after these 20 steps).
fn assert_same_losses(a: &[[f64; 3]], b: &[[f64; 3]]) {
    assert_eq!(a.len(), b.len());
    for (step, (x, y)) in a.iter().zip(b).enumerate() {
        assert_eq!(x, y, "step {step}");
    }
}

#[test]
fn two_ranks_train_what_two_threads_do_and_resume_with_any_rank_count() {
    let dir = common::fresh_dir("mpi-equivalence");
    let threads_run = config(&dir, "threads", "threads");
    let out = single(&threads_run, "2", &[]);
    assert!(out.status.success(), "{}", text(&out));

    let mpi_run = config(&dir, "mpi", "mpi");
    let out = ranks(2, &mpi_run, &[]);
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    assert!(log.contains("on 2 ranks x 1 threads"), "{log}");
    // One progress bar and one summary: rank 0's.
    assert_eq!(log.matches("trained 20 steps").count(), 1, "{log}");
    let (a, b) = (dir.join("threads"), dir.join("mpi"));
    assert_same_losses(&losses(&a), &losses(&b));
    let diff = max_difference(&final_checkpoint(&a), &final_checkpoint(&b));
    assert_eq!(diff, 0.0, "parameters differ by {diff}");

    // Stopped at step 12 (checkpoint 10), resumed with 2 ranks, and with 1 process of 2
    // threads: both end where the uninterrupted 2-rank run ends.
    for (name, resume_ranks) in [("resumed-2", 2), ("resumed-1", 1)] {
        let path = config(&dir, name, "mpi");
        let out = ranks(2, &path, &["--stop-after", "12"]);
        assert!(out.status.success(), "{}", text(&out));
        let out = if resume_ranks == 2 {
            ranks(2, &path, &["--resume"])
        } else {
            single(&path, "2", &["--resume"])
        };
        let log = text(&out);
        assert!(out.status.success(), "{log}");
        let run = dir.join(name);
        assert_same_losses(&losses(&run), &losses(&b));
        let diff = max_difference(&final_checkpoint(&run), &final_checkpoint(&b));
        assert_eq!(diff, 0.0, "{name}: parameters differ by {diff}");
    }
}

/// The PID of the vlia process that is rank `rank` of a job (from its environment).
fn rank_pid(rank: usize) -> Option<u32> {
    for entry in std::fs::read_dir("/proc").ok()? {
        let path = entry.ok()?.path();
        let Some(pid) = path.file_name()?.to_str()?.parse::<u32>().ok() else {
            continue;
        };
        let (Ok(cmdline), Ok(environ)) = (
            std::fs::read(path.join("cmdline")),
            std::fs::read(path.join("environ")),
        ) else {
            continue;
        };
        let is_vlia = cmdline.starts_with(vlia().as_bytes());
        let wanted = format!("OMPI_COMM_WORLD_RANK={rank}");
        if is_vlia
            && environ
                .split(|&b| b == 0)
                .any(|var| var == wanted.as_bytes())
        {
            return Some(pid);
        }
    }
    None
}

#[test]
fn a_killed_rank_ends_the_job_and_its_last_checkpoint_resumes() {
    let dir = common::fresh_dir("mpi-killed");
    let path = config(&dir, "killed", "mpi");
    let text_of = std::fs::read_to_string(&path).unwrap();
    // Long enough to be killed in the middle: a checkpoint every 5 of 2,000 steps.
    std::fs::write(&path, text_of.replace("steps = 11", "steps = 1991")).unwrap();
    let mut job = mpirun(2)
        .args(train_args(&path, "1", &[]))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let checkpoints = dir.join("killed/checkpoints");
    let has_checkpoint = || {
        std::fs::read_dir(&checkpoints).is_ok_and(|entries| {
            entries
                .flatten()
                .any(|e| e.file_name().to_string_lossy().ends_with(".safetensors"))
        })
    };
    let deadline = Instant::now() + Duration::from_secs(300);
    while !has_checkpoint() {
        assert!(Instant::now() < deadline, "no checkpoint within 300 s");
        assert!(job.try_wait().unwrap().is_none(), "the job ended early");
        std::thread::sleep(Duration::from_millis(200));
    }
    let pid = rank_pid(1).expect("rank 1's process");
    let killed = Command::new("kill")
        .args(["-KILL", &pid.to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let deadline = Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(status) = job.try_wait().unwrap() {
            break status;
        }
        if Instant::now() > deadline {
            let _ = job.kill();
            panic!("the job did not end within 60 s of a rank's death");
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    assert!(
        !status.success(),
        "the job exited 0 after a rank was killed"
    );
    // The checkpoint written last is whole: a single process resumes from it.
    let last = std::fs::read_dir(&checkpoints)
        .unwrap()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            name.strip_prefix("step_")?
                .strip_suffix(".safetensors")?
                .parse::<usize>()
                .ok()
        })
        .max()
        .unwrap();
    let stop = (last + 2).to_string();
    let out = single(&path, "1", &["--resume", "--stop-after", &stop]);
    assert!(out.status.success(), "{}", text(&out));
}

#[test]
fn bad_jobs_are_refused_by_name() {
    let dir = common::fresh_dir("mpi-bad");
    // `engine = "mpi"` without mpirun: a job of one rank, said, and trained.
    let path = config(&dir, "alone", "mpi");
    let out = single(&path, "1", &["--stop-after", "2"]);
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    assert!(log.contains("a job of one rank"), "{log}");

    // The threads engine under mpirun would train twice into one folder.
    let path = config(&dir, "threads", "threads");
    let out = ranks(2, &path, &["--stop-after", "2"]);
    assert!(!out.status.success());
    assert!(text(&out).contains("engine = \"mpi\""), "{}", text(&out));
    assert!(!dir.join("threads/metrics.jsonl").exists());

    // Two ranks with different configs (MPMD: one config per rank).
    let a = config(&dir, "a", "mpi");
    let b = dir.join("b.toml");
    let other = std::fs::read_to_string(&a)
        .unwrap()
        .replace("seed = 3", "seed = 4");
    std::fs::write(&b, other).unwrap();
    let out = mpirun(1)
        .args(train_args(&a, "1", &[]))
        .arg(":")
        .args(["-np", "1"])
        .args(train_args(&b, "1", &[]))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        text(&out).contains("rank(s) 1 were started with another config"),
        "{}",
        text(&out)
    );
    assert!(!dir.join("a/metrics.jsonl").exists());

    // A batch smaller than ranks x threads.
    let path = config(&dir, "small-batch", "mpi");
    let small = std::fs::read_to_string(&path)
        .unwrap()
        .replace("batch_size = 4", "batch_size = 3");
    std::fs::write(&path, small).unwrap();
    let out = mpirun(2)
        .args(train_args(&path, "2", &[]))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        text(&out).contains("cannot be shared by 2 ranks x 2 threads"),
        "{}",
        text(&out)
    );
}
