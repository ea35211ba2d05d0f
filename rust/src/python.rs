//! The one binding layer: converts numpy arrays, validates, releases the GIL
//! and calls the kernel. The public field functions are these pyfunctions
//! themselves (python/dangerfield/field.py re-exports them; their doc
//! comments are the Python docstrings), so every check a user can trip is
//! here, with a message that names the argument. A float64 ndarray is read
//! in place; anything else (lists, other dtypes, ndarray subclasses such as
//! masked arrays) goes through `dangerfield.field._as_float_array` first.
//!
//! Two rules hold for every entry point:
//!
//! * What is validated is what is computed on. Another Python thread may
//!   write to an argument while a call reads it (numpy's own loops run
//!   without the GIL), so every number is copied once, the copy is checked
//!   and the kernel runs on that copy. The field points are copied a block
//!   at a time ([`BLOCK`]) into one reused buffer, which also bounds the
//!   memory a call needs beyond its output.
//! * No panic crosses into Python: each body runs under [`guarded`], which
//!   turns a panic (a bug, should one ever happen) into a RuntimeError that
//!   says so, instead of pyo3's PanicException, a BaseException that
//!   `except Exception` does not catch.

use std::any::Any;
use std::borrow::Cow;
use std::marker::PhantomData;
use std::panic::{self, AssertUnwindSafe};

use numpy::ndarray::{ArrayView1, ArrayView2};
use numpy::npyffi::{self, NPY_TYPES, PY_ARRAY_API};
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyFloat, PyString};
use rayon::prelude::*;

use crate::batch;
use crate::chain;
use crate::kernel::{self, Link, Params};
use crate::obstacle::{Obstacle, Warm};
use crate::states;

mod controller;

pub(crate) fn value_error<T>(msg: String) -> PyResult<T> {
    Err(PyValueError::new_err(msg))
}

/// Runs an entry point's body; a panic in it (on this thread or in the
/// thread pool) becomes a RuntimeError naming the function.
pub(crate) fn guarded<T>(func: &str, body: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match panic::catch_unwind(AssertUnwindSafe(body)) {
        Ok(result) => result,
        Err(payload) => Err(internal_error(func, payload.as_ref())),
    }
}

#[cold]
fn internal_error(func: &str, payload: &(dyn Any + Send)) -> PyErr {
    let what = if let Some(s) = payload.downcast_ref::<&str>() {
        s
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.as_str()
    } else {
        "a panic without a message"
    };
    PyRuntimeError::new_err(format!(
        "internal error in dangerfield.{func}, a bug in dangerfield (please report it with \
         the arguments of the call): {what}"
    ))
}

/// Python's repr of a float (`0.1`, `1e-05`, `-562949953421312.2`, `nan`),
/// from Python itself: Rust's shortest round-trip digits break a tie
/// between two equally near candidates the other way (…312.3 there).
fn py_repr(x: f64) -> String {
    Python::attach(|py| match PyFloat::new(py, x).repr() {
        Ok(s) => s.to_string(),
        Err(_) => x.to_string(),
    })
}

/// Python's repr of a shape tuple: (), (4,), (3, 2).
pub(crate) fn shape_repr(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => {
            let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
            format!("({})", dims.join(", "))
        }
    }
}

/// A float64 array argument, as numpy gave it or as converted.
struct Arg<'py> {
    /// The array `view` reads, held for the call.
    _array: Bound<'py, PyAny>,
    view: View<'py>,
}

enum View<'py> {
    One(Raw<'py, 1>),
    Two(Raw<'py, 2>),
    /// Another number of dimensions: only its shape matters (for the error).
    Other(Vec<usize>),
}

impl Arg<'_> {
    fn shape(&self) -> String {
        match &self.view {
            View::One(a) => shape_repr(&a.shape),
            View::Two(a) => shape_repr(&a.shape),
            View::Other(s) => shape_repr(s),
        }
    }
}

/// A float64 ndarray of D dimensions, read where numpy holds it: its data
/// pointer, shape and byte strides, taken from the array object itself.
/// Neither numpy's borrow table nor an ndarray view is built, nor numpy's
/// dtype comparison made: for a control loop's single call that bookkeeping
/// was a large part of the call.
///
/// The array stays alive while the `Arg` holding this lives (and this is
/// only lent out of it), but other Python threads may write to it while it
/// is read, with or without the GIL, as they may while any of numpy's own
/// GIL-free loops reads it. So each number is read once, into a copy, and
/// only the copy is checked and used (`Points::copy_checked`, `link_rows`,
/// `vec3`). Every argument is converted (the only Python code a call runs)
/// before the first number is read.
struct Raw<'py, const D: usize> {
    data: *const u8,
    shape: [usize; D],
    strides: [isize; D],
    _array: PhantomData<&'py f64>,
}

// SAFETY: only ever read, as plain numbers (the kernel's threads read the
// field points while the GIL is released, as they read a numpy view).
unsafe impl<const D: usize> Send for Raw<'_, D> {}
unsafe impl<const D: usize> Sync for Raw<'_, D> {}

impl<const D: usize> Raw<'_, D> {
    /// The number at `at`, each index below the shape's.
    #[inline(always)]
    fn at(&self, at: [usize; D]) -> f64 {
        debug_assert!(at.iter().zip(&self.shape).all(|(i, n)| i < n));
        let off: isize = (0..D).map(|d| at[d] as isize * self.strides[d]).sum();
        // SAFETY: an element of the array (the index is in its shape, the
        // strides are numpy's), a float64 (`typed` checked the dtype), read
        // unaligned because numpy allows unaligned arrays.
        unsafe { self.data.offset(off).cast::<f64>().read_unaligned() }
    }
}

impl Raw<'_, 1> {
    /// The (3,) vector, copied (unchecked); None for another length.
    fn vec3(&self) -> Option<[f64; 3]> {
        (self.shape[0] == 3).then(|| [self.at([0]), self.at([1]), self.at([2])])
    }
}

impl Raw<'_, 2> {
    /// Row i (i < shape[0]) of an (n, 3) array, copied (unchecked).
    #[inline(always)]
    fn row3(&self, i: usize) -> [f64; 3] {
        if self.strides[1] == 8 {
            // SAFETY: the row's three numbers lie next to each other.
            unsafe {
                let row = self.data.offset(i as isize * self.strides[0]);
                row.cast::<[f64; 3]>().read_unaligned()
            }
        } else {
            [self.at([i, 0]), self.at([i, 1]), self.at([i, 2])]
        }
    }

    /// Rows lo..hi (≤ shape[0]) of an (n, 3) array appended to `out`.
    fn copy_rows(&self, lo: usize, hi: usize, out: &mut Vec<[f64; 3]>) {
        const ROW: isize = 3 * 8;
        if self.strides != [ROW, 8] {
            out.extend((lo..hi).map(|i| self.row3(i)));
            return;
        }
        out.reserve(hi - lo);
        // SAFETY: C-contiguous rows: rows lo..hi are the (hi − lo)·24 bytes
        // from row lo, copied as bytes (the array may be unaligned) into
        // the room just reserved, which then holds hi − lo rows.
        unsafe {
            let src = self.data.offset(lo as isize * ROW);
            let dst = out.as_mut_ptr().add(out.len()).cast::<u8>();
            std::ptr::copy_nonoverlapping(src, dst, (hi - lo) * ROW as usize);
            out.set_len(out.len() + hi - lo);
        }
    }
}

static AS_FLOAT_ARRAY: PyOnceLock<Py<PyAny>> = PyOnceLock::new();

/// The argument as a `Raw` of one or two dimensions if it is an exact
/// ndarray of native-order float64 (anything else is converted first).
fn typed<'py>(obj: &Bound<'py, PyAny>) -> Option<Arg<'py>> {
    if !obj.is_exact_instance_of::<PyUntypedArray>() {
        return None;
    }
    let native = if cfg!(target_endian = "little") {
        b'<'
    } else {
        b'>'
    };
    // SAFETY: an ndarray, so a PyArrayObject whose descr, dimensions and
    // strides numpy keeps valid while the array lives (the descriptor's
    // byteorder and type_num have the same place in numpy 1 and 2).
    unsafe {
        let a = obj.as_ptr().cast::<npyffi::PyArrayObject>();
        let d = &*(*a).descr;
        let order = d.byteorder as u8;
        if d.type_num != NPY_TYPES::NPY_DOUBLE as std::os::raw::c_int
            || !(order == b'=' || order == native)
        {
            return None;
        }
        let dim = |i: usize| *(*a).dimensions.add(i) as usize;
        let stride = |i: usize| *(*a).strides.add(i);
        let data = (*a).data as *const u8;
        let view = match (*a).nd {
            1 => View::One(Raw {
                data,
                shape: [dim(0)],
                strides: [stride(0)],
                _array: PhantomData,
            }),
            2 => View::Two(Raw {
                data,
                shape: [dim(0), dim(1)],
                strides: [stride(0), stride(1)],
                _array: PhantomData,
            }),
            _ => return None,
        };
        Some(Arg {
            _array: obj.clone(),
            view,
        })
    }
}

/// The argument as a float64 array: in place if it is a plain float64
/// ndarray already, else through `dangerfield.field._as_float_array` (which
/// raises the ValueError naming the argument for anything that is not an
/// array of real numbers, and for a masked array, whose mask the field would
/// ignore).
fn arg<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Arg<'py>> {
    // Exactly an ndarray: a subclass (numpy.ma above all) is numpy's to
    // convert, or to refuse.
    if let Some(a) = typed(obj) {
        return Ok(a);
    }
    let py = obj.py();
    let convert = AS_FLOAT_ARRAY.import(py, "dangerfield.field", "_as_float_array")?;
    let arr = convert.call1((obj, name))?;
    if let Some(a) = typed(&arr) {
        return Ok(a);
    }
    let shape = arr.cast::<PyUntypedArray>()?.shape().to_vec();
    Ok(Arg {
        _array: arr,
        view: View::Other(shape),
    })
}

/// Where a non-finite number was found: (i,) of a vector, (i, j) of rows,
/// or the full index of an array of any shape.
#[derive(Clone)]
enum At {
    Vector(usize),
    Row(usize, usize),
    Index(Vec<usize>),
}

/// A non-finite number in the copy of an argument.
struct NonFinite {
    name: &'static str,
    at: At,
    value: f64,
}

impl From<NonFinite> for PyErr {
    #[cold]
    fn from(e: NonFinite) -> PyErr {
        let at = match e.at {
            At::Vector(j) => format!("({j},)"),
            At::Row(i, j) => format!("({i}, {j})"),
            At::Index(at) => {
                let at: Vec<String> = at.iter().map(|i| i.to_string()).collect();
                format!("({})", at.join(", "))
            }
        };
        PyValueError::new_err(format!(
            "{} must be finite, got {} at index {at}",
            e.name,
            py_repr(e.value)
        ))
    }
}

/// Whether every number is finite: one branch-free pass. 0·x is ±0 for a
/// finite x and NaN for ±inf or NaN, and a sum of zeros stays 0, so eight
/// independent sums of 0·x tell, in a loop the compiler vectorises (a fold
/// of `is_finite` took about five instructions a number).
#[inline]
fn all_finite(xs: &[f64]) -> bool {
    let mut acc = [0.0f64; 8];
    let chunks = xs.chunks_exact(8);
    let tail = chunks.remainder();
    for c in chunks {
        for (a, x) in acc.iter_mut().zip(c) {
            *a += x * 0.0;
        }
    }
    for (a, x) in acc.iter_mut().zip(tail) {
        *a += x * 0.0;
    }
    acc.iter().sum::<f64>() == 0.0
}

/// The first non-finite number of `rows` (a copy), rows numbered from
/// `first`; `vector` for a single (3,) argument.
fn check_rows(
    rows: &[[f64; 3]],
    name: &'static str,
    first: usize,
    vector: bool,
) -> Result<(), NonFinite> {
    if all_finite(rows.as_flattened()) {
        return Ok(());
    }
    first_non_finite(rows, name, first, vector)
}

#[cold]
fn first_non_finite(
    rows: &[[f64; 3]],
    name: &'static str,
    first: usize,
    vector: bool,
) -> Result<(), NonFinite> {
    for (i, row) in rows.iter().enumerate() {
        if let Some(j) = row.iter().position(|x| !x.is_finite()) {
            let at = if vector {
                At::Vector(j)
            } else {
                At::Row(first + i, j)
            };
            return Err(NonFinite {
                name,
                at,
                value: row[j],
            });
        }
    }
    Ok(())
}

/// Rows of an (n, 3) array argument, copied and checked finite.
fn rows3(a: ArrayView2<'_, f64>, name: &'static str, what: &str) -> PyResult<Vec<[f64; 3]>> {
    if a.ncols() != 3 {
        return value_error(format!(
            "{name} must have shape {what}, got ({}, {})",
            a.nrows(),
            a.ncols()
        ));
    }
    let mut rows = Vec::with_capacity(a.nrows());
    copy_rows(a, &mut rows);
    check_rows(&rows, name, 0, false)?;
    Ok(rows)
}

/// Appends the rows of an (n, 3) view to `out`.
fn copy_rows(a: ArrayView2<'_, f64>, out: &mut Vec<[f64; 3]>) {
    match a.as_slice() {
        Some(flat) => out.extend(flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]])),
        None => out.extend(a.rows().into_iter().map(|r| [r[0], r[1], r[2]])),
    }
}

/// A finite 3-vector argument.
fn vec3(obj: &Bound<'_, PyAny>, name: &'static str) -> PyResult<[f64; 3]> {
    let a = arg(obj, name)?;
    match &a.view {
        View::One(v) => match v.vec3() {
            Some(v) => {
                check_rows(&[v], name, 0, true)?;
                Ok(v)
            }
            None => value_error(format!("{name} must have shape (3,), got {}", a.shape())),
        },
        _ => value_error(format!("{name} must have shape (3,), got {}", a.shape())),
    }
}

/// Field points per block. A block is copied (and checked) into one
/// buffer and evaluated there, so a call holds its output, one block
/// (1.5 MiB) and, for the gradient, its results (2 MiB), whatever the batch
/// size. A block is large enough for the batch functions to spread it over
/// the threads with any number of links (it exceeds their threading
/// threshold even for one link), and each block costs one fork-join.
const BLOCK: usize = 1 << 16;

/// The field points of a call, read where numpy holds them: (N, 3) rows,
/// or one (3,) point (the result is then a float or a (3,) array).
enum Points<'a> {
    Rows(&'a Raw<'a, 2>),
    One([f64; 3]),
}

impl Points<'_> {
    fn new<'a>(a: &'a Arg<'_>) -> PyResult<Points<'a>> {
        let bad = || {
            value_error(format!(
                "points must have shape (N, 3) or (3,), got {}",
                a.shape()
            ))
        };
        match &a.view {
            View::Two(m) if m.shape[1] == 3 => Ok(Points::Rows(m)),
            View::Two(_) => bad(),
            View::One(v) => match v.vec3() {
                Some(p) => Ok(Points::One(p)),
                None => bad(),
            },
            View::Other(_) => bad(),
        }
    }

    fn len(&self) -> usize {
        match self {
            Points::Rows(v) => v.shape[0],
            Points::One(_) => 1,
        }
    }

    fn single(&self) -> bool {
        matches!(self, Points::One(_))
    }

    /// Points lo..hi copied into `buf`, and the copy checked finite.
    fn copy_checked(&self, lo: usize, hi: usize, buf: &mut Vec<[f64; 3]>) -> Result<(), NonFinite> {
        buf.clear();
        match self {
            Points::One(p) => buf.push(*p),
            Points::Rows(v) => v.copy_rows(lo, hi, buf),
        }
        check_rows(buf, "points", lo, self.single())
    }

    /// Calls `f(lo, block)` on each block of points, in order, each copied
    /// and checked first; stops at the first block with a non-finite number.
    fn by_blocks(&self, mut f: impl FnMut(usize, &[[f64; 3]])) -> Result<(), NonFinite> {
        let n = self.len();
        let mut buf = Vec::with_capacity(n.min(BLOCK));
        for lo in (0..n).step_by(BLOCK) {
            self.copy_checked(lo, (lo + BLOCK).min(n), &mut buf)?;
            f(lo, &buf);
        }
        Ok(())
    }
}

/// One of r_a, v_a, r_b, v_b, read in place: (L, 3) rows, a (3,) vector
/// (one link) or a (0,) array (no link). Its numbers are checked once
/// copied (`link_rows`).
enum LinkRows<'a> {
    Rows(&'a Raw<'a, 2>),
    One([f64; 3]),
    Empty,
}

impl LinkRows<'_> {
    fn new<'a>(a: &'a Arg<'_>, name: &str) -> PyResult<LinkRows<'a>> {
        let bad = || value_error(format!("{name} must have shape (L, 3), got {}", a.shape()));
        match &a.view {
            View::Two(m) if m.shape[1] == 3 => Ok(LinkRows::Rows(m)),
            View::Two(_) => bad(),
            View::One(v) if v.shape[0] == 0 => Ok(LinkRows::Empty),
            View::One(v) => match v.vec3() {
                Some(v) => Ok(LinkRows::One(v)),
                None => bad(),
            },
            View::Other(_) => bad(),
        }
    }

    fn len(&self) -> usize {
        match self {
            LinkRows::Rows(v) => v.shape[0],
            LinkRows::One(_) => 1,
            LinkRows::Empty => 0,
        }
    }

    /// Its rows into column `k` of `out` (one per row).
    fn copy_into(&self, out: &mut [[[f64; 3]; 4]], k: usize) {
        match self {
            LinkRows::Rows(v) => {
                for (i, o) in out.iter_mut().enumerate() {
                    o[k] = v.row3(i);
                }
            }
            LinkRows::One(r) => out[0][k] = *r,
            LinkRows::Empty => {}
        }
    }
}

const LINK_NAMES: [&str; 4] = ["r_a", "v_a", "r_b", "v_b"];

/// The rows (r_a, v_a, r_b, v_b) of a chain's links from its four converted
/// (L, 3) arguments, copied, then checked finite.
fn link_rows(args: &[Arg<'_>; 4]) -> PyResult<Vec<[[f64; 3]; 4]>> {
    let rows = [
        LinkRows::new(&args[0], LINK_NAMES[0])?,
        LinkRows::new(&args[1], LINK_NAMES[1])?,
        LinkRows::new(&args[2], LINK_NAMES[2])?,
        LinkRows::new(&args[3], LINK_NAMES[3])?,
    ];
    let n = rows[0].len();
    for (name, r) in LINK_NAMES.iter().zip(&rows).skip(1) {
        if r.len() != n {
            return value_error(format!(
                "{name} must have the same number of links as r_a ({n}), got {}",
                r.len()
            ));
        }
    }
    // An argument at a time: one test of its kind, then a loop over rows.
    // (Not `vec![zeros; n]`: a zeroed allocation is calloc's, which glibc
    // serves from its slow path.)
    let mut copy = Vec::with_capacity(n);
    copy.resize(n, [[0.0; 3]; 4]);
    for (k, r) in rows.iter().enumerate() {
        r.copy_into(&mut copy, k);
    }
    // One pass over all the numbers: a row at a time (check, then a result
    // per row) cost a single call more than its links' set-up.
    if !all_finite(copy.as_flattened().as_flattened()) {
        let vector = rows.map(|r| matches!(r, LinkRows::One(_)));
        first_non_finite_link(&copy, vector)?;
    }
    Ok(copy)
}

/// The first non-finite number of the links' copy, argument by argument
/// (all of r_a before v_a, ...), as each argument was given.
#[cold]
fn first_non_finite_link(rows: &[[[f64; 3]; 4]], vector: [bool; 4]) -> Result<(), NonFinite> {
    for (k, name) in LINK_NAMES.iter().enumerate() {
        if let Some((i, value)) = first_non_finite_of(rows, k) {
            let at = if vector[k] {
                At::Vector(i)
            } else {
                At::Row(i / 3, i % 3)
            };
            return Err(NonFinite { name, at, value });
        }
    }
    Ok(())
}

/// The first non-finite number of argument `k` (r_a, v_a, r_b or v_b) in
/// a copy of link rows: its position among that argument's numbers, in C
/// order, and its value.
fn first_non_finite_of(rows: &[[[f64; 3]; 4]], k: usize) -> Option<(usize, f64)> {
    rows.iter().enumerate().find_map(|(i, r)| {
        let c = r[k].iter().position(|x| !x.is_finite())?;
        Some((3 * i + c, r[k][c]))
    })
}

/// A real-number parameter as Python gave it: anything Python's float() of
/// a number accepts, or (kept for `check_params`' message, which names the
/// argument) the repr of what it was instead.
enum Number {
    Value(f64),
    Invalid(String),
}

impl<'a, 'py> FromPyObject<'a, 'py> for Number {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Number> {
        if let Ok(f) = obj.cast::<PyFloat>() {
            return Ok(Number::Value(f.value()));
        }
        if !obj.is_instance_of::<PyString>() {
            if let Ok(v) = obj.extract::<f64>() {
                return Ok(Number::Value(v));
            }
        }
        Ok(Number::Invalid(obj.repr()?.to_string()))
    }
}

impl Number {
    fn value(&self, name: &str) -> PyResult<f64> {
        match self {
            Number::Value(v) => Ok(*v),
            Number::Invalid(r) => value_error(format!("{name} must be a real number, got {r}")),
        }
    }
}

/// The `weighting` argument: "parameter" (eq. 12), "length" (eq. 2), or the
/// repr of anything else (for the error).
enum Weighting {
    Parameter,
    Length,
    Invalid(String),
}

impl<'a, 'py> FromPyObject<'a, 'py> for Weighting {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Weighting> {
        if let Ok(s) = obj.cast::<PyString>() {
            match s.to_cow().as_deref() {
                Ok("parameter") => return Ok(Weighting::Parameter),
                Ok("length") => return Ok(Weighting::Length),
                _ => {}
            }
        }
        Ok(Weighting::Invalid(obj.repr()?.to_string()))
    }
}

/// Checks the parameters of eq. (11).
pub(crate) fn check_params(
    k1: f64,
    k2: f64,
    gamma: f64,
    length_weighted: bool,
) -> PyResult<Params> {
    for (name, v) in [("k1", k1), ("k2", k2), ("gamma", gamma)] {
        if !v.is_finite() {
            return value_error(format!("{name} must be finite, got {}", py_repr(v)));
        }
    }
    if k1 < 0.0 {
        return value_error(format!("k1 must be >= 0, got {}", py_repr(k1)));
    }
    if k2 < 0.0 {
        return value_error(format!("k2 must be >= 0, got {}", py_repr(k2)));
    }
    if gamma < 1.0 {
        return value_error(format!(
            "gamma must be >= 1 (eq. 11; below 1 the field goes negative behind the motion), \
             got {}",
            py_repr(gamma)
        ));
    }
    Ok(Params {
        k1,
        k2,
        gamma,
        length_weighted,
    })
}

/// k1, k2, gamma and the weighting as Python gave them, validated.
fn params(k1: &Number, k2: &Number, gamma: &Number, weighting: &Weighting) -> PyResult<Params> {
    let length_weighted = match weighting {
        Weighting::Parameter => false,
        Weighting::Length => true,
        Weighting::Invalid(r) => {
            return value_error(format!(
                "weighting must be 'parameter' (eq. 12) or 'length' (eq. 2), got {r}"
            ))
        }
    };
    check_params(
        k1.value("k1")?,
        k2.value("k2")?,
        gamma.value("gamma")?,
        length_weighted,
    )
}

/// The five arguments of a chain function, converted: all of them before
/// any is read (see `Raw`).
fn chain_args<'py>(
    points: &Bound<'py, PyAny>,
    r_a: &Bound<'py, PyAny>,
    v_a: &Bound<'py, PyAny>,
    r_b: &Bound<'py, PyAny>,
    v_b: &Bound<'py, PyAny>,
) -> PyResult<(Arg<'py>, [Arg<'py>; 4])> {
    Ok((
        arg(points, "points")?,
        [
            arg(r_a, LINK_NAMES[0])?,
            arg(v_a, LINK_NAMES[1])?,
            arg(r_b, LINK_NAMES[2])?,
            arg(v_b, LINK_NAMES[3])?,
        ],
    ))
}

/// The arguments every chain function takes, validated: the points (read
/// in blocks later), the links' rows (copied), the parameters.
struct Call<'a> {
    points: Points<'a>,
    /// Each link's (r_a, v_a, r_b, v_b).
    rows: Vec<[[f64; 3]; 4]>,
    params: Params,
}

impl<'a> Call<'a> {
    fn new(
        args: &'a (Arg<'_>, [Arg<'_>; 4]),
        k1: &Number,
        k2: &Number,
        gamma: &Number,
        weighting: &Weighting,
    ) -> PyResult<Call<'a>> {
        Ok(Call {
            points: Points::new(&args.0)?,
            rows: link_rows(&args.1)?,
            params: params(k1, k2, gamma, weighting)?,
        })
    }

    fn links(&self) -> Vec<Link> {
        batch::links(&self.rows)
    }

    /// Point-link pairs.
    fn work(&self) -> usize {
        self.points.len().saturating_mul(self.rows.len())
    }
}

/// Runs the kernel without the GIL when the batch is large enough for other
/// Python threads to gain from it; a small call (a control loop's few points)
/// is cheaper holding it than releasing and re-acquiring it.
fn run_kernel<T: Send>(py: Python<'_>, work: usize, f: impl FnOnce() -> T + Send) -> T {
    if work >= 4096 {
        py.detach(f)
    } else {
        f()
    }
}

/// A fresh C-contiguous float64 array of shape `dims`, its elements not yet
/// written, or numpy's MemoryError (`PyArray::new` panics instead).
fn empty_f64<'py>(py: Python<'py>, dims: &mut [npyffi::npy_intp]) -> PyResult<Bound<'py, PyAny>> {
    // SAFETY: PyArray_New with no data pointer allocates a new array of
    // these dimensions (numpy's shapes fit npy_intp) or returns null with
    // the Python error set.
    unsafe {
        let ptr = PY_ARRAY_API.PyArray_New(
            py,
            PY_ARRAY_API.get_type_object(py, npyffi::NpyTypes::PyArray_Type),
            dims.len() as std::os::raw::c_int,
            dims.as_mut_ptr(),
            NPY_TYPES::NPY_DOUBLE as std::os::raw::c_int,
            std::ptr::null_mut(),
            std::ptr::null_mut(),
            0,
            0,
            std::ptr::null_mut(),
        );
        Bound::from_owned_ptr_or_err(py, ptr)
    }
}

/// An (n,) output array (see `empty_f64`).
fn empty1(py: Python<'_>, n: usize) -> PyResult<Bound<'_, PyArray1<f64>>> {
    // SAFETY: a float64 array of one dimension.
    Ok(unsafe { empty_f64(py, &mut [n as npyffi::npy_intp])?.cast_into_unchecked() })
}

/// An (n, 3) output array (see `empty_f64`).
fn empty3(py: Python<'_>, n: usize) -> PyResult<Bound<'_, PyArray2<f64>>> {
    // SAFETY: a float64 array of two dimensions.
    Ok(unsafe { empty_f64(py, &mut [n as npyffi::npy_intp, 3])?.cast_into_unchecked() })
}

/// An (n, 3) float64 array holding `rows`.
pub(crate) fn rows_array<'py>(
    py: Python<'py>,
    rows: impl ExactSizeIterator<Item = [f64; 3]>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let arr = empty3(py, rows.len())?;
    // SAFETY: a fresh C-contiguous array, every element written below
    // before it is handed to Python.
    let out = unsafe { arr.as_slice_mut() }.map_err(|e| PyValueError::new_err(e.to_string()))?;
    for (o, r) in out.chunks_exact_mut(3).zip(rows) {
        o.copy_from_slice(&r);
    }
    Ok(arr)
}

/// The parameters as the controller and the plots take them:
/// (k1, k2, gamma, weighting code 0 = parameter, 1 = length), validated.
#[pyfunction]
fn field_params(
    k1: Number,
    k2: Number,
    gamma: Number,
    weighting: Weighting,
) -> PyResult<(f64, f64, f64, u8)> {
    guarded("field_params", || {
        let p = params(&k1, &k2, &gamma, &weighting)?;
        Ok((p.k1, p.k2, p.gamma, p.length_weighted as u8))
    })
}

// The public field functions. They are exported as they are (see
// python/dangerfield/field.py): a Python wrapper around each would cost a
// control loop's single call more than its argument handling here. The doc
// comments below are their Python docstrings.

/// The three integrals of eq. (12) for one field point and one link.
///
/// With x(t) = r − r_s(t) and v(t) = v_s(t) on t ∈ [0, 1] (eqs. 3–6)::
///
///     I1 = ∫ 1/|x| dt,   I2 = ∫ |v|/|x|² dt,   I3 = ∫ (x·v)/|x|³ dt.
///
/// Parameters are 3-vectors: the field point, the link's first end and its
/// velocity, the second end and its velocity. I1 is in 1/m, I2 and I3 in
/// 1/(m·s). A point on the link is a singular point: I1 = +inf, I2 = +inf
/// when the link moves (0 at rest), and I3, whose sign has no limit there,
/// is reported as 0, so that the field of eq. (12) is +inf and never NaN.
#[pyfunction]
#[pyo3(text_signature = "(point, r_a, v_a, r_b, v_b)")]
fn link_integrals(
    point: &Bound<'_, PyAny>,
    r_a: &Bound<'_, PyAny>,
    v_a: &Bound<'_, PyAny>,
    r_b: &Bound<'_, PyAny>,
    v_b: &Bound<'_, PyAny>,
) -> PyResult<(f64, f64, f64)> {
    guarded("link_integrals", || {
        let r = vec3(point, "point")?;
        let link = Link::new(
            vec3(r_a, "r_a")?,
            vec3(v_a, "v_a")?,
            vec3(r_b, "r_b")?,
            vec3(v_b, "v_b")?,
        );
        let [i1, i2, i3] = kernel::link_integrals::<f64>(&link, &r);
        Ok((i1, i2, i3))
    })
}

/// Cumulative kinetostatic danger field CDF(r) of a chain of links (eqs. 9, 12).
///
/// Parameters
/// ----------
/// points : (N, 3) or (3,) array_like
///     Field points, metres.
/// r_a, v_a, r_b, v_b : (L, 3) array_like
///     Link i runs from ``r_a[i]`` (velocity ``v_a[i]``) to ``r_b[i]``
///     (velocity ``v_b[i]``); metres and metres per second.
/// k1, k2 : float, >= 0
///     Weights of the static and kinetic parts of eq. (11).
/// gamma : float, >= 1
///     Offset of the direction term of eq. (11).
/// weighting : {"parameter", "length"}
///     ``"parameter"`` integrates over the normalised parameter t ∈ [0, 1] as
///     eq. (12) prints it; ``"length"`` over arc length as eq. (2) defines it
///     (each link's contribution times its length), which makes the field
///     invariant when a link is cut into collinear pieces.
///
/// Returns
/// -------
/// (N,) ndarray, or a float for a single (3,) point. ``+inf`` where a
/// point lies on a link.
#[pyfunction]
#[pyo3(
    signature = (points, r_a, v_a, r_b, v_b, *, k1=Number::Value(1.0), k2=Number::Value(1.0), gamma=Number::Value(1.0), weighting=Weighting::Parameter),
    text_signature = "(points, r_a, v_a, r_b, v_b, *, k1=1.0, k2=1.0, gamma=1.0, weighting='parameter')"
)]
#[allow(clippy::too_many_arguments)]
fn cumulative_field<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    r_a: &Bound<'py, PyAny>,
    v_a: &Bound<'py, PyAny>,
    r_b: &Bound<'py, PyAny>,
    v_b: &Bound<'py, PyAny>,
    k1: Number,
    k2: Number,
    gamma: Number,
    weighting: Weighting,
) -> PyResult<Bound<'py, PyAny>> {
    guarded("cumulative_field", || {
        let args = chain_args(points, r_a, v_a, r_b, v_b)?;
        let c = Call::new(&args, &k1, &k2, &gamma, &weighting)?;
        let run = |out: &mut [f64]| {
            c.points.by_blocks(|lo, b| {
                batch::field_from_rows(b, &c.rows, &c.params, &mut out[lo..lo + b.len()])
            })
        };
        if c.points.single() {
            let mut out = [0.0];
            run(&mut out)?;
            return Ok(PyFloat::new(py, out[0]).into_any());
        }
        let arr = empty1(py, c.points.len())?;
        // SAFETY: a fresh array: nothing else refers to it until it is returned.
        let out = unsafe { arr.as_slice_mut() }.expect("a fresh array is contiguous");
        run_kernel(py, c.work(), || run(out))?;
        Ok(arr.into_any())
    })
}

/// The field and its exact gradient ∇CDF(r) with respect to the field point.
///
/// Same arguments as :func:`cumulative_field`. Returns ``(values (N,),
/// gradients (N, 3))`` (a float and a (3,) array for a single point); the
/// gradient is in field units per metre and points towards rising danger. At
/// a point on a link the value is ``+inf`` and the gradient is undefined: it
/// is returned as zeros there, never NaN.
#[pyfunction]
#[pyo3(
    signature = (points, r_a, v_a, r_b, v_b, *, k1=Number::Value(1.0), k2=Number::Value(1.0), gamma=Number::Value(1.0), weighting=Weighting::Parameter),
    text_signature = "(points, r_a, v_a, r_b, v_b, *, k1=1.0, k2=1.0, gamma=1.0, weighting='parameter')"
)]
#[allow(clippy::too_many_arguments)]
fn cumulative_field_gradient<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    r_a: &Bound<'py, PyAny>,
    v_a: &Bound<'py, PyAny>,
    r_b: &Bound<'py, PyAny>,
    v_b: &Bound<'py, PyAny>,
    k1: Number,
    k2: Number,
    gamma: Number,
    weighting: Weighting,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    guarded("cumulative_field_gradient", || {
        let args = chain_args(points, r_a, v_a, r_b, v_b)?;
        let c = Call::new(&args, &k1, &k2, &gamma, &weighting)?;
        let links = c.links();
        let run = |vals: &mut [f64], grads: &mut [[f64; 3]]| {
            let mut block = Vec::with_capacity(c.points.len().min(BLOCK));
            c.points.by_blocks(|lo, b| {
                block.resize(b.len(), (0.0, [0.0; 3]));
                batch::field_gradient(b, &links, &c.params, &mut block);
                let dst = vals[lo..].iter_mut().zip(&mut grads[lo..]);
                for ((v, g), &(bv, bg)) in dst.zip(&block) {
                    *v = bv;
                    *g = bg;
                }
            })
        };
        if c.points.single() {
            let (mut v, mut g) = ([0.0], [[0.0; 3]]);
            run(&mut v, &mut g)?;
            return Ok((
                PyFloat::new(py, v[0]).into_any(),
                PyArray1::from_slice(py, &g[0]).into_any(),
            ));
        }
        let n = c.points.len();
        let (vals, grads) = (empty1(py, n)?, empty3(py, n)?);
        // SAFETY: fresh arrays, as in `cumulative_field`.
        let v = unsafe { vals.as_slice_mut() }.expect("a fresh array is contiguous");
        let g = unsafe { grads.as_slice_mut() }.expect("a fresh array is contiguous");
        let g = g.as_chunks_mut::<3>().0;
        run_kernel(py, c.work(), || run(v, g))?;
        Ok((vals.into_any(), grads.into_any()))
    })
}

/// The danger vector of eq. (10): CDF(r) · ∇CDF(r)/|∇CDF(r)|, shape (N, 3).
///
/// Same arguments as :func:`cumulative_field` ((3,) for a single point). Its
/// length is the field value and it points towards rising danger. Where the
/// gradient vanishes (a point of symmetry) or the point lies on a link the
/// direction is undefined and the vector is returned as zeros.
#[pyfunction]
#[pyo3(
    signature = (points, r_a, v_a, r_b, v_b, *, k1=Number::Value(1.0), k2=Number::Value(1.0), gamma=Number::Value(1.0), weighting=Weighting::Parameter),
    text_signature = "(points, r_a, v_a, r_b, v_b, *, k1=1.0, k2=1.0, gamma=1.0, weighting='parameter')"
)]
#[allow(clippy::too_many_arguments)]
fn danger_vector<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    r_a: &Bound<'py, PyAny>,
    v_a: &Bound<'py, PyAny>,
    r_b: &Bound<'py, PyAny>,
    v_b: &Bound<'py, PyAny>,
    k1: Number,
    k2: Number,
    gamma: Number,
    weighting: Weighting,
) -> PyResult<Bound<'py, PyAny>> {
    guarded("danger_vector", || {
        let args = chain_args(points, r_a, v_a, r_b, v_b)?;
        let c = Call::new(&args, &k1, &k2, &gamma, &weighting)?;
        let links = c.links();
        let run = |out: &mut [[f64; 3]]| {
            c.points.by_blocks(|lo, b| {
                batch::danger_vector(b, &links, &c.params, &mut out[lo..lo + b.len()])
            })
        };
        if c.points.single() {
            let mut out = [[0.0; 3]];
            run(&mut out)?;
            return Ok(PyArray1::from_slice(py, &out[0]).into_any());
        }
        let arr = empty3(py, c.points.len())?;
        // SAFETY: fresh arrays, as in `cumulative_field`.
        let out = unsafe { arr.as_slice_mut() }.expect("a fresh array is contiguous");
        let out = out.as_chunks_mut::<3>().0;
        run_kernel(py, c.work(), || run(out))?;
        Ok(arr.into_any())
    })
}

/// The elementary kinetostatic danger field of one moving point, eq. (11).
///
/// ``k1/|r − r_t| + k2 |v_t| (γ + cos∠(r − r_t, v_t)) / |r − r_t|²`` for each
/// of the (N, 3) points (a float for a single (3,) point); ``r_t`` and ``v_t``
/// are 3-vectors. ``+inf`` at r_t.
#[pyfunction]
#[pyo3(
    signature = (points, r_t, v_t, *, k1=Number::Value(1.0), k2=Number::Value(1.0), gamma=Number::Value(1.0)),
    text_signature = "(points, r_t, v_t, *, k1=1.0, k2=1.0, gamma=1.0)"
)]
fn elementary_field<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    r_t: &Bound<'py, PyAny>,
    v_t: &Bound<'py, PyAny>,
    k1: Number,
    k2: Number,
    gamma: Number,
) -> PyResult<Bound<'py, PyAny>> {
    guarded("elementary_field", || {
        let pts = arg(points, "points")?;
        let rt = vec3(r_t, "r_t")?;
        let vt = vec3(v_t, "v_t")?;
        let pts = Points::new(&pts)?;
        let p = check_params(
            k1.value("k1")?,
            k2.value("k2")?,
            gamma.value("gamma")?,
            false,
        )?;
        let run = |out: &mut [f64]| {
            pts.by_blocks(|lo, b| {
                for (o, r) in out[lo..lo + b.len()].iter_mut().zip(b) {
                    *o = kernel::elementary_field(r, &rt, &vt, &p);
                }
            })
        };
        if pts.single() {
            let mut out = [0.0];
            run(&mut out)?;
            return Ok(PyFloat::new(py, out[0]).into_any());
        }
        let arr = empty1(py, pts.len())?;
        // SAFETY: a fresh array: nothing else refers to it until it is returned.
        let out = unsafe { arr.as_slice_mut() }.expect("a fresh array is contiguous");
        run_kernel(py, pts.len(), || run(out))?;
        Ok(arr.into_any())
    })
}

/// Rows of a (rows, cols) array as a row-major Vec (any strides), copied,
/// then checked finite.
fn row_major(
    a: ArrayView2<'_, f64>,
    rows: usize,
    cols: usize,
    name: &'static str,
) -> PyResult<Vec<f64>> {
    if a.nrows() != rows || a.ncols() != cols {
        return value_error(format!(
            "{name} must have shape ({rows}, {cols}), got ({}, {})",
            a.nrows(),
            a.ncols()
        ));
    }
    let copy: Vec<f64> = a.iter().copied().collect();
    check_copy(&copy, name, cols)?;
    Ok(copy)
}

/// The first non-finite number of a copied array, `cols` numbers a row
/// (0 for a vector).
fn check_copy(xs: &[f64], name: &'static str, cols: usize) -> Result<(), NonFinite> {
    match xs.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(k) => Err(NonFinite {
            name,
            at: match (k.checked_div(cols), k.checked_rem(cols)) {
                (Some(i), Some(j)) => At::Row(i, j),
                _ => At::Vector(k),
            },
            value: xs[k],
        }),
    }
}

/// The cumulative field split into its static and kinetic parts.
///
/// Same arguments as :func:`cumulative_field`. Returns ``(static, kinetic)``,
/// each (N,) (floats for a single (3,) point): ``static`` is the k1 term
/// (k1 I1, summed over the links), ``kinetic`` the k2 terms (k2 (γ I2 + I3)),
/// and ``static + kinetic`` is the field. Scaling every link velocity by
/// s ≥ 0 scales the kinetic part by s (I2 and I3 are linear in the speed) and
/// leaves the static part: the field at scaled velocities is
/// ``static + s * kinetic``. At a point on a link the static part is ``+inf``
/// and the kinetic part 0 (the field is ``+inf``; its split is undefined).
#[pyfunction]
#[pyo3(
    signature = (points, r_a, v_a, r_b, v_b, *, k1=Number::Value(1.0), k2=Number::Value(1.0), gamma=Number::Value(1.0), weighting=Weighting::Parameter),
    text_signature = "(points, r_a, v_a, r_b, v_b, *, k1=1.0, k2=1.0, gamma=1.0, weighting='parameter')"
)]
#[allow(clippy::too_many_arguments)]
fn field_parts<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    r_a: &Bound<'py, PyAny>,
    v_a: &Bound<'py, PyAny>,
    r_b: &Bound<'py, PyAny>,
    v_b: &Bound<'py, PyAny>,
    k1: Number,
    k2: Number,
    gamma: Number,
    weighting: Weighting,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    guarded("field_parts", || {
        let args = chain_args(points, r_a, v_a, r_b, v_b)?;
        let c = Call::new(&args, &k1, &k2, &gamma, &weighting)?;
        let n = c.points.len();
        let (mut s, mut k) = (vec![0.0; n], vec![0.0; n]);
        let still = Params {
            k2: 0.0,
            ..c.params
        };
        let moving = Params {
            k1: 0.0,
            ..c.params
        };
        run_kernel(py, 2 * c.work(), || {
            c.points.by_blocks(|lo, b| {
                let hi = lo + b.len();
                batch::field_from_rows(b, &c.rows, &still, &mut s[lo..hi]);
                batch::field_from_rows(b, &c.rows, &moving, &mut k[lo..hi]);
            })
        })?;
        for (sv, kv) in s.iter().zip(k.iter_mut()) {
            if *sv == f64::INFINITY {
                *kv = 0.0;
            }
        }
        if c.points.single() {
            return Ok((
                PyFloat::new(py, s[0]).into_any(),
                PyFloat::new(py, k[0]).into_any(),
            ));
        }
        Ok((s.into_pyarray(py).into_any(), k.into_pyarray(py).into_any()))
    })
}

/// Obstacles from the (N, 13) rows of `dangerfield.obstacles.Obstacles.rows`.
pub(crate) fn obstacle_rows(rows: ArrayView2<'_, f64>) -> PyResult<Vec<Obstacle>> {
    if rows.ncols() != 13 {
        return value_error(format!(
            "obstacles must have shape (N, 13), got {}",
            shape_repr(rows.shape())
        ));
    }
    // Copied, then checked: what is checked is what is computed on.
    let flat: Vec<f64> = rows.iter().copied().collect();
    check_copy(&flat, "obstacles", 13)?;
    let mut obs = Vec::with_capacity(rows.nrows());
    for (j, row) in flat.chunks_exact(13).enumerate() {
        let v = |i: usize| [row[i], row[i + 1], row[i + 2]];
        let o = Obstacle::new(v(0), v(3), v(6), v(9), row[12])
            .map_err(|e| PyValueError::new_err(format!("obstacle {j}: {e}")))?;
        obs.push(o);
    }
    Ok(obs)
}

/// Link radii, (L,): finite and >= 0.
fn link_radii_of(radii: ArrayView1<'_, f64>, l: usize) -> PyResult<Vec<f64>> {
    let r: Vec<f64> = radii.iter().copied().collect();
    if r.len() != l {
        return value_error(format!(
            "link_radii must have shape ({l},) (one per link), got ({},)",
            r.len()
        ));
    }
    check_copy(&r, "link_radii", 0)?;
    if let Some(bad) = r.iter().find(|x| **x < 0.0) {
        return value_error(format!("link_radii must be >= 0, got {}", py_repr(*bad)));
    }
    Ok(r)
}

/// Distances (N, L) between obstacles (N, 13) and the capsules of the links
/// of a chain (P, 3) with radii (L,) (rust/src/chain.rs, `link_distances`).
#[pyfunction]
fn link_distances<'py>(
    py: Python<'py>,
    obstacles: PyReadonlyArray2<'py, f64>,
    chain: PyReadonlyArray2<'py, f64>,
    link_radii: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    guarded("link_distances", || {
        let obs = obstacle_rows(obstacles.as_array())?;
        let pts = rows3(chain.as_array(), "chain", "(P, 3)")?;
        let l = pts.len().saturating_sub(1);
        let radii = link_radii_of(link_radii.as_array(), l)?;
        let d = chain::link_distances(&obs, &pts, &radii);
        numpy::ndarray::Array2::from_shape_vec((obs.len(), l), d)
            .map(|a| a.into_pyarray(py))
            .map_err(|e| PyValueError::new_err(e.to_string()))
    })
}

/// (worst points (N, 3), obstacle velocities subtracted (N, 3), static (N,),
/// kinetic (N,), danger (N,), danger vectors (N, 3), distances (N,), nearest
/// links (N,), K_o (N,), K₁ (N,), closest points (N, L, 3), torque (nv,)).
type SubtaskArrays<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray3<f64>>,
    Bound<'py, PyArray1<f64>>,
);

/// The controller's danger subtask on a chain (rust/src/chain.rs), for
/// python/dangerfield/control.py. ``obstacles`` is (N, 13): per row the axis
/// ends a, b with their velocities and the radius, as (a, va, b, vb, radius);
/// ``warm`` None or (N, 3) starts for the worst points; ``dq_nominal`` None or
/// the nominal joint velocity for the speed-scaling parts.
#[pyfunction]
#[pyo3(signature = (obstacles, warm, chain, link_radii, jacobian, dq, dq_nominal, point_support, segment_support, k_f, k1, k2, gamma, weighting))]
#[allow(clippy::too_many_arguments)]
fn chain_subtask<'py>(
    py: Python<'py>,
    obstacles: PyReadonlyArray2<'py, f64>,
    warm: Option<PyReadonlyArray2<'py, f64>>,
    chain: PyReadonlyArray2<'py, f64>,
    link_radii: PyReadonlyArray1<'py, f64>,
    jacobian: PyReadonlyArray2<'py, f64>,
    dq: PyReadonlyArray1<'py, f64>,
    dq_nominal: Option<PyReadonlyArray1<'py, f64>>,
    point_support: PyReadonlyArray2<'py, f64>,
    segment_support: PyReadonlyArray2<'py, f64>,
    k_f: f64,
    k1: f64,
    k2: f64,
    gamma: f64,
    weighting: u8,
) -> PyResult<SubtaskArrays<'py>> {
    guarded("chain_subtask", || {
        let obs = obstacle_rows(obstacles.as_array())?;
        let warm = match &warm {
            None => None,
            Some(w) => Some(rows3(w.as_array(), "warm", "(N, 3)")?),
        };
        let pts = rows3(chain.as_array(), "chain", "(N, 3)")?;
        let radii = link_radii_of(link_radii.as_array(), pts.len().saturating_sub(1))?;
        let jac = jacobian.as_array();
        if jac.nrows() != 6 {
            return value_error(format!(
                "jacobian must have shape (6, nv), got {}",
                shape_repr(jac.shape())
            ));
        }
        let nv = jac.ncols();
        let mut cols = Vec::with_capacity(nv);
        for c in 0..nv {
            let col: chain::Column = std::array::from_fn(|i| jac[[i, c]]);
            if !all_finite(&col) {
                let col: Vec<String> = col.iter().map(|&x| py_repr(x)).collect();
                return value_error(format!(
                    "jacobian must be finite, got [{}] in column {c}",
                    col.join(", ")
                ));
            }
            cols.push(col);
        }
        let finite_vec =
            |a: &PyReadonlyArray1<'py, f64>, name: &'static str| -> PyResult<Vec<f64>> {
                let v: Vec<f64> = a.as_array().iter().copied().collect();
                check_copy(&v, name, 0)?;
                Ok(v)
            };
        let dq = finite_vec(&dq, "dq")?;
        let dq_nominal = dq_nominal
            .as_ref()
            .map(|a| finite_vec(a, "dq_nominal"))
            .transpose()?;
        if pts.len() < 2 {
            return value_error(format!(
                "the chain must have at least 2 points (one segment), got {}",
                pts.len()
            ));
        }
        let ps = row_major(point_support.as_array(), pts.len(), nv, "point_support")?;
        let l = pts.len() - 1;
        let ss = row_major(segment_support.as_array(), l, nv, "segment_support")?;
        if weighting > 1 {
            return value_error(format!(
                "weighting must be 0 (parameter) or 1 (length), got {weighting}"
            ));
        }
        let p = check_params(k1, k2, gamma, weighting == 1)?;
        let err = |e: chain::ChainError| PyValueError::new_err(e.0);
        let s = py
            .detach(|| {
                let vel = chain::point_velocities(&pts, &cols, &dq, &ps)?;
                let nominal = dq_nominal
                    .as_ref()
                    .map(|d| chain::point_velocities(&pts, &cols, d, &ps))
                    .transpose()?;
                let c = chain::Chain {
                    points: &pts,
                    velocities: &vel,
                    radii: &radii,
                    nominal_velocities: nominal.as_deref(),
                };
                let warm: Option<Vec<Warm>> = warm.as_ref().map(|w| {
                    w.iter()
                        .map(|point| Warm {
                            point: *point,
                            ..Warm::default()
                        })
                        .collect()
                });
                chain::subtask(&obs, warm.as_deref(), &c, &cols, &ss, k_f, &p)
            })
            .map_err(err)?;
        let n = obs.len();
        let d = &s.dangers;
        let col =
            |f: fn(&chain::Danger) -> f64| d.iter().map(f).collect::<Vec<f64>>().into_pyarray(py);
        let closest = numpy::ndarray::Array3::from_shape_vec(
            (n, l, 3),
            s.closest.into_iter().flatten().collect(),
        )
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok((
            rows_array(py, d.iter().map(|x| x.point))?,
            rows_array(py, d.iter().map(|x| x.velocity))?,
            col(|x| x.static_part),
            col(|x| x.kinetic_part),
            col(|x| x.value),
            rows_array(py, d.iter().map(|x| x.danger_vector))?,
            col(|x| x.distance),
            d.iter()
                .map(|x| x.nearest_link as i64)
                .collect::<Vec<_>>()
                .into_pyarray(py),
            col(|x| x.kinetic_obstacle),
            col(|x| x.kinetic_nominal),
            closest.into_pyarray(py),
            s.torque.into_pyarray(py),
        ))
    })
}

/// For the test suite: panics inside an entry point's guard, on the calling
/// thread (`"caller"`) or in the thread pool with the GIL released
/// (`"pool"`), so that a test can see what reaches Python.
#[pyfunction(name = "_panic_for_tests")]
fn panic_for_tests(py: Python<'_>, place: String) -> PyResult<()> {
    guarded("_panic_for_tests", || match place.as_str() {
        "caller" => panic!("a deliberate panic on the calling thread"),
        "pool" => py.detach(|| {
            (0..64usize).into_par_iter().for_each(|i| {
                if i == 63 {
                    panic!("a deliberate panic in the thread pool");
                }
            });
            Ok(())
        }),
        _ => value_error(format!("place must be 'caller' or 'pool', got {place:?}")),
    })
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(field_params, m)?)?;
    m.add_function(wrap_pyfunction!(link_integrals, m)?)?;
    m.add_function(wrap_pyfunction!(cumulative_field, m)?)?;
    m.add_function(wrap_pyfunction!(cumulative_field_gradient, m)?)?;
    m.add_function(wrap_pyfunction!(danger_vector, m)?)?;
    m.add_function(wrap_pyfunction!(elementary_field, m)?)?;
    m.add_function(wrap_pyfunction!(field_parts, m)?)?;
    m.add_function(wrap_pyfunction!(link_distances, m)?)?;
    m.add_function(wrap_pyfunction!(chain_subtask, m)?)?;
    m.add_class::<controller::PyController>()?;
    m.add_class::<controller::PyChainKinematics>()?;
    m.add_class::<controller::PyRigidBodies>()?;
    m.add_function(wrap_pyfunction!(panic_for_tests, m)?)?;
    add_state_functions(m)?;
    Ok(())
}

// ---------------------------------------------------------------------------
// State batches (rust/src/states.rs): the field of K states of one robot at a
// few points each, in one call.

/// The state-batched field functions, registered by `_core`.
fn add_state_functions(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(cumulative_field_states, m)?)?;
    m.add_function(wrap_pyfunction!(cumulative_field_gradient_states, m)?)?;
    m.add_function(wrap_pyfunction!(danger_vector_states, m)?)?;
    m.add_function(wrap_pyfunction!(field_parts_states, m)?)?;
    Ok(())
}

/// A float64 array argument of any number of dimensions: in place if it is a
/// plain float64 ndarray, else converted (and refused) as [`arg`] converts.
fn arg_dyn<'py>(
    obj: &Bound<'py, PyAny>,
    name: &str,
) -> PyResult<Bound<'py, numpy::PyArrayDyn<f64>>> {
    if obj.is_exact_instance_of::<PyUntypedArray>() {
        if let Ok(a) = obj.cast::<numpy::PyArrayDyn<f64>>() {
            return Ok(a.clone());
        }
    }
    let convert = AS_FLOAT_ARRAY.import(obj.py(), "dangerfield.field", "_as_float_array")?;
    Ok(convert
        .call1((obj, name))?
        .cast_into::<numpy::PyArrayDyn<f64>>()?)
}

/// The rows of a float64 array whose last axis has length 3 (the caller has
/// checked its shape), in C order: the array's own memory where it is
/// C-contiguous, else copied once, row by row, through a view of fixed
/// dimension (a dynamic-dimension iterator costs ~100 ns a number). As for
/// `Raw`, its numbers are to be read once, into a copy, and only the copy
/// checked and used.
fn c_order_rows<'a>(v: &'a numpy::ndarray::ArrayViewD<'a, f64>) -> Cow<'a, [[f64; 3]]> {
    use numpy::ndarray::{Ix2, Ix3};
    if let Some(f) = v.as_slice() {
        return Cow::Borrowed(f.as_chunks::<3>().0);
    }
    let row = |r: numpy::ndarray::ArrayView1<'_, f64>| [r[0], r[1], r[2]];
    let v = v.view();
    Cow::Owned(match v.ndim() {
        2 => v
            .into_dimensionality::<Ix2>()
            .expect("2-D")
            .rows()
            .into_iter()
            .map(row)
            .collect(),
        3 => v
            .into_dimensionality::<Ix3>()
            .expect("3-D")
            .rows()
            .into_iter()
            .map(row)
            .collect(),
        _ => v.rows().into_iter().map(row).collect(),
    })
}

/// The error for the non-finite `value` at C-order position `i` of the
/// array `name` of this shape.
#[cold]
fn non_finite_at(name: &'static str, shape: &[usize], i: usize, value: f64) -> PyErr {
    let mut at = vec![0; shape.len()];
    let mut rest = i;
    for (a, d) in at.iter_mut().zip(shape).rev() {
        *a = rest % d;
        rest /= d;
    }
    NonFinite {
        name,
        at: At::Index(at),
        value,
    }
    .into()
}

/// The rows of a float64 array whose last axis has length 3, in C order,
/// copied once and checked finite (the error names the index of the first
/// non-finite number).
fn rows_dyn(a: &Bound<'_, numpy::PyArrayDyn<f64>>, name: &'static str) -> PyResult<Vec<[f64; 3]>> {
    // SAFETY: read once, into `rows`, and only `rows` is checked and used.
    let v = unsafe { a.as_array() };
    let rows: Vec<[f64; 3]> = c_order_rows(&v).into_owned();
    let flat = rows.as_flattened();
    if !all_finite(flat) {
        if let Some(i) = flat.iter().position(|x| !x.is_finite()) {
            return Err(non_finite_at(name, v.shape(), i, flat[i]));
        }
    }
    Ok(rows)
}

/// The K·L link rows (r_a, v_a, r_b, v_b) of four (K, L, 3) arrays of one
/// shape, each number copied once, straight into its row, and the rows
/// checked finite (the error names the first array, and the index in it, of
/// a non-finite number).
fn link_rows_dyn(links: &[Bound<'_, numpy::PyArrayDyn<f64>>; 4]) -> PyResult<Vec<states::LinkRow>> {
    // SAFETY: read once, into `rows`, and only `rows` is checked and used.
    let views = links.each_ref().map(|a| unsafe { a.as_array() });
    let rows: Vec<states::LinkRow> = {
        let ordered = views.each_ref().map(|v| c_order_rows(v));
        let [a, b, c, d] = ordered.each_ref().map(|f| &f[..]);
        a.iter()
            .zip(b)
            .zip(c)
            .zip(d)
            .map(|(((a, b), c), d)| [*a, *b, *c, *d])
            .collect()
    };
    if !all_finite(rows.as_flattened().as_flattened()) {
        for (k, name) in LINK_NAMES.into_iter().enumerate() {
            if let Some((i, value)) = first_non_finite_of(&rows, k) {
                return Err(non_finite_at(name, views[k].shape(), i, value));
            }
        }
    }
    Ok(rows)
}

/// The arguments of a state-batched function, converted and validated.
struct StatesCall {
    states: usize,
    links: usize,
    rows: Vec<states::LinkRow>,
    points: Vec<[f64; 3]>,
    /// (N, 3) points shared by every state, rather than (K, N, 3).
    shared: bool,
    n: usize,
    params: Params,
}

impl StatesCall {
    fn batch(&self) -> states::States<'_> {
        states::States {
            states: self.states,
            links: self.links,
            rows: &self.rows,
            points: if self.shared {
                states::StatePoints::Shared(&self.points)
            } else {
                states::StatePoints::PerState {
                    points: &self.points,
                    n: self.n,
                }
            },
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn states_call(
    points: &Bound<'_, PyAny>,
    r_a: &Bound<'_, PyAny>,
    v_a: &Bound<'_, PyAny>,
    r_b: &Bound<'_, PyAny>,
    v_b: &Bound<'_, PyAny>,
    k1: &Number,
    k2: &Number,
    gamma: &Number,
    weighting: &Weighting,
) -> PyResult<StatesCall> {
    let links = [
        arg_dyn(r_a, LINK_NAMES[0])?,
        arg_dyn(v_a, LINK_NAMES[1])?,
        arg_dyn(r_b, LINK_NAMES[2])?,
        arg_dyn(v_b, LINK_NAMES[3])?,
    ];
    let pts = arg_dyn(points, "points")?;
    let shape = links[0].shape().to_vec();
    if shape.len() != 3 || shape[2] != 3 {
        return value_error(format!(
            "r_a must have shape (K, L, 3) (K states of an L-link chain), got {}",
            shape_repr(&shape)
        ));
    }
    let (k, l) = (shape[0], shape[1]);
    if k == 0 {
        return value_error(format!(
            "r_a must hold at least one state (K >= 1), got shape {}",
            shape_repr(&shape)
        ));
    }
    for (name, a) in LINK_NAMES.iter().zip(&links).skip(1) {
        if a.shape() != shape.as_slice() {
            return value_error(format!(
                "{name} must have the shape of r_a, {} (K = {k} states of L = {l} links), got {}",
                shape_repr(&shape),
                shape_repr(a.shape())
            ));
        }
    }
    let ps = pts.shape().to_vec();
    let (shared, n) = match ps.as_slice() {
        [n, 3] => (true, *n),
        [kp, n, 3] if *kp == k => (false, *n),
        _ => {
            return value_error(format!(
                "points must have shape (N, 3) or (K, N, 3) with K = {k} (the states of r_a), \
                 got {}",
                shape_repr(&ps)
            ))
        }
    };
    let params = params(k1, k2, gamma, weighting)?;
    let rows = link_rows_dyn(&links)?;
    let points = rows_dyn(&pts, "points")?;
    Ok(StatesCall {
        states: k,
        links: l,
        rows,
        points,
        shared,
        n,
        params,
    })
}

fn states_error(e: states::StatesError) -> PyErr {
    PyValueError::new_err(e.0)
}

/// A (K, N) array from K·N values.
fn states_values<'py>(py: Python<'py>, c: &StatesCall, v: Vec<f64>) -> Bound<'py, PyArray2<f64>> {
    numpy::ndarray::Array2::from_shape_vec((c.states, c.n), v)
        .expect("K·N values")
        .into_pyarray(py)
}

/// A (K, N, 3) array from K·N rows.
fn states_rows<'py>(
    py: Python<'py>,
    c: &StatesCall,
    rows: impl Iterator<Item = [f64; 3]>,
) -> Bound<'py, PyArray3<f64>> {
    numpy::ndarray::Array3::from_shape_vec((c.states, c.n, 3), rows.flatten().collect())
        .expect("K·N rows")
        .into_pyarray(py)
}

/// Values (K, N) and gradients (K, N, 3).
type StatesGradient<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray3<f64>>);
/// Static and kinetic parts, (K, N) each.
type StatesParts<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

/// The cumulative field of K states of a chain at once, (K, N).
///
/// Parameters
/// ----------
/// points : (N, 3) or (K, N, 3) array_like
///     Field points: the same N for every state, or N per state; metres.
/// r_a, v_a, r_b, v_b : (K, L, 3) array_like
///     State k's link i runs from ``r_a[k, i]`` (velocity ``v_a[k, i]``) to
///     ``r_b[k, i]`` (velocity ``v_b[k, i]``); metres and metres per second.
/// k1, k2, gamma, weighting
///     As for :func:`cumulative_field`.
///
/// Returns
/// -------
/// (K, N) ndarray: row k is ``cumulative_field(points[k], r_a[k], v_a[k],
/// r_b[k], v_b[k], ...)``, bit for bit. ``+inf`` where a point lies on a link.
/// The states are spread over threads without the GIL; the result does not
/// depend on the thread count.
#[pyfunction]
#[pyo3(
    signature = (points, r_a, v_a, r_b, v_b, *, k1=Number::Value(1.0), k2=Number::Value(1.0), gamma=Number::Value(1.0), weighting=Weighting::Parameter),
    text_signature = "(points, r_a, v_a, r_b, v_b, *, k1=1.0, k2=1.0, gamma=1.0, weighting='parameter')"
)]
#[allow(clippy::too_many_arguments)]
fn cumulative_field_states<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    r_a: &Bound<'py, PyAny>,
    v_a: &Bound<'py, PyAny>,
    r_b: &Bound<'py, PyAny>,
    v_b: &Bound<'py, PyAny>,
    k1: Number,
    k2: Number,
    gamma: Number,
    weighting: Weighting,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    guarded("cumulative_field_states", || {
        let c = states_call(points, r_a, v_a, r_b, v_b, &k1, &k2, &gamma, &weighting)?;
        let out = py
            .detach(|| {
                let mut out = vec![0.0; c.batch().len()];
                states::field(&c.batch(), &c.params, &mut out).map(|_| out)
            })
            .map_err(states_error)?;
        Ok(states_values(py, &c, out))
    })
}

/// The field and its gradient for K states of a chain at once.
///
/// Same arguments as :func:`cumulative_field_states`. Returns ``(values
/// (K, N), gradients (K, N, 3))``, state k's being those of
/// :func:`cumulative_field_gradient` on its own links and points, bit for
/// bit (zeros for the gradient at a point on a link).
#[pyfunction]
#[pyo3(
    signature = (points, r_a, v_a, r_b, v_b, *, k1=Number::Value(1.0), k2=Number::Value(1.0), gamma=Number::Value(1.0), weighting=Weighting::Parameter),
    text_signature = "(points, r_a, v_a, r_b, v_b, *, k1=1.0, k2=1.0, gamma=1.0, weighting='parameter')"
)]
#[allow(clippy::too_many_arguments)]
fn cumulative_field_gradient_states<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    r_a: &Bound<'py, PyAny>,
    v_a: &Bound<'py, PyAny>,
    r_b: &Bound<'py, PyAny>,
    v_b: &Bound<'py, PyAny>,
    k1: Number,
    k2: Number,
    gamma: Number,
    weighting: Weighting,
) -> PyResult<StatesGradient<'py>> {
    guarded("cumulative_field_gradient_states", || {
        let c = states_call(points, r_a, v_a, r_b, v_b, &k1, &k2, &gamma, &weighting)?;
        let out = py
            .detach(|| {
                let mut out = vec![(0.0, [0.0; 3]); c.batch().len()];
                states::field_gradient(&c.batch(), &c.params, &mut out).map(|_| out)
            })
            .map_err(states_error)?;
        let values = out.iter().map(|o| o.0).collect();
        Ok((
            states_values(py, &c, values),
            states_rows(py, &c, out.into_iter().map(|o| o.1)),
        ))
    })
}

/// The danger vector of eq. (10) for K states of a chain at once, (K, N, 3).
///
/// Same arguments as :func:`cumulative_field_states`; state k's vectors are
/// those of :func:`danger_vector` on its own links and points, bit for bit.
#[pyfunction]
#[pyo3(
    signature = (points, r_a, v_a, r_b, v_b, *, k1=Number::Value(1.0), k2=Number::Value(1.0), gamma=Number::Value(1.0), weighting=Weighting::Parameter),
    text_signature = "(points, r_a, v_a, r_b, v_b, *, k1=1.0, k2=1.0, gamma=1.0, weighting='parameter')"
)]
#[allow(clippy::too_many_arguments)]
fn danger_vector_states<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    r_a: &Bound<'py, PyAny>,
    v_a: &Bound<'py, PyAny>,
    r_b: &Bound<'py, PyAny>,
    v_b: &Bound<'py, PyAny>,
    k1: Number,
    k2: Number,
    gamma: Number,
    weighting: Weighting,
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    guarded("danger_vector_states", || {
        let c = states_call(points, r_a, v_a, r_b, v_b, &k1, &k2, &gamma, &weighting)?;
        let out = py
            .detach(|| {
                let mut out = vec![[0.0; 3]; c.batch().len()];
                states::danger_vector(&c.batch(), &c.params, &mut out).map(|_| out)
            })
            .map_err(states_error)?;
        Ok(states_rows(py, &c, out.into_iter()))
    })
}

/// The field of K states of a chain split into its static and kinetic parts.
///
/// Same arguments as :func:`cumulative_field_states`. Returns ``(static
/// (K, N), kinetic (K, N))``, state k's being those of :func:`field_parts`
/// on its own links and points, bit for bit.
#[pyfunction]
#[pyo3(
    signature = (points, r_a, v_a, r_b, v_b, *, k1=Number::Value(1.0), k2=Number::Value(1.0), gamma=Number::Value(1.0), weighting=Weighting::Parameter),
    text_signature = "(points, r_a, v_a, r_b, v_b, *, k1=1.0, k2=1.0, gamma=1.0, weighting='parameter')"
)]
#[allow(clippy::too_many_arguments)]
fn field_parts_states<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    r_a: &Bound<'py, PyAny>,
    v_a: &Bound<'py, PyAny>,
    r_b: &Bound<'py, PyAny>,
    v_b: &Bound<'py, PyAny>,
    k1: Number,
    k2: Number,
    gamma: Number,
    weighting: Weighting,
) -> PyResult<StatesParts<'py>> {
    guarded("field_parts_states", || {
        let c = states_call(points, r_a, v_a, r_b, v_b, &k1, &k2, &gamma, &weighting)?;
        let (s, k) = py
            .detach(|| {
                let len = c.batch().len();
                let (mut s, mut k) = (vec![0.0; len], vec![0.0; len]);
                states::field_parts(&c.batch(), &c.params, &mut s, &mut k).map(|_| (s, k))
            })
            .map_err(states_error)?;
        Ok((states_values(py, &c, s), states_values(py, &c, k)))
    })
}
