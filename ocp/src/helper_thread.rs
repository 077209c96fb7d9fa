//! A persistent helper thread: while the calling thread runs its share of a job, the helper runs
//! the other share. Used by the split evaluation of [`crate::transcription::Transcription::evaluate`]
//! (one hand-over per evaluation) and by the structured interior point (several per iteration).
//!
//! Why not rayon: a `join` from outside a rayon pool pushes onto the pool's injector queue, which
//! allocates a block every few dozen pushes, and both users promise not to allocate. This thread is
//! started once per owner and parks on a condition variable between jobs, so a hand-over costs two
//! futex calls and no allocation. With a spin window ([`HelperThread::start_spinning`]) the helper
//! first polls for the next job for that long, and the caller polls for the helper's end: a hand-over
//! between closely spaced jobs then costs no system call (about a microsecond instead of 20-100).
use std::any::Any;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

type Job = dyn FnMut() + Send;

/// A job with its lifetime erased. [`HelperThread::run`] does not return before the job has finished
/// (also when the caller's own share panics), so the borrow it stands for outlives every use.
struct JobPtr(*mut Job);

// SAFETY: the pointee is `Send`; the pointer is dereferenced only while `run` keeps it alive.
unsafe impl Send for JobPtr {}

/// An array shared by the two threads of a split job (the helper's share and the caller's). Each
/// thread reads and writes only entries the other one does not touch while the job runs (the users
/// check this when they plan the split), and creates `&mut` slices only of ranges no other access
/// covers; [`HelperThread::run`] returns only after both shares, so the borrow the array came from
/// outlives every access.
#[derive(Clone, Copy)]
pub(crate) struct SharedSlice(*mut f64, usize);

// SAFETY: see the type's invariant; the pointer is only used while the borrow it came from is held.
unsafe impl Send for SharedSlice {}
unsafe impl Sync for SharedSlice {}

impl SharedSlice {
    pub(crate) fn new(v: &mut [f64]) -> Self {
        Self(v.as_mut_ptr(), v.len())
    }
    /// # Safety
    /// `at..at + len` lies in the array and no other live reference or access covers it.
    #[allow(clippy::mut_from_ref)]
    pub(crate) unsafe fn slice(&self, at: usize, len: usize) -> &mut [f64] {
        assert!(at + len <= self.1);
        // SAFETY: in bounds (checked), unaliased by the caller's contract.
        unsafe { std::slice::from_raw_parts_mut(self.0.add(at), len) }
    }
    pub(crate) fn get(&self, i: usize) -> f64 {
        assert!(i < self.1);
        // SAFETY: in bounds; no `&mut` to entry `i` is live (type invariant).
        unsafe { self.0.add(i).read() }
    }
    pub(crate) fn set(&self, i: usize, v: f64) {
        assert!(i < self.1);
        // SAFETY: as in `get`.
        unsafe { self.0.add(i).write(v) }
    }
}

#[derive(Default)]
struct State {
    job: Option<JobPtr>,
    busy: bool,
    panic: Option<Box<dyn Any + Send>>,
    quit: bool,
}

#[derive(Default)]
struct Shared {
    state: Mutex<State>,
    cv: Condvar,
    /// Mirrors `state.job.is_some()` (set by the caller after the job, cleared by the helper when it
    /// takes it), for the helper's polling.
    pending: AtomicBool,
    /// Mirrors `state.busy`, for the caller's polling.
    busy: AtomicBool,
    /// How long either side polls before it waits on the condition variable.
    spin: Duration,
    /// Set by [`HelperThread::rest`]: the helper stops polling and parks.
    rest: AtomicBool,
}

/// Polls `ready` for up to `spin`, or until `rest` is set; true once `ready` holds.
fn poll(ready: &AtomicBool, rest: &AtomicBool, spin: Duration) -> bool {
    if spin.is_zero() {
        return ready.load(Ordering::Acquire);
    }
    let start = Instant::now();
    loop {
        for _ in 0..64 {
            if ready.load(Ordering::Acquire) {
                return true;
            }
            std::hint::spin_loop();
        }
        if rest.load(Ordering::Relaxed) || start.elapsed() >= spin {
            return ready.load(Ordering::Acquire);
        }
    }
}

/// Polls until `busy` is false, for up to `spin`.
fn poll_idle(busy: &AtomicBool, spin: Duration) {
    let start = Instant::now();
    while !spin.is_zero() && busy.load(Ordering::Acquire) && start.elapsed() < spin {
        for _ in 0..64 {
            std::hint::spin_loop();
        }
    }
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        // A job's panic is caught before the lock is taken again, so poisoning cannot carry a broken
        // invariant here; take the guard either way.
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn wait<'a>(&self, guard: MutexGuard<'a, State>) -> MutexGuard<'a, State> {
        self.cv.wait(guard).unwrap_or_else(PoisonError::into_inner)
    }
}

/// One worker thread that runs a borrowed closure while the caller runs its own share.
pub(crate) struct HelperThread {
    shared: Arc<Shared>,
    handle: Option<JoinHandle<()>>,
}

impl HelperThread {
    /// Starts the thread; `None` if the system refuses one (the caller then evaluates serially).
    pub(crate) fn start() -> Option<Self> {
        Self::start_spinning(Duration::ZERO)
    }

    /// [`Self::start`] with a spin window: after each job the helper polls for the next one for
    /// `spin` before it parks, and [`Self::run`] polls for the helper's end as long before it waits.
    /// For jobs handed over in quick succession; an idle helper costs nothing once parked.
    pub(crate) fn start_spinning(spin: Duration) -> Option<Self> {
        let shared = Arc::new(Shared {
            spin,
            ..Shared::default()
        });
        let theirs = Arc::clone(&shared);
        let handle = std::thread::Builder::new()
            .name("stride-eval".into())
            .spawn(move || worker(&theirs))
            .ok()?;
        Some(Self {
            shared,
            handle: Some(handle),
        })
    }

    /// Runs `job` on the helper and `own` on this thread; returns `own`'s result once both are done.
    /// A panic in either is propagated here (the helper's after `own` has finished).
    ///
    /// `&mut self`: one hand-over at a time (a second `run` meanwhile would replace the job).
    pub(crate) fn run<R>(
        &mut self,
        job: &mut (dyn FnMut() + Send + '_),
        own: impl FnOnce() -> R,
    ) -> R {
        let ptr: *mut (dyn FnMut() + Send + '_) = job;
        // SAFETY: only the lifetime changes (same fat-pointer layout); see `JobPtr`.
        let ptr = unsafe { std::mem::transmute::<*mut (dyn FnMut() + Send + '_), *mut Job>(ptr) };
        {
            let mut st = self.shared.lock();
            st.panic = None;
            st.job = Some(JobPtr(ptr));
            st.busy = true;
            self.shared.busy.store(true, Ordering::Release);
            self.shared.rest.store(false, Ordering::Relaxed);
            self.shared.pending.store(true, Ordering::Release);
        }
        self.shared.cv.notify_all();
        // Waits for the helper in `drop`, so that even an unwinding `own` cannot end the borrow of
        // `job` while the helper still uses it.
        struct Finish<'a>(&'a Shared);
        impl Drop for Finish<'_> {
            fn drop(&mut self) {
                poll_idle(&self.0.busy, self.0.spin);
                let mut st = self.0.lock();
                while st.busy {
                    st = self.0.wait(st);
                }
            }
        }
        let finish = Finish(&self.shared);
        let out = own();
        drop(finish);
        let payload = self.shared.lock().panic.take();
        if let Some(payload) = payload {
            resume_unwind(payload);
        }
        out
    }
}

impl HelperThread {
    /// Ends the helper's polling at once (it parks until the next [`Self::run`]): for a caller whose
    /// next job is far off, so that the core is free meanwhile.
    pub(crate) fn rest(&self) {
        self.shared.rest.store(true, Ordering::Relaxed);
    }
}

fn worker(shared: &Shared) {
    loop {
        // The next job usually follows within the spin window: poll for it before parking.
        poll(&shared.pending, &shared.rest, shared.spin);
        let job = {
            let mut st = shared.lock();
            loop {
                if st.quit {
                    return;
                }
                if let Some(job) = st.job.take() {
                    shared.pending.store(false, Ordering::Release);
                    break job;
                }
                st = shared.wait(st);
            }
        };
        // SAFETY: `run` keeps the closure alive and unaliased until `busy` is cleared below.
        let result = catch_unwind(AssertUnwindSafe(|| unsafe { (*job.0)() }));
        let mut st = shared.lock();
        st.panic = result.err();
        st.busy = false;
        shared.busy.store(false, Ordering::Release);
        drop(st);
        shared.cv.notify_all();
    }
}

impl Drop for HelperThread {
    fn drop(&mut self) {
        self.shared.lock().quit = true;
        self.shared.cv.notify_all();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

impl std::fmt::Debug for HelperThread {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HelperThread").finish_non_exhaustive()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both shares run, on different threads, and see each other's writes only after `run`.
    #[test]
    fn runs_both_shares_and_waits() {
        let mut h = HelperThread::start().expect("a thread");
        for round in 0..50u64 {
            let mut theirs = 0u64;
            let main_id = std::thread::current().id();
            let mut other_id = None;
            let mine = h.run(
                &mut || {
                    theirs = (0..1000).map(|k| k * round).sum();
                    other_id = Some(std::thread::current().id());
                },
                || (0..1000).map(|k| k + round).sum::<u64>(),
            );
            assert_eq!(theirs, 499_500 * round);
            assert_eq!(mine, 499_500 + 1000 * round);
            assert_ne!(other_id, Some(main_id));
        }
    }

    /// The same with a spin window: both shares run, and `run` returns only after the helper's.
    #[test]
    fn a_spinning_helper_runs_both_shares_and_waits() {
        let mut h = HelperThread::start_spinning(Duration::from_micros(200)).expect("a thread");
        let mut total = 0u64;
        for round in 0..2000u64 {
            let mut theirs = 0u64;
            let mine = h.run(&mut || theirs = round * 3, || round * 2);
            total += theirs + mine;
        }
        assert_eq!(total, 5 * (0..2000u64).sum::<u64>());
        // After a pause longer than the window the helper has parked: a job still reaches it.
        std::thread::sleep(Duration::from_millis(5));
        let mut late = 0;
        assert_eq!(h.run(&mut || late = 9, || 1), 1);
        assert_eq!(late, 9);
    }

    /// A panicking job reaches the caller, and the thread stays usable.
    #[test]
    fn a_panic_in_the_job_reaches_the_caller() {
        let mut h = HelperThread::start().expect("a thread");
        let caught = catch_unwind(AssertUnwindSafe(|| {
            h.run(&mut || panic!("job failed"), || 1)
        }));
        assert!(caught.is_err());
        let mut x = 0;
        assert_eq!(h.run(&mut || x = 7, || 2), 2);
        assert_eq!(x, 7);
    }
}
