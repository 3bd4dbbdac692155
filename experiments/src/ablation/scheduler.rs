//! Runs the tasks of an ablation (pre-trainings, post-trainings, evaluations) on `jobs`
//! worker threads as soon as the tasks they depend on are done, rather than stage by
//! stage: a post-training without pre-training does not wait for the longest
//! pre-training, and an evaluation starts when its own training ends. Every task depends
//! only on its own config, seed and the outputs it is given, so the results do not
//! depend on `jobs` or on the order in which tasks run.

use std::sync::{Condvar, Mutex};

use vlia_train::error::{Result, RunError};

/// Where a task stands.
enum Slot<T> {
    Waiting,
    Running,
    Done(T),
    Failed,
}

struct State<T> {
    slots: Vec<Slot<T>>,
    /// The first error by task index; set once a task fails, so no new task starts.
    error: Option<(usize, RunError)>,
}

impl<T: Clone> State<T> {
    /// The first waiting task (in index order) whose dependencies are all done, with
    /// copies of their outputs.
    fn take_ready(&mut self, after: &[Vec<usize>]) -> Option<(usize, Vec<T>)> {
        let ready = (0..self.slots.len()).find(|&i| {
            matches!(self.slots[i], Slot::Waiting)
                && after[i]
                    .iter()
                    .all(|&d| matches!(self.slots[d], Slot::Done(_)))
        })?;
        let inputs = after[ready]
            .iter()
            .map(|&d| match &self.slots[d] {
                Slot::Done(output) => output.clone(),
                _ => unreachable!("checked above"),
            })
            .collect();
        self.slots[ready] = Slot::Running;
        Some((ready, inputs))
    }

    fn any_running(&self) -> bool {
        self.slots.iter().any(|s| matches!(s, Slot::Running))
    }

    fn any_waiting(&self) -> bool {
        self.slots.iter().any(|s| matches!(s, Slot::Waiting))
    }
}

/// Runs task `i` as `work(i, outputs of after[i])` once every task in `after[i]` is done,
/// on up to `jobs` threads; tasks that are ready at the same time start in index order.
/// Returns the outputs in index order, or the error of the failed task with the lowest
/// index (tasks already running when one fails still finish; no new task starts).
pub fn run_tasks<T: Clone + Send>(
    after: &[Vec<usize>],
    jobs: usize,
    work: &(dyn Fn(usize, Vec<T>) -> Result<T> + Sync),
) -> Result<Vec<T>> {
    let n = after.len();
    if let Some((i, d)) = after
        .iter()
        .enumerate()
        .find_map(|(i, deps)| deps.iter().find(|&&d| d >= n || d == i).map(|&d| (i, d)))
    {
        return Err(RunError::Invalid(format!(
            "task {i} depends on task {d}, which is itself or does not exist ({n} tasks)"
        )));
    }
    let state = Mutex::new(State {
        slots: (0..n).map(|_| Slot::Waiting).collect(),
        error: None,
    });
    let changed = Condvar::new();
    let lock = || state.lock().unwrap_or_else(|p| p.into_inner());
    std::thread::scope(|scope| {
        for _ in 0..jobs.clamp(1, n.max(1)) {
            scope.spawn(|| {
                loop {
                    let mut s = lock();
                    let (i, inputs) = loop {
                        if s.error.is_some() || !s.any_waiting() {
                            return;
                        }
                        if let Some(task) = s.take_ready(after) {
                            break task;
                        }
                        if !s.any_running() {
                            // Waiting tasks, none ready, nothing that could make one ready.
                            s.error = Some((
                                n,
                                RunError::Invalid(
                                    "the ablation's tasks depend on each other in a cycle".into(),
                                ),
                            ));
                            changed.notify_all();
                            return;
                        }
                        s = changed.wait(s).unwrap_or_else(|p| p.into_inner());
                    };
                    drop(s);
                    let result = work(i, inputs);
                    let mut s = lock();
                    match result {
                        Ok(output) => s.slots[i] = Slot::Done(output),
                        Err(e) => {
                            s.slots[i] = Slot::Failed;
                            if s.error.as_ref().is_none_or(|(first, _)| i < *first) {
                                s.error = Some((i, e));
                            }
                        }
                    }
                    changed.notify_all();
                }
            });
        }
    });
    let state = state.into_inner().unwrap_or_else(|p| p.into_inner());
    if let Some((_, e)) = state.error {
        return Err(e);
    }
    state
        .slots
        .into_iter()
        .map(|slot| match slot {
            Slot::Done(output) => Ok(output),
            _ => Err(RunError::Invalid(
                "a task did not run because another one failed".into(),
            )),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::time::Duration;

    use super::*;

    #[test]
    fn tasks_get_their_dependencies_outputs_and_results_keep_index_order() {
        // 0 and 1 are roots; 2 needs 0; 3 needs 1 and 2.
        let after = vec![vec![], vec![], vec![0], vec![1, 2]];
        for jobs in [1, 2, 4] {
            let out = run_tasks(&after, jobs, &|i, inputs: Vec<u64>| {
                Ok(10 * i as u64 + inputs.iter().sum::<u64>())
            })
            .unwrap();
            assert_eq!(out, vec![0, 10, 20, 30 + 10 + 20], "jobs {jobs}");
        }
    }

    #[test]
    fn a_task_without_dependencies_does_not_wait_for_a_long_one() {
        // Task 0 is long; task 1 is ready at once and must run while 0 still does.
        let after = vec![vec![], vec![], vec![0]];
        let running_with_zero = AtomicUsize::new(0);
        let zero_running = AtomicUsize::new(0);
        run_tasks(&after, 2, &|i, _: Vec<()>| {
            if i == 0 {
                zero_running.store(1, Ordering::SeqCst);
                std::thread::sleep(Duration::from_millis(200));
                zero_running.store(0, Ordering::SeqCst);
            } else if i == 1 {
                std::thread::sleep(Duration::from_millis(20));
                running_with_zero.store(zero_running.load(Ordering::SeqCst), Ordering::SeqCst);
            }
            Ok(())
        })
        .unwrap();
        assert_eq!(running_with_zero.load(Ordering::SeqCst), 1);
    }

    #[test]
    fn the_first_failure_is_returned_and_its_dependants_never_run() {
        let after = vec![vec![], vec![0], vec![]];
        let ran = Mutex::new(Vec::new());
        let err = run_tasks(&after, 1, &|i, _: Vec<()>| {
            ran.lock().unwrap().push(i);
            if i == 0 {
                Err(RunError::Invalid("task 0 broke".into()))
            } else {
                Ok(())
            }
        })
        .unwrap_err();
        assert!(err.to_string().contains("task 0 broke"));
        assert_eq!(*ran.lock().unwrap(), vec![0]);
    }

    #[test]
    fn bad_dependencies_are_refused() {
        let work = |_: usize, _: Vec<()>| Ok(());
        for after in [vec![vec![1]], vec![vec![0]]] {
            assert!(run_tasks(&after, 2, &work).is_err());
        }
        let cycle = vec![vec![1], vec![0]];
        let err = run_tasks(&cycle, 2, &work).unwrap_err();
        assert!(err.to_string().contains("cycle"), "{err}");
    }
}
