//! The `Engine` class: owns a core engine and the NumPy buffers it writes into.
//!
//! Inputs are validated and copied into an owned `f64` buffer (allocated once) before the
//! interpreter lock is released around the batch step (`py.detach`); observations, rewards
//! and end flags are written straight into NumPy arrays allocated once at construction.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyTuple};
use rovtune_core::control::{GAIN_NAMES, NUM_GAINS};
use rovtune_core::engine::{EpisodeOut, Input, Outputs, RewardWeights, NUM_SCENARIO, OBS_DIM, POLL_SLICE};
use rovtune_core::kernel::{METRIC_NAMES, NUM_METRICS};
use rovtune_core::suite::SCENARIO_NAMES;
use rovtune_core::{Engine, EngineConfig};

use crate::errors::{action_err, config_err, signal_poll, state_err, IntoPy};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Mutex, MutexGuard, TryLockError};
use crate::objects::PySuite;

/// N environments of one suite, stepped together in Rust.
///
/// The state sits behind a lock that records the process that took it: a second thread
/// calling while a call runs gets `StateError` at once (never a wait), and so does a child
/// forked while another thread was inside a call (that call's state is undefined there),
/// with what to do instead of PyO3's "Already borrowed" for ever.
#[pyclass(module = "rovtune._core", name = "Engine", frozen)]
pub struct PyEngine {
    state: Mutex<Inner>,
    /// Id of the process whose thread holds `state` (0: free).
    holder: AtomicU32,
}

/// The lock on a [`PyEngine`]'s state: clears the holder when released.
struct Locked<'a> {
    guard: MutexGuard<'a, Inner>,
    holder: &'a AtomicU32,
}

impl std::ops::Deref for Locked<'_> {
    type Target = Inner;
    fn deref(&self) -> &Inner {
        &self.guard
    }
}
impl std::ops::DerefMut for Locked<'_> {
    fn deref_mut(&mut self) -> &mut Inner {
        &mut self.guard
    }
}
impl Drop for Locked<'_> {
    fn drop(&mut self) {
        self.holder.store(0, Ordering::Release);
    }
}

impl PyEngine {
    fn wrap(inner: Inner) -> PyEngine {
        PyEngine { state: Mutex::new(inner), holder: AtomicU32::new(0) }
    }

    /// The state, or `StateError` when another thread (of this process, or of the parent
    /// this child was forked from) holds it.
    fn lock(&self) -> PyResult<Locked<'_>> {
        let guard = match self.state.try_lock() {
            Ok(g) => g,
            // a panic inside an earlier call (PyO3 raised it): the state is still memory-safe
            Err(TryLockError::Poisoned(p)) => p.into_inner(),
            Err(TryLockError::WouldBlock) => {
                let h = self.holder.load(Ordering::Acquire);
                return Err(if h != 0 && h != std::process::id() {
                    state_err(
                        "rovtune.Engine: the process forked while another thread was inside a call of this engine, so its state is undefined in this child process: create a new Engine in the child (engines idle at the fork keep working, serially), or use the 'spawn' or 'forkserver' start method",
                    )
                } else {
                    state_err("rovtune.Engine is in use by another thread (already borrowed): call one engine from one thread at a time")
                });
            }
        };
        self.holder.store(std::process::id(), Ordering::Release);
        Ok(Locked { guard, holder: &self.holder })
    }
}

/// A column of `state()`: its name and how it reads an env's status.
type StatusColumn = (&'static str, fn(&rovtune_core::engine::EnvStatus) -> f64);

/// The `(low, high)` arrays of `gain_bounds`.
type Bounds<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

/// The state of a [`PyEngine`].
pub struct Inner {
    inner: Engine,
    kwargs: Py<PyDict>,
    obs: Py<PyArray2<f32>>,
    final_obs: Py<PyArray2<f32>>,
    reward: Py<PyArray1<f32>>,
    term: Py<PyArray1<bool>>,
    trunc: Py<PyArray1<bool>>,
    episodes: EpisodeBuffers,
    input: Vec<f64>,
    warned_fork: bool,
}

/// The per-episode outputs of `step(..., episodes=True)` ([`EpisodeOut`]), NumPy arrays owned
/// by the engine and rewritten by every such step: `ended`, `metrics` (`NUM_METRICS x n`),
/// `end_reason`, `started`, `scenario` (`NUM_SCENARIO x n`), `seed`, `episode` (the step
/// returns them with the engine's `final_obs` buffer).
struct EpisodeBuffers {
    ended: Py<PyArray1<bool>>,
    metrics: Py<PyArray2<f64>>,
    end_reason: Py<PyArray1<u8>>,
    started: Py<PyArray1<bool>>,
    scenario: Py<PyArray2<f64>>,
    seed: Py<PyArray1<u64>>,
    episode: Py<PyArray1<u64>>,
}

impl EpisodeBuffers {
    fn new(py: Python<'_>, n: usize) -> PyResult<EpisodeBuffers> {
        Ok(EpisodeBuffers {
            ended: np_zeros(py, vec![n])?,
            metrics: np_zeros(py, vec![NUM_METRICS, n])?,
            end_reason: np_zeros(py, vec![n])?,
            started: np_zeros(py, vec![n])?,
            scenario: np_zeros(py, vec![NUM_SCENARIO, n])?,
            seed: np_zeros(py, vec![n])?,
            episode: np_zeros(py, vec![n])?,
        })
    }

    /// The arrays as a tuple, in field order, then the engine's `final_obs` buffer.
    fn tuple<'py>(&self, py: Python<'py>, final_obs: &Bound<'py, PyArray2<f32>>) -> PyResult<Bound<'py, PyTuple>> {
        let b = self;
        PyTuple::new(
            py,
            [
                b.ended.bind(py).clone().into_any(),
                b.metrics.bind(py).clone().into_any(),
                b.end_reason.bind(py).clone().into_any(),
                b.started.bind(py).clone().into_any(),
                b.scenario.bind(py).clone().into_any(),
                b.seed.bind(py).clone().into_any(),
                b.episode.bind(py).clone().into_any(),
                final_obs.clone().into_any(),
            ],
        )
    }

    /// Replace any array a caller made unwritable by a fresh one.
    fn ensure_writable(&mut self, py: Python<'_>, n: usize) -> PyResult<()> {
        if self.ended.bind(py).try_readwrite().is_err()
            || self.started.bind(py).try_readwrite().is_err()
            || self.metrics.bind(py).try_readwrite().is_err()
            || self.end_reason.bind(py).try_readwrite().is_err()
            || self.scenario.bind(py).try_readwrite().is_err()
            || self.seed.bind(py).try_readwrite().is_err()
            || self.episode.bind(py).try_readwrite().is_err()
        {
            *self = EpisodeBuffers::new(py, n)?;
        }
        Ok(())
    }
}

/// Copy a float32/float64 C-contiguous array of `rows x cols` into `out`; `name` is the
/// argument name in errors. Accepts shape `(cols,)` when `rows == 1`.
fn read_matrix(obj: &Bound<'_, PyAny>, name: &str, rows: usize, cols: usize, out: &mut Vec<f64>) -> PyResult<()> {
    let np = obj.py().import("numpy")?;
    if !obj.is_instance(&np.getattr("ndarray")?)? {
        return Err(action_err(format!("argument `{name}`: expected a numpy.ndarray of float32 or float64, got {}", obj.get_type().name()?)));
    }
    let shape_ok = |shape: &[usize]| shape == [rows, cols] || (rows == 1 && shape == [cols]);
    out.clear();
    let c_contig: bool = obj.getattr("flags")?.getattr("c_contiguous")?.extract()?;
    if !c_contig {
        return Err(action_err(format!("argument `{name}`: array must be C-contiguous (use numpy.ascontiguousarray)")));
    }
    // A contiguous but unaligned view (e.g. a float64 view at an odd byte offset of a
    // buffer) cannot be read as a slice: take an aligned copy of it instead of refusing.
    let aligned: bool = obj.getattr("flags")?.getattr("aligned")?.extract()?;
    let copy;
    let obj = if aligned {
        obj
    } else {
        copy = obj.call_method0("copy")?;
        &copy
    };
    if let Ok(a) = obj.cast::<numpy::PyArrayDyn<f64>>() {
        if !shape_ok(a.shape()) {
            return Err(action_err(format!("argument `{name}`: expected shape ({rows}, {cols}), got {:?}", a.shape())));
        }
        let ro = a.readonly();
        let s = ro.as_slice().map_err(|_| action_err(format!("argument `{name}`: array must be C-contiguous")))?;
        out.extend_from_slice(s);
    } else if let Ok(a) = obj.cast::<numpy::PyArrayDyn<f32>>() {
        if !shape_ok(a.shape()) {
            return Err(action_err(format!("argument `{name}`: expected shape ({rows}, {cols}), got {:?}", a.shape())));
        }
        let ro = a.readonly();
        let s = ro.as_slice().map_err(|_| action_err(format!("argument `{name}`: array must be C-contiguous")))?;
        out.extend(s.iter().map(|v| *v as f64));
    } else {
        let dt = obj.getattr("dtype")?.str()?.to_string();
        return Err(action_err(format!("argument `{name}`: dtype must be float32 or float64, got {dt}")));
    }
    Ok(())
}

/// `numpy.zeros(shape)` of `T`'s dtype, through NumPy's C API (`PyArray_Zeros`: no Python-level
/// call, so cheap enough for the arrays of every step): a failed allocation is numpy's
/// `MemoryError` (never a panic).
fn np_zeros<'py, T: numpy::Element, D: numpy::ndarray::Dimension>(py: Python<'py>, shape: Vec<usize>) -> PyResult<Py<numpy::PyArray<T, D>>> {
    use numpy::PyArrayDescrMethods;
    let mut dims: Vec<numpy::npyffi::npy_intp> = shape.iter().map(|d| *d as numpy::npyffi::npy_intp).collect();
    // Safety: `dims` holds `shape.len()` extents; PyArray_Zeros takes the dtype reference
    // `into_dtype_ptr` gives it, and returns a new reference, or NULL with an exception set.
    let any = unsafe {
        let ptr = numpy::PY_ARRAY_API.PyArray_Zeros(py, dims.len() as std::os::raw::c_int, dims.as_mut_ptr(), T::get_dtype(py).into_dtype_ptr(), 0);
        Bound::from_owned_ptr_or_err(py, ptr)?
    };
    Ok(any.cast_into::<numpy::PyArray<T, D>>()?.unbind())
}

/// The per-env outputs of one step: the engine's own buffers (`copy=False`), or arrays
/// allocated for this call that the step writes into directly (`copy=True`: the caller owns
/// them, and no copy of the engine's buffers is made after the step).
struct StepArrays<'py> {
    obs: Bound<'py, PyArray2<f32>>,
    reward: Bound<'py, PyArray1<f32>>,
    term: Bound<'py, PyArray1<bool>>,
    trunc: Bound<'py, PyArray1<bool>>,
}

impl<'py> StepArrays<'py> {
    /// Zero-filled arrays for a step of `n` envs (the step writes every entry of all four;
    /// Rust may only write through references to initialised memory).
    fn new(py: Python<'py>, n: usize) -> PyResult<StepArrays<'py>> {
        Ok(StepArrays {
            obs: np_zeros(py, vec![n, OBS_DIM])?.into_bound(py),
            reward: np_zeros(py, vec![n])?.into_bound(py),
            term: np_zeros(py, vec![n])?.into_bound(py),
            trunc: np_zeros(py, vec![n])?.into_bound(py),
        })
    }
}

fn dict_f64(d: &Bound<'_, PyDict>, key: &str, vals: Vec<f64>, n: usize, cols: usize) -> PyResult<()> {
    let py = d.py();
    let a = PyArray1::from_vec(py, vals);
    if cols > 1 {
        d.set_item(key, a.reshape([n, cols])?)?;
    } else {
        d.set_item(key, a)?;
    }
    Ok(())
}

/// Control periods a reset of one env is counted as when sizing the groups between polls (a
/// path build and a scenario draw).
const RESET_PERIODS: u64 = 64;

/// `Ok` for a complete polled call, else the error of the signal handler that stopped it.
fn interrupted(complete: bool, err: Option<PyErr>) -> PyResult<()> {
    match (complete, err) {
        (true, _) => Ok(()),
        (false, Some(e)) => Err(e),
        (false, None) => Err(crate::errors::state_err("the call was interrupted")),
    }
}

impl Inner {
    fn build(py: Python<'_>, suite: &PySuite, num_envs: usize, kwargs: Bound<'_, PyDict>) -> PyResult<Self> {
        let mut cfg = EngineConfig::default();
        let known = ["threads", "decision_periods", "action_mode", "gain_ranges", "residual_scale", "controller", "autoreset", "reward_weights", "project_certified"];
        for (k, v) in kwargs.iter() {
            let key: String = k.extract()?;
            if !known.contains(&key.as_str()) {
                return Err(config_err(format!("<engine>: unknown argument `{key}` (known: {})", known.join(", "))));
            }
            if v.is_none() {
                continue;
            }
            let bad = |what: &str| config_err(format!("<engine>: field `{key}`: {what}"));
            match key.as_str() {
                "threads" => cfg.threads = Some(v.extract::<usize>().map_err(|_| bad("must be a positive integer or None"))?),
                "decision_periods" => cfg.decision_periods = v.extract::<u32>().map_err(|_| bad("must be a positive integer"))?,
                "action_mode" => cfg.action_mode = v.extract::<String>().map_err(|_| bad("must be a string"))?.parse().py_err()?,
                "residual_scale" => cfg.residual_scale = v.extract::<f64>().map_err(|_| bad("must be a number"))?,
                "project_certified" => cfg.project_certified = v.extract::<bool>().map_err(|_| bad("must be a bool"))?,
                "controller" => cfg.controller = v.extract::<String>().map_err(|_| bad("must be a string"))?.parse().py_err()?,
                "autoreset" => cfg.autoreset = v.extract::<String>().map_err(|_| bad("must be a string"))?.parse().py_err()?,
                "gain_ranges" => {
                    let d = v.cast::<PyDict>().map_err(|_| bad("must be a dict {gain: (low, high)}"))?;
                    for (gk, gv) in d.iter() {
                        let g: String = gk.extract()?;
                        let i = GAIN_NAMES.iter().position(|n| *n == g).ok_or_else(|| {
                            config_err(format!("<engine>: field `gain_ranges.{g}`: unknown gain (known: {})", GAIN_NAMES.join(", ")))
                        })?;
                        let pair: Vec<f64> =
                            gv.extract().map_err(|_| config_err(format!("<engine>: field `gain_ranges.{g}`: must be a pair (low, high)")))?;
                        if pair.len() != 2 {
                            return Err(config_err(format!("<engine>: field `gain_ranges.{g}`: must be a pair (low, high), got {} numbers", pair.len())));
                        }
                        let (lo, hi) = (pair[0], pair[1]);
                        cfg.ranges[i].lo = lo;
                        cfg.ranges[i].hi = hi;
                    }
                }
                "reward_weights" => {
                    let d = v.cast::<PyDict>().map_err(|_| bad("must be a dict"))?;
                    let mut w = RewardWeights::default();
                    for (wk, wv) in d.iter() {
                        let name: String = wk.extract()?;
                        let x: f64 = wv.extract().map_err(|_| config_err(format!("<engine>: field `reward_weights.{name}`: must be a number")))?;
                        match name.as_str() {
                            "cross_track" => w.cross_track = x,
                            "heading" => w.heading = x,
                            "rudder" => w.rudder = x,
                            "divergence" => w.divergence = x,
                            o => return Err(config_err(format!("<engine>: field `reward_weights.{o}`: unknown weight (cross_track, heading, rudder, divergence)"))),
                        }
                    }
                    cfg.reward = w;
                }
                _ => unreachable!(),
            }
        }
        let inner = Engine::new(suite.inner.clone(), num_envs, cfg).py_err()?;
        let n = num_envs;
        let mut input = Vec::new();
        input.try_reserve_exact(n * NUM_GAINS).map_err(|_| pyo3::exceptions::PyMemoryError::new_err(format!("<engine>: cannot allocate the input buffer of {n} envs")))?;
        Ok(Inner {
            inner,
            kwargs: kwargs.unbind(),
            obs: np_zeros(py, vec![n, OBS_DIM])?,
            final_obs: np_zeros(py, vec![n, OBS_DIM])?,
            reward: np_zeros(py, vec![n])?,
            term: np_zeros(py, vec![n])?,
            trunc: np_zeros(py, vec![n])?,
            episodes: EpisodeBuffers::new(py, n)?,
            input,
            warned_fork: false,
        })
    }

    /// `(obs, reward, terminated, truncated)` (the arrays the step wrote: [`Inner::run_step`]),
    /// plus the tuple of the [`EpisodeBuffers`] (never copied) with `episodes`.
    fn outputs<'py>(&self, py: Python<'py>, arrays: StepArrays<'py>, episodes: bool) -> PyResult<Bound<'py, PyTuple>> {
        let mut items = vec![arrays.obs.into_any(), arrays.reward.into_any(), arrays.term.into_any(), arrays.trunc.into_any()];
        if episodes {
            items.push(self.episodes.tuple(py, self.final_obs.bind(py))?.into_any());
        }
        PyTuple::new(py, items)
    }

    /// Warn once when the process forked after the thread pool started (the engine then runs
    /// serially: rayon's worker threads do not survive `fork`).
    fn warn_if_forked(&mut self, py: Python<'_>) -> PyResult<()> {
        if self.inner.is_forked() && !self.warned_fork {
            self.warned_fork = true;
            let cat = py.get_type::<pyo3::exceptions::PyRuntimeWarning>();
            PyErr::warn(
                py,
                &cat,
                c"rovtune.Engine: the process forked after the engine's thread pool started; this engine now runs serially (create engines after forking, or use the 'spawn'/'forkserver' start method, to use threads)",
                1,
            )?;
        }
        Ok(())
    }

    /// Replace any output buffer a caller made read-only (or otherwise unwritable) by a fresh one.
    fn ensure_writable(&mut self, py: Python<'_>) -> PyResult<()> {
        let n = self.inner.num_envs();
        if self.obs.bind(py).try_readwrite().is_err() {
            self.obs = np_zeros(py, vec![n, OBS_DIM])?;
        }
        if self.final_obs.bind(py).try_readwrite().is_err() {
            self.final_obs = np_zeros(py, vec![n, OBS_DIM])?;
        }
        if self.reward.bind(py).try_readwrite().is_err() {
            self.reward = np_zeros(py, vec![n])?;
        }
        if self.term.bind(py).try_readwrite().is_err() {
            self.term = np_zeros(py, vec![n])?;
        }
        if self.trunc.bind(py).try_readwrite().is_err() {
            self.trunc = np_zeros(py, vec![n])?;
        }
        Ok(())
    }

    fn run_step<'py>(&mut self, py: Python<'py>, gains: bool, fresh: bool, episodes: bool) -> PyResult<StepArrays<'py>> {
        self.warn_if_forked(py)?;
        self.ensure_writable(py)?;
        let n = self.inner.num_envs();
        if episodes {
            self.episodes.ensure_writable(py, n)?;
        }
        let eb = &self.episodes;
        let (ended, metrics, end_reason, started, scenario, seed, episode) =
            (eb.ended.bind(py).clone(), eb.metrics.bind(py).clone(), eb.end_reason.bind(py).clone(), eb.started.bind(py).clone(), eb.scenario.bind(py).clone(), eb.seed.bind(py).clone(), eb.episode.bind(py).clone());
        let mut ep_rw = if episodes {
            Some((ended.readwrite(), metrics.readwrite(), end_reason.readwrite(), started.readwrite(), scenario.readwrite(), seed.readwrite(), episode.readwrite()))
        } else {
            None
        };
        let ep_out = match ep_rw.as_mut() {
            Some((a, m, r, s, sc, se, e)) => Some(EpisodeOut {
                ended: a.as_slice_mut()?,
                metrics: m.as_slice_mut()?,
                end_reason: r.as_slice_mut()?,
                started: s.as_slice_mut()?,
                scenario: sc.as_slice_mut()?,
                seed: se.as_slice_mut()?,
                episode: e.as_slice_mut()?,
            }),
            None => None,
        };
        let arrays = if fresh { StepArrays::new(py, n)? } else { StepArrays { obs: self.obs.bind(py).clone(), reward: self.reward.bind(py).clone(), term: self.term.bind(py).clone(), trunc: self.trunc.bind(py).clone() } };
        let (obs, rew, term, trunc) = (&arrays.obs, &arrays.reward, &arrays.term, &arrays.trunc);
        let fin = self.final_obs.bind(py).clone();
        let mut obs_rw = obs.readwrite();
        let mut fin_rw = fin.readwrite();
        let mut rew_rw = rew.readwrite();
        let mut term_rw = term.readwrite();
        let mut trunc_rw = trunc.readwrite();
        let out = Outputs {
            obs: obs_rw.as_slice_mut()?,
            final_obs: fin_rw.as_slice_mut()?,
            reward: rew_rw.as_slice_mut()?,
            terminated: term_rw.as_slice_mut()?,
            truncated: trunc_rw.as_slice_mut()?,
        };
        let group = self.inner.chunks_per_poll(self.inner.config().decision_periods as u64);
        let inner = &mut self.inner;
        let input = &self.input;
        let mut err = None;
        let complete = {
            let mut poll = signal_poll(&mut err);
            py.detach(move || {
                let inp = if gains { Input::Gains(input) } else { Input::Actions(input) };
                inner.step_episodes_polled(inp, out, ep_out, &mut poll, group)
            })
            .py_err()?
        };
        interrupted(complete, err)?;
        drop((obs_rw, fin_rw, rew_rw, term_rw, trunc_rw));
        Ok(arrays)
    }
}

/// The engine methods behind the lock of [`PyEngine`].
impl Inner {
    fn num_envs(&self) -> usize {
        self.inner.num_envs()
    }
    fn obs_dim(&self) -> usize {
        OBS_DIM
    }
    fn act_dim(&self) -> usize {
        self.inner.act_dim()
    }
    fn threads(&self) -> usize {
        self.inner.threads()
    }
    fn forked(&self) -> bool {
        self.inner.is_forked()
    }
    fn suite(&self) -> PySuite {
        PySuite { inner: self.inner.suite().clone() }
    }
    fn decision_periods(&self) -> u32 {
        self.inner.config().decision_periods
    }
    fn control_steps(&self) -> u64 {
        self.inner.control_steps()
    }
    fn max_decisions(&self) -> u32 {
        self.inner.max_decisions()
    }
    fn control_period(&self) -> f64 {
        self.inner.control_period()
    }
    fn gain_bounds<'py>(&self, py: Python<'py>) -> (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>) {
        let r = &self.inner.action_map().ranges;
        (PyArray1::from_vec(py, r.iter().map(|g| g.lo).collect()), PyArray1::from_vec(py, r.iter().map(|g| g.hi).collect()))
    }
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.kwargs.bind(py).copy()
    }
    fn set_suite(&mut self, suite: &Bound<'_, PySuite>) -> PyResult<()> {
        self.inner.set_suite(suite.get().inner.clone()).py_err()
    }
    fn reset<'py>(&mut self, py: Python<'py>, seeds: Option<Bound<'py, PyAny>>, mask: Option<Bound<'py, PyAny>>, copy: bool) -> PyResult<Bound<'py, PyAny>> {
        let n = self.inner.num_envs();
        let seeds: Option<Vec<u64>> = match seeds {
            None => None,
            Some(s) if s.is_none() => None,
            Some(s) => {
                let v: Vec<i128> = s.extract().map_err(|_| action_err(format!("argument `seeds`: expected {n} non-negative integers")))?;
                if v.len() != n {
                    return Err(action_err(format!("argument `seeds`: expected {n} seeds, got {}", v.len())));
                }
                if let Some(bad) = v.iter().find(|x| **x < 0 || **x > u64::MAX as i128) {
                    return Err(action_err(format!("argument `seeds`: {bad} is not a valid seed (0 .. 2^64-1)")));
                }
                Some(v.into_iter().map(|x| x as u64).collect())
            }
        };
        let mask: Option<Vec<bool>> = match mask {
            None => None,
            Some(m) if m.is_none() => None,
            Some(m) => {
                let v: Vec<bool> = m.extract().map_err(|_| action_err(format!("argument `mask`: expected {n} booleans")))?;
                Some(v)
            }
        };
        self.warn_if_forked(py)?;
        self.ensure_writable(py)?;
        // every row is written (masked or not), so copy=True needs no buffer of the engine's
        let obs = if copy { np_zeros(py, vec![n, OBS_DIM])?.into_bound(py) } else { self.obs.bind(py).clone() };
        {
            let mut rw = obs.readwrite();
            let o = rw.as_slice_mut()?;
            let group = self.inner.chunks_per_poll(RESET_PERIODS);
            let inner = &mut self.inner;
            let mut err = None;
            let complete = {
                let mut poll = signal_poll(&mut err);
                py.detach(|| inner.reset_polled(seeds.as_deref(), None, mask.as_deref(), o, &mut poll, group)).py_err()?
            };
            interrupted(complete, err)?;
        }
        Ok(obs.into_any())
    }
    fn step<'py>(&mut self, py: Python<'py>, actions: &Bound<'py, PyAny>, copy: bool, episodes: bool) -> PyResult<Bound<'py, PyTuple>> {
        let (n, d) = (self.inner.num_envs(), self.inner.act_dim());
        read_matrix(actions, "actions", n, d, &mut self.input)?;
        let arrays = self.run_step(py, false, copy, episodes)?;
        self.outputs(py, arrays, episodes)
    }
    fn step_gains<'py>(&mut self, py: Python<'py>, gains: &Bound<'py, PyAny>, copy: bool, episodes: bool) -> PyResult<Bound<'py, PyTuple>> {
        let n = self.inner.num_envs();
        read_matrix(gains, "gains", n, NUM_GAINS, &mut self.input)?;
        let arrays = self.run_step(py, true, copy, episodes)?;
        self.outputs(py, arrays, episodes)
    }
    fn run_gains(&mut self, py: Python<'_>, gains: &Bound<'_, PyAny>) -> PyResult<()> {
        let n = self.inner.num_envs();
        read_matrix(gains, "gains", n, NUM_GAINS, &mut self.input)?;
        self.warn_if_forked(py)?;
        let samples = self.inner.suite().samples() as u64;
        let group = self.inner.chunks_per_poll(samples.min(POLL_SLICE));
        let inner = &mut self.inner;
        let input = &self.input;
        let mut err = None;
        let complete = {
            let mut poll = signal_poll(&mut err);
            py.detach(move || inner.run_gains_polled(input, POLL_SLICE, &mut poll, group)).py_err()?
        };
        interrupted(complete, err)
    }
    fn final_obs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.final_obs.bind(py).call_method0("copy")
    }
    fn observe<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let n = self.inner.num_envs();
        let mut v = vec![0f32; n * OBS_DIM];
        self.inner.observe(&mut v).py_err()?;
        PyArray1::from_vec(py, v).reshape([n, OBS_DIM])
    }
    fn done<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        PyArray1::from_vec(py, self.inner.status().iter().map(|s| s.done).collect())
    }
    fn episode_metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let n = self.inner.num_envs();
        let rows = self.inner.last_metrics();
        for (j, name) in METRIC_NAMES.iter().enumerate() {
            dict_f64(&d, name, rows.iter().map(|r| r[j]).collect(), n, 1)?;
        }
        Ok(d)
    }
    fn running_metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let n = self.inner.num_envs();
        let rows = self.inner.running_metrics();
        for (j, name) in METRIC_NAMES.iter().enumerate() {
            dict_f64(&d, name, rows.iter().map(|r| r[j]).collect(), n, 1)?;
        }
        Ok(d)
    }
    fn scenarios<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let n = self.inner.num_envs();
        let rows = self.inner.scenario_rows();
        for (j, name) in SCENARIO_NAMES.iter().enumerate() {
            dict_f64(&d, name, rows.iter().map(|r| r.values[j]).collect(), n, 1)?;
        }
        d.set_item("seed", PyArray1::from_vec(py, rows.iter().map(|r| r.seed).collect()))?;
        d.set_item("episode", PyArray1::from_vec(py, rows.iter().map(|r| r.episode).collect()))?;
        Ok(d)
    }
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let n = self.inner.num_envs();
        let st = self.inner.status();
        dict_f64(&d, "time", st.iter().map(|s| s.time).collect(), n, 1)?;
        d.set_item("decision", PyArray1::from_vec(py, st.iter().map(|s| s.decision as i64).collect()))?;
        d.set_item("end_reason", PyArray1::from_vec(py, st.iter().map(|s| s.end_reason as i64).collect()))?;
        d.set_item("last_end_reason", PyArray1::from_vec(py, st.iter().map(|s| s.last_end_reason as i64).collect()))?;
        d.set_item("certified", PyArray1::from_vec(py, st.iter().map(|s| s.certified).collect()))?;
        d.set_item("gains", self.gains(py)?)?;
        Ok(d)
    }
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let n = self.inner.num_envs();
        let st = self.inner.status();
        let cols: [StatusColumn; 8] =
            [("x", |s| s.x), ("y", |s| s.y), ("psi", |s| s.psi), ("u", |s| s.u), ("v", |s| s.v), ("r", |s| s.r), ("s", |s| s.s), ("time", |s| s.time)];
        for (name, f) in cols {
            dict_f64(&d, name, st.iter().map(f).collect(), n, 1)?;
        }
        let cur = self.inner.current_samples();
        for (j, name) in ["l_t", "l_n", "heading_error", "u_cmd", "current_x", "current_y"].iter().enumerate() {
            dict_f64(&d, name, cur.iter().map(|r| r[j]).collect(), n, 1)?;
        }
        Ok(d)
    }
    fn gains<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = self.inner.num_envs();
        let v: Vec<f64> = self.inner.gains().iter().flatten().copied().collect();
        PyArray1::from_vec(py, v).reshape([n, NUM_GAINS])
    }
    fn map_actions<'py>(&self, py: Python<'py>, actions: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let d = self.inner.act_dim();
        let shape: Vec<usize> = actions.getattr("shape").and_then(|s| s.extract()).map_err(|_| action_err("argument `actions`: expected a numpy array"))?;
        if shape.is_empty() || shape.len() > 2 {
            return Err(action_err(format!("argument `actions`: expected shape ({d},) or (N, {d}), got {shape:?}")));
        }
        let rows = if shape.len() == 1 { 1 } else { shape[0] };
        let mut buf = Vec::new();
        read_matrix(actions, "actions", rows, d, &mut buf)?;
        if let Some(i) = buf.iter().position(|v| !v.is_finite()) {
            return Err(action_err(format!("argument `actions`: value {} at flat index {i} is not finite", buf[i])));
        }
        let map = self.inner.action_map();
        let mut out = Vec::with_capacity(rows * NUM_GAINS);
        for r in 0..rows {
            let mut g = [0.0; NUM_GAINS];
            map.map(&buf[r * d..(r + 1) * d], &mut g);
            out.extend_from_slice(&g);
        }
        let a = PyArray1::from_vec(py, out);
        if shape.len() == 1 {
            Ok(a.into_any())
        } else {
            Ok(a.reshape([rows, NUM_GAINS])?.into_any())
        }
    }
    fn path_points<'py>(&self, py: Python<'py>, env: i64, n: i64) -> PyResult<Bound<'py, PyArray2<f64>>> {
        if env < 0 || n < 2 {
            return Err(action_err(format!("arguments `env`, `n`: need 0 <= env < num_envs and n >= 2, got env={env}, n={n}")));
        }
        let (env, n) = (env as usize, n as usize);
        let pts = self.inner.path_points(env, n).py_err()?;
        let flat: Vec<f64> = pts.iter().flat_map(|p| [p[0], p[1]]).collect();
        PyArray1::from_vec(py, flat).reshape([n, 2])
    }
    fn close(&mut self) {
        self.inner.close();
    }
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let f = py.import("rovtune._core")?.getattr("_engine_from_state")?;
        let snap = self.inner.snapshot().py_err()?;
        let suite = PySuite { inner: self.inner.suite().clone() };
        let args = (suite, self.inner.num_envs(), self.kwargs.bind(py).copy()?, PyBytes::new(py, &snap));
        PyTuple::new(py, [f.into_any(), args.into_pyobject(py)?.into_any()])
    }
    fn __repr__(&self) -> String {
        format!("Engine(suite={:?}, num_envs={}, threads={})", self.inner.suite().name, self.inner.num_envs(), self.inner.threads())
    }
}

#[pymethods]
impl PyEngine {
    #[new]
    #[pyo3(signature = (suite, num_envs, **kwargs))]
    fn new(py: Python<'_>, suite: &Bound<'_, PySuite>, num_envs: &Bound<'_, PyAny>, kwargs: Option<Bound<'_, PyDict>>) -> PyResult<Self> {
        let num_envs: i64 = num_envs
            .extract()
            .map_err(|_| config_err(format!("<engine>: field `num_envs`: must be an integer in [1, 2^26], got {}", num_envs.repr().map(|r| r.to_string()).unwrap_or_default())))?;
        if num_envs < 1 {
            return Err(config_err(format!("<engine>: field `num_envs`: must be >= 1, got {num_envs}")));
        }
        // own a deep copy: later changes to the caller's dicts must not reach config() or pickles
        let kwargs = match kwargs {
            Some(k) => py.import("copy")?.getattr("deepcopy")?.call1((k,))?.cast_into::<PyDict>()?,
            None => PyDict::new(py),
        };
        Ok(PyEngine::wrap(Inner::build(py, suite.get(), num_envs as usize, kwargs)?))
    }
    #[getter]
    fn num_envs(&self) -> PyResult<usize> {
        Ok(self.lock()?.num_envs())
    }
    #[getter]
    fn obs_dim(&self) -> PyResult<usize> {
        Ok(self.lock()?.obs_dim())
    }
    #[getter]
    fn act_dim(&self) -> PyResult<usize> {
        Ok(self.lock()?.act_dim())
    }
    #[getter]
    fn threads(&self) -> PyResult<usize> {
        Ok(self.lock()?.threads())
    }
    #[getter]
    fn forked(&self) -> PyResult<bool> {
        Ok(self.lock()?.forked())
    }
    #[getter]
    fn suite(&self) -> PyResult<PySuite> {
        Ok(self.lock()?.suite())
    }
    #[getter]
    fn decision_periods(&self) -> PyResult<u32> {
        Ok(self.lock()?.decision_periods())
    }
    #[getter]
    fn control_steps(&self) -> PyResult<u64> {
        Ok(self.lock()?.control_steps())
    }
    #[getter]
    fn max_decisions(&self) -> PyResult<u32> {
        Ok(self.lock()?.max_decisions())
    }
    #[getter]
    fn control_period(&self) -> PyResult<f64> {
        Ok(self.lock()?.control_period())
    }
    /// Bytes of simulation state per environment (without its path).
    #[staticmethod]
    fn state_bytes_per_env() -> usize {
        Engine::state_bytes_per_env()
    }

    fn gain_bounds<'py>(&self, py: Python<'py>) -> PyResult<Bounds<'py>> {
        Ok(self.lock()?.gain_bounds(py))
    }

    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.lock()?.config(py)
    }

    fn set_suite(&self, suite: &Bound<'_, PySuite>) -> PyResult<()> {
        self.lock()?.set_suite(suite)
    }
    #[pyo3(signature = (seeds = None, mask = None, *, copy = true))]
    fn reset<'py>(&self, py: Python<'py>, seeds: Option<Bound<'py, PyAny>>, mask: Option<Bound<'py, PyAny>>, copy: bool) -> PyResult<Bound<'py, PyAny>> {
        self.lock()?.reset(py, seeds, mask, copy)
    }
    #[pyo3(signature = (actions, *, copy = true, episodes = false))]
    fn step<'py>(&self, py: Python<'py>, actions: &Bound<'py, PyAny>, copy: bool, episodes: bool) -> PyResult<Bound<'py, PyTuple>> {
        self.lock()?.step(py, actions, copy, episodes)
    }
    #[pyo3(signature = (gains, *, copy = true, episodes = false))]
    fn step_gains<'py>(&self, py: Python<'py>, gains: &Bound<'py, PyAny>, copy: bool, episodes: bool) -> PyResult<Bound<'py, PyTuple>> {
        self.lock()?.step_gains(py, gains, copy, episodes)
    }

    fn run_gains(&self, py: Python<'_>, gains: &Bound<'_, PyAny>) -> PyResult<()> {
        self.lock()?.run_gains(py, gains)
    }

    fn final_obs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.lock()?.final_obs(py)
    }

    fn observe<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        self.lock()?.observe(py)
    }

    fn done<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<bool>>> {
        Ok(self.lock()?.done(py))
    }

    fn episode_metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.lock()?.episode_metrics(py)
    }

    fn running_metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.lock()?.running_metrics(py)
    }

    fn scenarios<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.lock()?.scenarios(py)
    }

    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.lock()?.info(py)
    }

    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.lock()?.state(py)
    }

    fn gains<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        self.lock()?.gains(py)
    }

    fn map_actions<'py>(&self, py: Python<'py>, actions: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        self.lock()?.map_actions(py, actions)
    }
    #[pyo3(signature = (env, n = 256))]
    fn path_points<'py>(&self, py: Python<'py>, env: i64, n: i64) -> PyResult<Bound<'py, PyArray2<f64>>> {
        self.lock()?.path_points(py, env, n)
    }

    fn close(&self) -> PyResult<()> {
        self.lock()?.close();
        Ok(())
    }

    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        self.lock()?.__reduce__(py)
    }

    fn __repr__(&self) -> String {
        match self.lock() {
            Ok(s) => s.__repr__(),
            Err(_) => "Engine(<in use>)".into(),
        }
    }
}

/// Unpickle an engine: rebuild from its arguments, then restore the state.
#[pyfunction]
pub fn _engine_from_state(py: Python<'_>, suite: &Bound<'_, PySuite>, num_envs: usize, kwargs: Bound<'_, PyDict>, state: &[u8]) -> PyResult<PyEngine> {
    let mut e = Inner::build(py, suite.get(), num_envs, kwargs)?;
    e.inner.restore(state).py_err()?;
    Ok(PyEngine::wrap(e))
}
