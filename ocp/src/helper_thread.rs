//! A persistent helper thread: while the calling thread runs its share of a job, the helper runs
//! the other share. Used by the split evaluation of [`crate::transcription::Transcription::evaluate`]
//! (one hand-over per evaluation) and by the structured interior point (several per iteration).
//!
//! Why not rayon: a `join` from outside a rayon pool pushes onto the pool's injector queue, which
//! allocates a block every few dozen pushes, and both users promise not to allocate. This thread is
//! started once per owner and parks between jobs, so a hand-over costs a futex wake and no
//! allocation.
//!
//! Two threads must never be slower than one, whatever else the machine runs:
//! - A job is *offered*, not assigned: [`HelperThread::run`] posts it, runs the caller's share, then
//!   takes the job back and runs it itself if the helper has not claimed it by then. A helper that
//!   did not get a core never makes the caller wait for it.
//! - A helper with a spin window ([`HelperThread::start_spinning`], for jobs handed over in quick
//!   succession) polls for its next job by yielding its core, so that it takes no time from anyone
//!   who wants the core, and watches the clock while it does: a gap of [`PREEMPTION_GAP`] means it
//!   was descheduled, so the cores are oversubscribed. For the next [`BUSY_BACKOFF`] the process then
//!   counts the machine as busy: such helpers park at once, and their callers keep the jobs to
//!   themselves (a hand-over that may have to wake a thread, or wait for one that lost its core
//!   mid-share, costs more than the share). Then the next hand-overs probe the machine again.
use std::any::Any;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock, PoisonError};
use std::thread::{JoinHandle, Thread};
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

/// The hand-over of one job (`Shared::stage`): nothing posted.
const IDLE: u8 = 0;
/// The job is waiting for a thread.
const POSTED: u8 = 1;
/// The helper claimed the job and runs it.
const RUNNING: u8 = 2;
/// The helper finished the job.
const DONE: u8 = 3;
/// The helper thread is to end.
const QUIT: u8 = 4;

/// A polling helper that sees this much time pass between two looks at the clock (normally a
/// microsecond apart) was descheduled for another thread's time slice (0.75-3 ms on Linux): the
/// cores are oversubscribed. Shorter gaps (the kernel's own work, seen now and then on an idle
/// virtual machine) are not counted.
const PREEMPTION_GAP: Duration = Duration::from_millis(1);

/// How long the machine counts as busy after a preemption was seen, at first. A probe costs little
/// time (a job offered and taken back, or a time slice of yielding), but waking a thread on a busy
/// machine moves threads between cores and can leave the caller sharing its core where it had one
/// to itself. So each probe that finds the machine still busy doubles the wait before the next, up
/// to [`MAX_BUSY_BACKOFF`]; a machine that has calmed down gets its second thread back within that.
const BUSY_BACKOFF: Duration = Duration::from_millis(200);

/// The longest wait between two probes of a busy machine.
const MAX_BUSY_BACKOFF: Duration = Duration::from_millis(3200);

/// How long the caller polls for a helper that claimed its job before it parks: a helper that lost
/// its core mid-share comes back only after a scheduler time slice, and polling meanwhile would only
/// take the core it needs.
const CALLER_SPIN: Duration = Duration::from_micros(50);

/// What the process has seen of the machine's load: the helpers that notice a preemption mark it
/// busy for a while (see the module docs). One instance for the whole process ([`MACHINE`]); tests
/// give their helpers their own.
pub(crate) struct Load {
    /// Nanoseconds after [`epoch`] until which the machine counts as busy.
    until: AtomicU64,
    /// The current wait between two probes of a busy machine, in nanoseconds (see [`BUSY_BACKOFF`]).
    backoff: AtomicU64,
}

/// The load seen by every helper of the process.
static MACHINE: Load = Load::new();

fn epoch() -> Instant {
    static EPOCH: OnceLock<Instant> = OnceLock::new();
    *EPOCH.get_or_init(Instant::now)
}

/// Nanoseconds from [`epoch`] to `t`.
fn nanos(t: Instant) -> u64 {
    u64::try_from(t.saturating_duration_since(epoch()).as_nanos()).unwrap_or(u64::MAX)
}

/// Whether the machine counts as busy now (see the module docs): callers with a sequential path
/// that gives the same results take it then, rather than run a split job's shares one after the
/// other.
pub(crate) fn machine_is_busy() -> bool {
    MACHINE.busy(Instant::now())
}

impl Load {
    const fn new() -> Self {
        Self {
            until: AtomicU64::new(0),
            backoff: AtomicU64::new(0),
        }
    }

    /// Whether the machine counts as busy at `now` (a preemption was seen lately).
    fn busy(&self, now: Instant) -> bool {
        nanos(now) < self.until.load(Ordering::Relaxed)
    }

    /// Notes that a thread that should have run all along looked at the clock at `last` and again
    /// at `now`: true (and the machine counts as busy from now on) if it was descheduled meanwhile.
    fn saw_preemption(&self, last: Instant, now: Instant) -> bool {
        let preempted = now.saturating_duration_since(last) >= PREEMPTION_GAP;
        if preempted {
            self.mark_busy(now);
        }
        preempted
    }

    /// The machine is busy from `now` on: for [`BUSY_BACKOFF`], or twice the last wait if this is
    /// a probe right after a busy period. Several threads may report the same period; an
    /// approximate count is enough.
    fn mark_busy(&self, now: Instant) {
        let t = nanos(now);
        let until = self.until.load(Ordering::Relaxed);
        let base = BUSY_BACKOFF.as_nanos() as u64;
        let last = self.backoff.load(Ordering::Relaxed).max(base);
        if t < until {
            // Still in the busy period.
            return;
        }
        let wait = if t < until.saturating_add(last) {
            (2 * last).min(MAX_BUSY_BACKOFF.as_nanos() as u64)
        } else {
            base
        };
        self.backoff.store(wait, Ordering::Relaxed);
        self.until
            .fetch_max(t.saturating_add(wait), Ordering::Relaxed);
    }
}

struct Shared {
    /// One of `IDLE`, `POSTED`, `RUNNING`, `DONE`, `QUIT`.
    stage: AtomicU8,
    /// The posted job; taken by the thread that moved `stage` away from `POSTED`.
    job: Mutex<Option<JobPtr>>,
    /// A panic of the job on the helper, for the caller to re-raise.
    panic: Mutex<Option<Box<dyn Any + Send>>>,
    /// The thread waiting in [`HelperThread::run`] for the helper's end (unparked by the helper).
    caller: Mutex<Option<Thread>>,
    /// The caller is parked (or about to park) until `stage` is `DONE`.
    caller_parked: AtomicBool,
    /// How long the helper polls for its next job before it parks (zero: it parks at once, and
    /// jobs are offered whatever the load).
    spin: Duration,
    /// Set by [`HelperThread::rest`]: the helper stops polling and parks.
    rest: AtomicBool,
    /// Jobs the caller ran itself because the helper had not claimed them in time.
    taken_back: AtomicU64,
    /// Set by the helper when its own code starts (std's thread start-up, which allocates, is done).
    running: AtomicBool,
    /// When the job was posted (nanoseconds after [`epoch`]).
    posted_at: AtomicU64,
    /// The machine's load as this helper sees it ([`MACHINE`] but in tests).
    load: &'static Load,
    /// Tests hold the helper back from claiming jobs, as a machine without a free core does.
    #[cfg(test)]
    hold: AtomicBool,
}

impl Shared {
    fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
        // Jobs' panics are caught outside every lock, so poisoning cannot carry a broken invariant.
        m.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// One worker thread that runs a borrowed closure while the caller runs its own share (see the
/// module docs for how it stays out of a busy machine's way). The job must give the same results on
/// either thread: each user's shares write disjoint data, so they do.
pub(crate) struct HelperThread {
    shared: Arc<Shared>,
    handle: Option<JoinHandle<()>>,
}

impl HelperThread {
    /// Starts the thread, which parks between jobs; `None` if the system refuses one (the caller
    /// then runs serially). For jobs that take long enough that waking a thread is cheap beside them.
    pub(crate) fn start() -> Option<Self> {
        Self::start_spinning(Duration::ZERO)
    }

    /// [`Self::start`] with a spin window: after each job the helper polls for the next one for
    /// `spin` before it parks (a parked helper takes some 20-100 µs to wake). For jobs handed over
    /// in quick succession; while the machine is busy its jobs stay on the caller.
    pub(crate) fn start_spinning(spin: Duration) -> Option<Self> {
        Self::start_with(spin, &MACHINE)
    }

    fn start_with(spin: Duration, load: &'static Load) -> Option<Self> {
        let shared = Arc::new(Shared {
            load,
            stage: AtomicU8::new(IDLE),
            job: Mutex::new(None),
            panic: Mutex::new(None),
            // The creating thread's handle, taken now: the first `current()` of a thread not
            // spawned by std (the main thread) allocates it, and the caller must not allocate when
            // it parks in `run` (a hot path; tests count its allocations).
            caller: Mutex::new(Some(std::thread::current())),
            caller_parked: AtomicBool::new(false),
            spin,
            rest: AtomicBool::new(false),
            taken_back: AtomicU64::new(0),
            running: AtomicBool::new(false),
            posted_at: AtomicU64::new(0),
            #[cfg(test)]
            hold: AtomicBool::new(false),
        });
        let theirs = Arc::clone(&shared);
        let handle = std::thread::Builder::new()
            .name("stride-helper".into())
            .spawn(move || {
                theirs.running.store(true, Ordering::SeqCst);
                worker(&theirs);
            })
            .ok()?;
        // Return only once the thread runs: its start-up allocates (std sets up its name and signal
        // stack), and that belongs to this setup, not to the first hand-over (hot paths do not
        // allocate; a loaded machine may start the thread late).
        while !shared.running.load(Ordering::SeqCst) {
            std::thread::yield_now();
        }
        Some(Self {
            shared,
            handle: Some(handle),
        })
    }

    /// Runs `job` on the helper and `own` on this thread; returns `own`'s result once both are done.
    /// If the helper has not claimed `job` by the time `own` returns, or the machine is busy and the
    /// helper spins, this thread runs `job` too. A panic in either is propagated here (the job's after
    /// `own` has finished).
    ///
    /// `&mut self`: one hand-over at a time (a second `run` meanwhile would replace the job).
    pub(crate) fn run<R>(
        &mut self,
        job: &mut (dyn FnMut() + Send + '_),
        own: impl FnOnce() -> R,
    ) -> R {
        let sh = &*self.shared;
        let start = Instant::now();
        if sh.load.busy(start) {
            let out = own();
            job();
            return out;
        }
        let ptr: *mut (dyn FnMut() + Send + '_) = job;
        // SAFETY: only the lifetime changes (same fat-pointer layout); see `JobPtr`.
        let ptr = unsafe { std::mem::transmute::<*mut (dyn FnMut() + Send + '_), *mut Job>(ptr) };
        *Shared::lock(&sh.job) = Some(JobPtr(ptr));
        sh.posted_at.store(nanos(start), Ordering::Relaxed);
        sh.rest.store(false, Ordering::Relaxed);
        sh.stage.store(POSTED, Ordering::SeqCst);
        if let Some(h) = &self.handle {
            // An atomic swap when the helper is polling; a futex wake when it is parked.
            h.thread().unpark();
        }
        // If `own` unwinds, `Finish` withdraws the job or waits for the helper, so that the borrow
        // of `job` cannot end while the helper still uses it.
        struct Finish<'a>(&'a Shared);
        impl Drop for Finish<'_> {
            fn drop(&mut self) {
                if !take_back(self.0) {
                    wait_done(self.0);
                }
            }
        }
        let finish = Finish(sh);
        let out = own();
        std::mem::forget(finish);
        if take_back(sh) {
            // The helper has not started it: the job is this thread's now. A helper that has not
            // claimed a job in all that time had no core.
            sh.load.saw_preemption(start, Instant::now());
            sh.taken_back.fetch_add(1, Ordering::Relaxed);
            job();
        } else {
            wait_done(sh);
            let payload = Shared::lock(&sh.panic).take();
            if let Some(payload) = payload {
                resume_unwind(payload);
            }
        }
        out
    }

    /// Ends the helper's polling at once (it parks until the next [`Self::run`]): for a caller whose
    /// next job is far off, so that the core is free meanwhile.
    pub(crate) fn rest(&self) {
        self.shared.rest.store(true, Ordering::Relaxed);
    }

    /// How many jobs the caller ran itself because the helper had not claimed them in time.
    #[cfg(test)]
    pub(crate) fn taken_back(&self) -> u64 {
        self.shared.taken_back.load(Ordering::Relaxed)
    }
}

/// Withdraws a posted job the helper has not claimed; false if the helper has it.
fn take_back(sh: &Shared) -> bool {
    let won = sh
        .stage
        .compare_exchange(POSTED, IDLE, Ordering::SeqCst, Ordering::SeqCst)
        .is_ok();
    if won {
        Shared::lock(&sh.job).take();
    }
    won
}

/// Waits (on the calling thread) until the helper has finished the job it claimed: polls briefly,
/// yielding the core (to the helper too, where they share one: so a gap here says nothing about
/// the machine), then parks until the helper unparks it. Leaves the hand-over `IDLE`.
fn wait_done(sh: &Shared) {
    let done = || sh.stage.load(Ordering::SeqCst) == DONE;
    let start = Instant::now();
    while !done() {
        std::thread::yield_now();
        if start.elapsed() >= CALLER_SPIN {
            *Shared::lock(&sh.caller) = Some(std::thread::current());
            sh.caller_parked.store(true, Ordering::SeqCst);
            while !done() {
                // A stale token from an earlier hand-over only costs one more check.
                std::thread::park();
            }
            sh.caller_parked.store(false, Ordering::SeqCst);
        }
    }
    sh.stage.store(IDLE, Ordering::SeqCst);
}

/// Polls `stage` for a posted job (or the end) for up to `spin`, yielding the core between looks,
/// or until `rest` is set or the helper finds it was preempted; returns the stage last seen.
fn poll(sh: &Shared) -> u8 {
    let start = Instant::now();
    let ready = |st: u8| st == POSTED || st == QUIT;
    if sh.spin.is_zero() || sh.load.busy(start) {
        return sh.stage.load(Ordering::Acquire);
    }
    let mut last = start;
    loop {
        let st = sh.stage.load(Ordering::Acquire);
        if ready(st) {
            return st;
        }
        std::thread::yield_now();
        let now = Instant::now();
        if sh.load.saw_preemption(last, now)
            || sh.rest.load(Ordering::Relaxed)
            || now - start >= sh.spin
        {
            return sh.stage.load(Ordering::Acquire);
        }
        last = now;
    }
}

fn worker(sh: &Shared) {
    loop {
        // The next job usually follows within the spin window: poll for it before parking. The
        // caller posts before it unparks, so a job posted after the check still ends the park.
        let mut st = poll(sh);
        while st != POSTED && st != QUIT {
            std::thread::park();
            st = sh.stage.load(Ordering::SeqCst);
        }
        if st == QUIT {
            return;
        }
        #[cfg(test)]
        if sh.hold.load(Ordering::SeqCst) {
            std::thread::sleep(Duration::from_micros(50));
            continue;
        }
        if sh
            .stage
            .compare_exchange(POSTED, RUNNING, Ordering::SeqCst, Ordering::SeqCst)
            .is_err()
        {
            // The caller took the job back.
            continue;
        }
        let Some(job) = Shared::lock(&sh.job).take() else {
            continue;
        };
        // A helper that took this long to start a posted job had to wait for a core.
        let posted = sh.posted_at.load(Ordering::Relaxed);
        let now = Instant::now();
        if nanos(now).saturating_sub(posted) >= PREEMPTION_GAP.as_nanos() as u64 {
            sh.load.mark_busy(now);
        }
        // SAFETY: `run` keeps the closure alive and unaliased until `stage` is `DONE`.
        let result = catch_unwind(AssertUnwindSafe(|| unsafe { (*job.0)() }));
        if let Err(payload) = result {
            *Shared::lock(&sh.panic) = Some(payload);
        }
        sh.stage.store(DONE, Ordering::SeqCst);
        if sh.caller_parked.load(Ordering::SeqCst)
            && let Some(t) = Shared::lock(&sh.caller).as_ref()
        {
            t.unpark();
        }
    }
}

impl Drop for HelperThread {
    fn drop(&mut self) {
        // `run` has returned, so no job is posted or running.
        self.shared.stage.store(QUIT, Ordering::SeqCst);
        if let Some(h) = self.handle.take() {
            h.thread().unpark();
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

    /// A helper with a load of its own, so that neither the machine running the tests nor another
    /// test's marks change what it does.
    fn helper(spin: Duration) -> HelperThread {
        let load: &'static Load = Box::leak(Box::new(Load::new()));
        HelperThread::start_with(spin, load).expect("a thread")
    }

    /// Clears the helper's busy mark: a loaded test machine (tests run side by side) may make the
    /// helper late enough to set it, and these tests check the hand-over itself.
    fn calm(h: &HelperThread) {
        h.shared.load.until.store(0, Ordering::SeqCst);
    }

    /// Runs `own` until the job has started (so that the helper claims it, however loaded the
    /// machine), or for at most ten seconds.
    fn until_started(started: &AtomicBool) {
        let t = Instant::now();
        while !started.load(Ordering::SeqCst) && t.elapsed() < Duration::from_secs(10) {
            std::thread::yield_now();
        }
    }

    /// The helper runs the job when the caller's share leaves it time to claim it, and the caller
    /// sees its writes after `run`; with or without a spin window.
    #[test]
    fn the_helper_runs_the_job_while_the_caller_runs_its_share() {
        for spin in [Duration::ZERO, Duration::from_micros(200)] {
            let mut h = helper(spin);
            for round in 0..50u64 {
                calm(&h);
                let started = AtomicBool::new(false);
                let mut theirs = 0u64;
                let main_id = std::thread::current().id();
                let mut other_id = None;
                let mine = h.run(
                    &mut || {
                        started.store(true, Ordering::SeqCst);
                        theirs = (0..1000).map(|k| k * round).sum();
                        other_id = Some(std::thread::current().id());
                    },
                    || {
                        until_started(&started);
                        (0..1000).map(|k| k + round).sum::<u64>()
                    },
                );
                assert_eq!(theirs, 499_500 * round);
                assert_eq!(mine, 499_500 + 1000 * round);
                assert_ne!(other_id, Some(main_id));
            }
            assert_eq!(h.taken_back(), 0);
        }
    }

    /// Jobs in quick succession: every job runs once, on one thread or the other, and `run` returns
    /// only after it; after a pause longer than the window the helper has parked and still gets jobs.
    #[test]
    fn a_spinning_helper_runs_every_job_once() {
        let mut h = helper(Duration::from_micros(200));
        let mut total = 0u64;
        for round in 0..2000u64 {
            let mut theirs = 0u64;
            let mine = h.run(&mut || theirs += round * 3, || round * 2);
            total += theirs + mine;
        }
        assert_eq!(total, 5 * (0..2000u64).sum::<u64>());
        std::thread::sleep(Duration::from_millis(5));
        calm(&h);
        let started = AtomicBool::new(false);
        let mut late = 0;
        let own = h.run(
            &mut || {
                started.store(true, Ordering::SeqCst);
                late = 9;
            },
            || {
                until_started(&started);
                1
            },
        );
        assert_eq!((own, late), (1, 9));
    }

    /// A helper that does not get to the job (held here; on a busy machine, one without a core)
    /// does not make the caller wait: the caller runs the job itself, once, and the helper skips it.
    /// A job left unclaimed for a millisecond marks the machine busy.
    #[test]
    fn a_job_the_helper_has_not_claimed_runs_on_the_caller() {
        let mut h = helper(Duration::ZERO);
        h.shared.hold.store(true, Ordering::SeqCst);
        let main_id = std::thread::current().id();
        for round in 1..=20u64 {
            // A loaded test machine may stall a round past the preemption gap, which marks the
            // machine busy and sends the next round down the sequential path: clear it, the
            // take-back is what this checks.
            calm(&h);
            let mut ran = (0, None);
            let t = Instant::now();
            let mine = h.run(
                &mut || ran = (ran.0 + 1, Some(std::thread::current().id())),
                || round,
            );
            let took = t.elapsed();
            assert_eq!(mine, round);
            assert_eq!(ran, (1, Some(main_id)));
            if took < PREEMPTION_GAP {
                assert!(
                    !h.shared.load.busy(Instant::now()),
                    "short shares say nothing (round {round} took {took:?})"
                );
            }
        }
        assert_eq!(h.taken_back(), 20);
        h.run(&mut || {}, || std::thread::sleep(2 * PREEMPTION_GAP));
        assert!(h.shared.load.busy(Instant::now()));
        // Released, and with the mark cleared, the helper takes jobs again.
        calm(&h);
        h.shared.hold.store(false, Ordering::SeqCst);
        let mut x = 0;
        let started = AtomicBool::new(false);
        h.run(
            &mut || {
                started.store(true, Ordering::SeqCst);
                x = 5;
            },
            || until_started(&started),
        );
        assert_eq!((x, h.taken_back()), (5, 21));
    }

    /// A preemption marks the machine busy for [`BUSY_BACKOFF`]; a probe that finds it busy again
    /// right after doubles the wait, up to [`MAX_BUSY_BACKOFF`]; a mark long after starts over.
    #[test]
    fn busy_marks_back_off_exponentially() {
        let load = Load::new();
        // The clock's origin comes first (instants before it all read 0).
        let t = epoch() + Duration::from_secs(1);
        assert!(!load.saw_preemption(t, t + PREEMPTION_GAP / 2));
        assert!(!load.busy(t + PREEMPTION_GAP));
        assert!(load.saw_preemption(t, t + PREEMPTION_GAP));
        let mut end = t + PREEMPTION_GAP + BUSY_BACKOFF;
        assert!(load.busy(end - Duration::from_micros(1)) && !load.busy(end));
        // A second mark within the period changes nothing.
        load.mark_busy(end - Duration::from_millis(1));
        assert!(!load.busy(end));
        let mut wait = BUSY_BACKOFF;
        for _ in 0..8 {
            let probe = end + Duration::from_millis(1);
            load.mark_busy(probe);
            wait = (2 * wait).min(MAX_BUSY_BACKOFF);
            end = probe + wait;
            assert!(load.busy(end - Duration::from_micros(1)) && !load.busy(end));
        }
        assert_eq!(wait, MAX_BUSY_BACKOFF);
        let later = end + 2 * MAX_BUSY_BACKOFF;
        load.mark_busy(later);
        assert!(!load.busy(later + BUSY_BACKOFF));
    }

    /// While the machine is busy, jobs are not offered: they run on the caller, and none is counted
    /// as taken back.
    #[test]
    fn on_a_busy_machine_jobs_stay_on_the_caller() {
        for spin in [Duration::ZERO, Duration::from_micros(100)] {
            let mut h = helper(spin);
            h.shared.load.mark_busy(Instant::now());
            let main_id = std::thread::current().id();
            for _ in 0..10 {
                let mut ran_on = None;
                h.run(&mut || ran_on = Some(std::thread::current().id()), || ());
                assert_eq!(ran_on, Some(main_id));
            }
            assert_eq!(h.taken_back(), 0, "the jobs were never offered");
        }
    }

    /// A panicking job reaches the caller, whichever thread ran it, and the thread stays usable; a
    /// panic in the caller's share withdraws or waits for the job before it unwinds.
    #[test]
    fn panics_on_either_side_leave_the_helper_usable() {
        let mut h = helper(Duration::ZERO);
        let started = AtomicBool::new(false);
        calm(&h);
        let caught = catch_unwind(AssertUnwindSafe(|| {
            h.run(
                &mut || {
                    started.store(true, Ordering::SeqCst);
                    panic!("job failed on the helper")
                },
                || until_started(&started),
            )
        }));
        assert!(caught.is_err());
        h.shared.hold.store(true, Ordering::SeqCst);
        let caught = catch_unwind(AssertUnwindSafe(|| {
            h.run(&mut || panic!("job failed on the caller"), || 1)
        }));
        assert!(caught.is_err());
        let caught = catch_unwind(AssertUnwindSafe(|| {
            h.run(&mut || {}, || panic!("share failed"))
        }));
        assert!(caught.is_err());
        h.shared.hold.store(false, Ordering::SeqCst);
        calm(&h);
        let mut x = 0;
        let started = AtomicBool::new(false);
        let own = h.run(
            &mut || {
                started.store(true, Ordering::SeqCst);
                x = 7;
            },
            || {
                until_started(&started);
                2
            },
        );
        assert_eq!((own, x), (2, 7));
    }
}
