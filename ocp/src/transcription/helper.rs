//! A persistent helper thread for the split evaluation of [`super::Transcription::evaluate`]: while
//! the calling thread evaluates the first intervals, the helper evaluates the others into its own
//! workspace.
//!
//! Why not rayon: a `join` from outside a rayon pool pushes onto the pool's injector queue, which
//! allocates a block every few dozen pushes, and the evaluation promises not to allocate. This
//! thread is started once per workspace and parks on a condition variable between evaluations, so a
//! hand-over costs two futex calls and no allocation.
use std::any::Any;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;

type Job = dyn FnMut() + Send;

/// A job with its lifetime erased. [`HelperThread::run`] does not return before the job has finished
/// (also when the caller's own share panics), so the borrow it stands for outlives every use.
struct JobPtr(*mut Job);

// SAFETY: the pointee is `Send`; the pointer is dereferenced only while `run` keeps it alive.
unsafe impl Send for JobPtr {}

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
        let shared = Arc::new(Shared::default());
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
        }
        self.shared.cv.notify_all();
        // Waits for the helper in `drop`, so that even an unwinding `own` cannot end the borrow of
        // `job` while the helper still uses it.
        struct Finish<'a>(&'a Shared);
        impl Drop for Finish<'_> {
            fn drop(&mut self) {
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

fn worker(shared: &Shared) {
    loop {
        let job = {
            let mut st = shared.lock();
            loop {
                if st.quit {
                    return;
                }
                if let Some(job) = st.job.take() {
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
