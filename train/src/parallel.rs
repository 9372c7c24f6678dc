//! Data-parallel training steps on the CPU: each batch is split into row slices, one per
//! worker thread, and libtorch's threads are divided among the workers (one each on a
//! 2-core machine).
//!
//! Why: the network is small (11 × 11 patches, 32–64 channels at c = 2), so libtorch's own
//! intra-op threads share each operation poorly: on the 2-core machine one thread trained
//! 426 examples/s and two 702–746, while two single-threaded processes side by side trained
//! 797 together. Workers aim at that figure inside one process. What they gained there
//! (docs/experiments.md, "Data-parallel workers") lies inside the machine's run-to-run spread;
//! on more cores they are untested.
//!
//! A step is exact, not an approximation: the workers run the forward pass of their slices,
//! the loss (any function of the whole batch's outputs, the pairwise ranking term included)
//! is taken once over the concatenated outputs, and each worker back-propagates its slice of
//! that loss's gradient. The gradient is the one of the whole batch, summed over the workers
//! in a fixed order, so a run is reproducible for a given worker count (it differs from a
//! one-worker run only by floating-point rounding).
//!
//! Worker 0 is the caller's network; the others are replicas whose weights share the
//! caller's storage, so an optimiser step on the caller's parameters updates every replica.

use crate::model::GraspNet;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::thread::JoinHandle;
use tch::nn::{Module, VarStore};
use tch::{Device, Kind, Tensor};

/// Rows a worker should get at least: below this the per-slice overhead outweighs the gain.
pub const MIN_ROWS_PER_WORKER: usize = 64;

/// How many workers a CPU run uses when its config leaves `workers` at 0: one per libtorch
/// thread, at most 4, and at most one per [`MIN_ROWS_PER_WORKER`] rows of a batch; the
/// threads are divided among them ([`threads_per_worker`]). A CUDA run uses one: the GPU
/// parallelises the batch itself.
pub fn auto_workers(device: Device, threads: i32, batch_rows: usize) -> usize {
    if device != Device::Cpu {
        return 1;
    }
    (threads.max(1) as usize).min(4).min(batch_rows / MIN_ROWS_PER_WORKER).max(1)
}

/// libtorch's intra-op threads for each of `workers` workers sharing `threads`.
pub fn threads_per_worker(threads: i32, workers: usize) -> i32 {
    (threads / workers.max(1) as i32).max(1)
}

/// Sets libtorch's intra-op threads of the calling thread to `threads`, for good. libtorch
/// gives each thread the process-wide count lazily, at its first parallel operation (or
/// first query), and `set_num_threads` does not count as that: a thread that only set its
/// count could still take whatever another run in the process set last (concurrent tests, a
/// sweep's members), and another count sums floats in another order. Querying first makes the
/// lazy step happen now, so the count set after it is the one this thread keeps.
pub fn set_intra_op_threads(threads: i32) {
    let _ = tch::get_num_threads();
    tch::set_num_threads(threads);
}

/// Sets libtorch's intra-op threads on this thread until dropped, then restores the count it
/// found: the workers must share the machine's threads, not each start a full team.
pub struct IntraOpThreads(i32);

impl IntraOpThreads {
    /// Switches to `threads` threads.
    pub fn set(threads: i32) -> Self {
        let before = tch::get_num_threads();
        set_intra_op_threads(threads);
        Self(before)
    }
}

impl Drop for IntraOpThreads {
    fn drop(&mut self) {
        tch::set_num_threads(self.0);
    }
}

/// What the caller asks of a worker thread.
enum Job {
    /// Run the forward pass of these rows; keep the graph, reply with the outputs.
    Forward(Tensor),
    /// Back-propagate this gradient of the last outputs; reply when done.
    Backward(Tensor),
}

/// A long-lived worker thread owning one replica. Threads live as long as the run: a thread
/// started per step would rebuild libtorch's and oneDNN's per-thread state every step.
struct Worker {
    jobs: Option<Sender<Job>>,
    replies: Receiver<Tensor>,
    /// The replica's parameters, in the order of the caller's parameter list (handles to
    /// the tensors the thread trains: read only between jobs).
    params: Vec<Tensor>,
    thread: Option<JoinHandle<()>>,
}

impl Worker {
    fn spawn(net: GraspNet, params: Vec<Tensor>, threads: i32) -> Self {
        let (jobs, inbox) = channel::<Job>();
        let (reply, replies) = channel::<Tensor>();
        let thread = std::thread::spawn(move || {
            set_intra_op_threads(threads);
            let mut last: Option<Tensor> = None;
            for job in inbox {
                let answer = match job {
                    Job::Forward(x) => {
                        let out = net.forward(&x);
                        let detached = out.detach();
                        last = Some(out);
                        detached
                    }
                    Job::Backward(g) => {
                        if let Some(out) = last.take() {
                            (out * g).sum(Kind::Float).backward();
                        }
                        Tensor::new()
                    }
                };
                if reply.send(answer).is_err() {
                    break;
                }
            }
        });
        Self { jobs: Some(jobs), replies, params, thread: Some(thread) }
    }

    fn send(&self, job: Job) {
        self.jobs.as_ref().expect("worker running").send(job).expect("a training worker stopped");
    }

    fn reply(&self) -> Tensor {
        self.replies.recv().expect("a training worker stopped")
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.jobs = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The worker threads of a network for workers 1..n (worker 0 is the network itself, on the
/// caller's thread).
pub struct DataParallel {
    workers: Vec<Worker>,
    /// Keeps the replicas' variables alive.
    _stores: Vec<VarStore>,
}

impl DataParallel {
    /// Replicas for `workers − 1` extra workers of the network in `vs`, built by `build` (the
    /// same constructor as the network's) and then pointed at `vs`'s weights, each on its own
    /// thread with `threads` libtorch threads. `names` orders the parameters as the caller's
    /// parameter list does.
    pub fn new(
        vs: &VarStore,
        names: &[String],
        workers: usize,
        threads: i32,
        build: impl Fn(&tch::nn::Path) -> GraspNet,
    ) -> Self {
        let master = vs.variables();
        let mut out = Self { workers: Vec::new(), _stores: Vec::new() };
        for _ in 1..workers {
            let store = VarStore::new(vs.device());
            let net = build(&store.root());
            let mut vars = store.variables();
            let params = names
                .iter()
                .map(|n| {
                    let t = vars.get_mut(n).expect("the replica has the network's parameters");
                    tch::no_grad(|| t.set_data(&master[n]));
                    t.shallow_clone()
                })
                .collect();
            out.workers.push(Worker::spawn(net, params, threads));
            out._stores.push(store);
        }
        out
    }

    /// Workers, the caller's network included.
    pub fn workers(&self) -> usize {
        self.workers.len() + 1
    }

    /// Runs the forward pass of `x` (`[rows, …]`) split over the workers, takes `loss_of`
    /// of the whole batch's outputs, and leaves the batch's gradient in the gradients of
    /// `params` (the network's parameters, zeroed by the caller). Returns the loss.
    ///
    /// The worker threads run libtorch on their share of the threads; so should the caller,
    /// for worker 0, while it trains ([`IntraOpThreads`], [`threads_per_worker`]).
    pub fn backward(
        &mut self,
        net: &GraspNet,
        params: &[Tensor],
        x: &Tensor,
        loss_of: impl FnOnce(&Tensor) -> Tensor,
    ) -> Tensor {
        if self.workers.is_empty() {
            let l = loss_of(&net.forward(x));
            l.backward();
            return l;
        }
        let slices = row_slices(x.size()[0], self.workers());
        if slices.len() < self.workers() {
            // Fewer rows than workers: no split is worth it.
            let l = loss_of(&net.forward(x));
            l.backward();
            return l;
        }
        for w in &mut self.workers {
            for p in &mut w.params {
                p.zero_grad();
            }
        }
        for (w, &(start, len)) in self.workers.iter().zip(&slices[1..]) {
            w.send(Job::Forward(x.narrow(0, start, len)));
        }
        let (start, len) = slices[0];
        let first = net.forward(&x.narrow(0, start, len));
        let mut outs = vec![first.detach()];
        outs.extend(self.workers.iter().map(Worker::reply));
        // The loss over the whole batch, and its gradient with respect to the outputs.
        let joined = Tensor::cat(&outs, 0).set_requires_grad(true);
        let l = loss_of(&joined);
        l.backward();
        let grad = joined.grad();
        for (w, &(start, len)) in self.workers.iter().zip(&slices[1..]) {
            w.send(Job::Backward(grad.narrow(0, start, len)));
        }
        (first * grad.narrow(0, start, len)).sum(Kind::Float).backward();
        for w in &self.workers {
            let _ = w.reply();
        }
        tch::no_grad(|| {
            for w in &self.workers {
                for (p, r) in params.iter().zip(&w.params) {
                    let (mut g, rg) = (p.grad(), r.grad());
                    if g.defined() && rg.defined() {
                        let _ = g.g_add_(&rg);
                    }
                }
            }
        });
        l.detach()
    }
}

/// `(start, len)` of `workers` contiguous row slices of `rows` rows, as equal as possible.
fn row_slices(rows: i64, workers: usize) -> Vec<(i64, i64)> {
    let n = (workers as i64).clamp(1, rows.max(1));
    let (base, more) = (rows / n, rows % n);
    let mut start = 0;
    (0..n)
        .map(|i| {
            let len = base + i64::from(i < more);
            let s = (start, len);
            start += len;
            s
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ModelConfig;

    #[test]
    fn a_thread_keeps_the_thread_count_it_set_whatever_the_process_sets_later() {
        let before = tch::get_num_threads();
        let (ready, is_ready) = channel::<()>();
        let (go, gone) = channel::<()>();
        let t = std::thread::spawn(move || {
            set_intra_op_threads(1);
            ready.send(()).unwrap();
            gone.recv().unwrap();
            // The thread's first parallel work: libtorch's lazy step would apply 3 here to a
            // thread that had only called `tch::set_num_threads(1)`.
            let _ = Tensor::ones([256, 256], (Kind::Float, Device::Cpu))
                .matmul(&Tensor::ones([256, 256], (Kind::Float, Device::Cpu)));
            tch::get_num_threads()
        });
        is_ready.recv().unwrap();
        tch::set_num_threads(3); // another run in the process
        go.send(()).unwrap();
        assert_eq!(t.join().unwrap(), 1);
        tch::set_num_threads(before);
    }

    #[test]
    fn slices_cover_the_rows_in_order() {
        assert_eq!(row_slices(288, 2), vec![(0, 144), (144, 144)]);
        assert_eq!(row_slices(7, 3), vec![(0, 3), (3, 2), (5, 2)]);
        assert_eq!(row_slices(1, 4), vec![(0, 1)]);
    }

    #[test]
    fn auto_workers_follow_threads_and_batch() {
        assert_eq!(auto_workers(Device::Cpu, 2, 288), 2);
        assert_eq!(auto_workers(Device::Cpu, 16, 288), 4);
        assert_eq!(auto_workers(Device::Cpu, 16, 100), 1);
        assert_eq!(auto_workers(Device::Cpu, 0, 288), 1);
        assert_eq!(auto_workers(Device::Cuda(0), 8, 288), 1);
        assert_eq!(threads_per_worker(2, 2), 1);
        assert_eq!(threads_per_worker(16, 4), 4);
        assert_eq!(threads_per_worker(3, 2), 1);
    }

    /// The split step's gradient is the whole batch's, for a loss that couples rows across
    /// the workers' slices (so it cannot be taken slice by slice).
    #[test]
    fn a_split_step_gives_the_gradient_of_the_whole_batch() {
        let cfg = ModelConfig::new(1, 3, 1);
        let vs = VarStore::new(Device::Cpu);
        tch::manual_seed(3);
        let net = GraspNet::new(&vs.root(), &cfg);
        let mut named: Vec<_> = vs.variables().into_iter().collect();
        named.sort_by(|a, b| a.0.cmp(&b.0));
        let names: Vec<String> = named.iter().map(|(n, _)| n.clone()).collect();
        let params: Vec<Tensor> = named.into_iter().map(|(_, t)| t).collect();
        let x = Tensor::randn([37, 3, 11, 11], (Kind::Float, Device::Cpu));
        // Pairwise: every output meets every other one.
        let loss_of = |o: &Tensor| {
            let d = o.unsqueeze(0) - o.unsqueeze(1);
            d.square().mean(Kind::Float) + o.square().mean(Kind::Float)
        };
        let grads = |dp: &mut DataParallel| {
            for p in &params {
                p.shallow_clone().zero_grad();
            }
            let l = dp.backward(&net, &params, &x, loss_of).double_value(&[]);
            (l, params.iter().map(|p| p.grad().copy()).collect::<Vec<_>>())
        };
        let threads = tch::get_num_threads();
        let (l1, g1) = grads(&mut DataParallel::new(&vs, &names, 1, 1, |p| GraspNet::new(p, &cfg)));
        let mut dp = DataParallel::new(&vs, &names, 3, 1, |p| GraspNet::new(p, &cfg));
        assert_eq!(dp.workers(), 3);
        let (l3, g3) = grads(&mut dp);
        tch::set_num_threads(threads);
        assert!((l1 - l3).abs() <= 1e-6 * l1.abs(), "{l1} vs {l3}");
        for (a, b) in g1.iter().zip(&g3) {
            let err = (a - b).abs().max().double_value(&[]);
            let scale = a.abs().max().double_value(&[]).max(1e-12);
            assert!(err <= 1e-4 * scale, "gradient differs by {err} (scale {scale})");
        }
        // The replicas follow the caller's weights: after an in-place update, a split
        // step gives the updated network's loss.
        tch::no_grad(|| {
            for p in &params {
                let _ = p.shallow_clone().g_mul_scalar_(0.5);
            }
        });
        let (l1, _) = grads(&mut DataParallel::new(&vs, &names, 1, 1, |p| GraspNet::new(p, &cfg)));
        let (l3, _) = grads(&mut dp);
        tch::set_num_threads(threads);
        let diff = (l1 - l3).abs() / l1.abs();
        assert!(diff <= 1e-6, "{l1} vs {l3}");
    }
}
