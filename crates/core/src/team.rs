//! A small team of worker threads that spin briefly between jobs, for the short parallel loops
//! (one LiDAR frame, one dynamics step) that rayon's sleeping workers serve badly.
//!
//! A whole 20k-ray frame takes about 0.6 ms and a 4096-env dynamics step about 80 us on one
//! core. Rayon parks an idle worker after a few microseconds, and waking it costs tens of
//! microseconds on a shared 2-core virtual machine, so two threads gave 1.13x on the dynamics
//! step and 1.6x on a frame.
//! Here the workers spin for [`SPIN`] after each job before they park, so back-to-back calls
//! (a benchmark loop, a training rollout's steps) find them awake. Each thread first claims the
//! tasks of its own contiguous share, then helps with the others' shares: the same thread
//! touches the same envs' state call after call (it stays in its core's cache), and a worker
//! that wakes late takes fewer tasks instead of making the caller wait for a fixed share.
//!
//! The calling thread always works too, and a call that finds the team busy (another thread's
//! job, or a job started from inside a job) simply runs all its tasks itself.

use std::any::Any;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, RwLock, TryLockError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long an idle worker spins before it parks. Spinning costs one core for this long after
/// each job: about 4 % of a core at a training rollout's 2-3 ms per step.
pub const SPIN: Duration = Duration::from_micros(100);

/// The unclaimed tasks next..end of one thread's share.
struct Share {
    next: AtomicUsize,
    end: usize,
}

/// One job: a call of `f` for every task of every share. The references are erased to
/// `'static`; [`Team::run`] keeps them alive until no worker can reach them (see there).
#[derive(Clone, Copy)]
struct Job {
    f: &'static (dyn Fn(usize) + Sync),
    shares: &'static [Share],
}

/// Claim and run tasks of `job`, those of share `own` first, until none is left. A panic is
/// caught and returned so that the caller can re-raise it after every thread has let go of
/// the job.
fn work(job: Job, own: usize) -> Option<Box<dyn Any + Send>> {
    catch_unwind(AssertUnwindSafe(|| {
        let n = job.shares.len();
        for share in (0..n).map(|i| &job.shares[(own + i) % n]) {
            loop {
                let k = share.next.fetch_add(1, Ordering::Relaxed);
                if k >= share.end {
                    break;
                }
                (job.f)(k);
            }
        }
    }))
    .err()
}

struct Shared {
    /// Bumped when a job is published; workers watch it.
    epoch: AtomicU64,
    /// The current job. Workers hold a read guard while they work on it, so the caller's
    /// write lock (which clears it) waits until every worker has let go.
    job: RwLock<Option<Job>>,
    /// The first panic of a worker during the current job.
    panic: Mutex<Option<Box<dyn Any + Send>>>,
    /// Number of parked workers (changed under `sleep`).
    sleepers: AtomicUsize,
    sleep: Mutex<()>,
    wake: Condvar,
    shutdown: AtomicBool,
}

impl Shared {
    /// A worker's life. It starts from epoch 0, not from the epoch it finds: a job published
    /// before the thread got going is still its job.
    fn worker_loop(&self, id: usize) {
        let mut seen = 0;
        loop {
            if !self.wait_for_epoch(&mut seen) {
                return;
            }
            let guard = self.job.read().unwrap_or_else(|e| e.into_inner());
            if let Some(job) = *guard
                && let Some(p) = work(job, id)
            {
                self.panic
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .get_or_insert(p);
            }
        }
    }

    /// Spin, then park, until the epoch moves past `seen` (true) or the team shuts down (false).
    fn wait_for_epoch(&self, seen: &mut u64) -> bool {
        let start = Instant::now();
        let mut spins = 0u32;
        loop {
            if self.shutdown.load(Ordering::Acquire) {
                return false;
            }
            let e = self.epoch.load(Ordering::Acquire);
            if e != *seen {
                *seen = e;
                return true;
            }
            spins = spins.wrapping_add(1);
            // Reading the clock costs about 20 ns: look at it every 64 spins.
            if spins.is_multiple_of(64) && start.elapsed() >= SPIN {
                break;
            }
            std::hint::spin_loop();
        }
        let mut g = self.sleep.lock().unwrap_or_else(|e| e.into_inner());
        self.sleepers.fetch_add(1, Ordering::SeqCst);
        // Checked after announcing the sleep (SeqCst on both sides): a publisher either sees
        // the sleeper and notifies, or its epoch bump is seen here.
        loop {
            if self.shutdown.load(Ordering::SeqCst) {
                self.sleepers.fetch_sub(1, Ordering::SeqCst);
                return false;
            }
            let e = self.epoch.load(Ordering::SeqCst);
            if e != *seen {
                *seen = e;
                self.sleepers.fetch_sub(1, Ordering::SeqCst);
                return true;
            }
            g = self.wake.wait(g).unwrap_or_else(|e| e.into_inner());
        }
    }

    fn notify_all(&self) {
        let _g = self.sleep.lock().unwrap_or_else(|e| e.into_inner());
        self.wake.notify_all();
    }
}

/// The calling thread plus `threads - 1` spinning workers.
pub struct Team {
    shared: Arc<Shared>,
    /// Held by the thread whose job is running; a second caller runs its tasks alone.
    caller: Mutex<()>,
    workers: Vec<JoinHandle<()>>,
}

impl Team {
    /// A team of `threads` threads in all (the caller counts as one). Errors if the operating
    /// system refuses a thread.
    pub fn new(threads: usize) -> std::io::Result<Self> {
        let shared = Arc::new(Shared {
            epoch: AtomicU64::new(0),
            job: RwLock::new(None),
            panic: Mutex::new(None),
            sleepers: AtomicUsize::new(0),
            sleep: Mutex::new(()),
            wake: Condvar::new(),
            shutdown: AtomicBool::new(false),
        });
        let mut team = Team {
            shared,
            caller: Mutex::new(()),
            workers: Vec::new(),
        };
        for i in 1..threads.max(1) {
            let s = Arc::clone(&team.shared);
            let handle = std::thread::Builder::new()
                .name(format!("asyncnav-team-{i}"))
                .spawn(move || s.worker_loop(i))?;
            team.workers.push(handle);
        }
        Ok(team)
    }

    /// Threads that work on a job, the caller included.
    pub fn threads(&self) -> usize {
        self.workers.len() + 1
    }

    /// Call `f(k)` once for every k in 0..tasks, on the calling thread and the workers; returns
    /// when all calls have returned. A panic in any call is re-raised here, after the others
    /// have finished.
    pub fn run(&self, tasks: usize, f: &(dyn Fn(usize) + Sync)) {
        let _turn = match self.caller.try_lock() {
            Ok(g) => Some(g),
            Err(TryLockError::Poisoned(e)) => Some(e.into_inner()),
            Err(TryLockError::WouldBlock) => None,
        };
        if _turn.is_none() || self.workers.is_empty() || tasks <= 1 {
            (0..tasks).for_each(f);
            return;
        }
        let threads = self.threads();
        let shares: Vec<Share> = (0..threads)
            .map(|i| Share {
                next: AtomicUsize::new(tasks * i / threads),
                end: tasks * (i + 1) / threads,
            })
            .collect();
        // SAFETY: the erased references are published in `shared.job` and removed under its
        // write lock below, which waits for every worker's read guard; workers touch the job
        // only under that guard, so no reference outlives this call (`f` and `shares` live on
        // this frame until it returns, panics included: the unwind is caught first).
        let job = unsafe {
            Job {
                f: std::mem::transmute::<&(dyn Fn(usize) + Sync), &'static (dyn Fn(usize) + Sync)>(
                    f,
                ),
                shares: std::mem::transmute::<&[Share], &'static [Share]>(&shares),
            }
        };
        let s = &self.shared;
        *s.job.write().unwrap_or_else(|e| e.into_inner()) = Some(job);
        s.epoch.fetch_add(1, Ordering::SeqCst);
        if s.sleepers.load(Ordering::SeqCst) > 0 {
            s.notify_all();
        }
        let own_panic = work(job, 0);
        *s.job.write().unwrap_or_else(|e| e.into_inner()) = None;
        let worker_panic = s.panic.lock().unwrap_or_else(|e| e.into_inner()).take();
        if let Some(p) = own_panic.or(worker_panic) {
            resume_unwind(p);
        }
    }
}

impl Drop for Team {
    fn drop(&mut self) {
        self.shared.shutdown.store(true, Ordering::SeqCst);
        self.shared.notify_all();
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}

/// Items handed out once each by task index: the `&mut` chunks of a [`Team::run`] job.
pub struct Claims<T>(Vec<Mutex<Option<T>>>);

impl<T> Claims<T> {
    pub fn new(items: impl IntoIterator<Item = T>) -> Self {
        Claims(items.into_iter().map(|t| Mutex::new(Some(t))).collect())
    }

    pub fn len(&self) -> usize {
        self.0.len()
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// Item `k`; panics if it was taken before (a task index runs once).
    pub fn take(&self, k: usize) -> T {
        self.0[k]
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .take()
            .expect("each task index is claimed once")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_task_runs_once_for_any_team_size() {
        for threads in [1, 2, 3, 5] {
            let team = Team::new(threads).unwrap();
            assert_eq!(team.threads(), threads);
            for tasks in [0, 1, 2, 7, 100, 1000] {
                let hits: Vec<AtomicUsize> = (0..tasks).map(|_| AtomicUsize::new(0)).collect();
                for _ in 0..20 {
                    team.run(tasks, &|k| {
                        hits[k].fetch_add(1, Ordering::Relaxed);
                    });
                }
                assert!(hits.iter().all(|h| h.load(Ordering::Relaxed) == 20));
            }
        }
    }

    #[test]
    fn a_new_team_works_together_on_its_first_job() {
        for _ in 0..20 {
            let team = Team::new(2).unwrap();
            let seen = Mutex::new(std::collections::HashSet::new());
            // Tasks wait for the other thread to join this job, for 5 s in all: on a loaded
            // machine a woken thread may take milliseconds to be scheduled, and a team whose
            // second thread stays out of its first job fails here.
            let deadline = std::time::Instant::now() + Duration::from_secs(5);
            team.run(64, &|_| {
                seen.lock()
                    .unwrap()
                    .insert(std::thread::current().name().map(str::to_owned));
                while seen.lock().unwrap().len() < 2 && std::time::Instant::now() < deadline {
                    std::thread::sleep(Duration::from_micros(100));
                }
            });
            assert_eq!(seen.lock().unwrap().len(), 2);
        }
    }

    #[test]
    fn parked_workers_wake_for_the_next_job() {
        let team = Team::new(2).unwrap();
        let seen = Mutex::new(std::collections::HashSet::new());
        for _ in 0..3 {
            std::thread::sleep(SPIN * 5);
            team.run(64, &|_| {
                std::thread::sleep(Duration::from_micros(200));
                seen.lock()
                    .unwrap()
                    .insert(std::thread::current().name().map(str::to_owned));
            });
        }
        // Both the caller and the worker took tasks after the worker had parked.
        assert_eq!(seen.lock().unwrap().len(), 2);
    }

    #[test]
    fn a_panic_reaches_the_caller_and_the_team_still_works() {
        let team = Team::new(2).unwrap();
        let r = catch_unwind(AssertUnwindSafe(|| {
            team.run(100, &|k| assert!(k != 57, "task 57"));
        }));
        assert!(r.is_err());
        let count = AtomicUsize::new(0);
        team.run(100, &|_| {
            count.fetch_add(1, Ordering::Relaxed);
        });
        assert_eq!(count.load(Ordering::Relaxed), 100);
    }

    #[test]
    fn nested_and_concurrent_jobs_run_on_their_callers() {
        let team = Arc::new(Team::new(2).unwrap());
        let total = AtomicUsize::new(0);
        team.run(8, &|_| {
            team.run(8, &|_| {
                total.fetch_add(1, Ordering::Relaxed);
            });
        });
        assert_eq!(total.load(Ordering::Relaxed), 64);
        let handles: Vec<_> = (0..4)
            .map(|_| {
                let t = Arc::clone(&team);
                std::thread::spawn(move || {
                    let c = AtomicUsize::new(0);
                    for _ in 0..50 {
                        t.run(33, &|_| {
                            c.fetch_add(1, Ordering::Relaxed);
                        });
                    }
                    c.load(Ordering::Relaxed)
                })
            })
            .collect();
        for h in handles {
            assert_eq!(h.join().unwrap(), 50 * 33);
        }
    }

    #[test]
    fn claims_hand_each_item_out_once() {
        let claims = Claims::new(vec![1, 2, 3]);
        assert_eq!(claims.len(), 3);
        assert_eq!(claims.take(1), 2);
        assert!(catch_unwind(AssertUnwindSafe(|| claims.take(1))).is_err());
    }
}
