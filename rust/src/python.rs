//! The one binding layer: converts numpy arrays, validates, releases the GIL
//! and calls the kernel. The public, documented API is python/dangerfield/field.py,
//! which validates and converts array-likes first; the checks here keep the
//! extension safe when it is called directly.

use numpy::ndarray::ArrayView2;
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::batch;
use crate::chain;
use crate::kernel::{self, Link, Params};

type ValuesAndGradients<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray2<f64>>);

fn rows3(a: ArrayView2<'_, f64>, name: &str) -> PyResult<Vec<[f64; 3]>> {
    if a.ncols() != 3 {
        return Err(PyValueError::new_err(format!(
            "{name} must have shape (N, 3), got ({}, {})",
            a.nrows(),
            a.ncols()
        )));
    }
    let mut out = Vec::with_capacity(a.nrows());
    for (i, row) in a.rows().into_iter().enumerate() {
        let v = [row[0], row[1], row[2]];
        if !v.iter().all(|x| x.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "{name} must be finite, got {v:?} in row {i}"
            )));
        }
        out.push(v);
    }
    Ok(out)
}

/// A read-only view of a float64 array without numpy's borrow tracking.
///
/// Safe here because every array is copied into Rust-owned memory
/// (`rows3`) before the GIL can be released, and no Python code runs while
/// the view lives, so nothing can write to the array in between. This saves
/// the borrow-table bookkeeping that dominates a small call.
fn view2<'a>(a: &'a Bound<'_, PyArray2<f64>>) -> ArrayView2<'a, f64> {
    // SAFETY: see above; the view does not outlive this call's GIL hold.
    unsafe { a.as_array() }
}

fn vec3(a: &PyReadonlyArray1<'_, f64>, name: &str) -> PyResult<[f64; 3]> {
    let a = a.as_array();
    if a.len() != 3 || !a.iter().all(|x| x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name} must be a finite 3-vector"
        )));
    }
    Ok([a[0], a[1], a[2]])
}

fn links(
    ra: &Bound<'_, PyArray2<f64>>,
    va: &Bound<'_, PyArray2<f64>>,
    rb: &Bound<'_, PyArray2<f64>>,
    vb: &Bound<'_, PyArray2<f64>>,
) -> PyResult<Vec<Link>> {
    let ra = rows3(view2(ra), "r_a")?;
    let va = rows3(view2(va), "v_a")?;
    let rb = rows3(view2(rb), "r_b")?;
    let vb = rows3(view2(vb), "v_b")?;
    for (name, n) in [("v_a", va.len()), ("r_b", rb.len()), ("v_b", vb.len())] {
        if n != ra.len() {
            return Err(PyValueError::new_err(format!(
                "{name} must have the same number of links as r_a ({}), got {n}",
                ra.len()
            )));
        }
    }
    Ok((0..ra.len())
        .map(|i| Link::new(ra[i], va[i], rb[i], vb[i]))
        .collect())
}

fn params(k1: f64, k2: f64, gamma: f64, weighting: u8) -> PyResult<Params> {
    if !(k1.is_finite() && k1 >= 0.0) {
        return Err(PyValueError::new_err(format!(
            "k1 must be finite and >= 0, got {k1}"
        )));
    }
    if !(k2.is_finite() && k2 >= 0.0) {
        return Err(PyValueError::new_err(format!(
            "k2 must be finite and >= 0, got {k2}"
        )));
    }
    if !(gamma.is_finite() && gamma >= 1.0) {
        return Err(PyValueError::new_err(format!(
            "gamma must be finite and >= 1, got {gamma}"
        )));
    }
    if weighting > 1 {
        return Err(PyValueError::new_err(format!(
            "weighting must be 0 (parameter) or 1 (length), got {weighting}"
        )));
    }
    Ok(Params {
        k1,
        k2,
        gamma,
        length_weighted: weighting == 1,
    })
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

#[pyfunction]
fn link_integrals(
    point: PyReadonlyArray1<'_, f64>,
    r_a: PyReadonlyArray1<'_, f64>,
    v_a: PyReadonlyArray1<'_, f64>,
    r_b: PyReadonlyArray1<'_, f64>,
    v_b: PyReadonlyArray1<'_, f64>,
) -> PyResult<(f64, f64, f64)> {
    let r = vec3(&point, "point")?;
    let link = Link::new(
        vec3(&r_a, "r_a")?,
        vec3(&v_a, "v_a")?,
        vec3(&r_b, "r_b")?,
        vec3(&v_b, "v_b")?,
    );
    let [i1, i2, i3] = kernel::link_integrals::<f64>(&link, &r);
    Ok((i1, i2, i3))
}

#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn cumulative_field<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyArray2<f64>>,
    r_a: &Bound<'py, PyArray2<f64>>,
    v_a: &Bound<'py, PyArray2<f64>>,
    r_b: &Bound<'py, PyArray2<f64>>,
    v_b: &Bound<'py, PyArray2<f64>>,
    k1: f64,
    k2: f64,
    gamma: f64,
    weighting: u8,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let pts = rows3(view2(points), "points")?;
    let links = links(r_a, v_a, r_b, v_b)?;
    let p = params(k1, k2, gamma, weighting)?;
    let out = run_kernel(py, pts.len() * links.len(), || {
        let mut out = vec![0.0; pts.len()];
        batch::field(&pts, &links, &p, &mut out);
        out
    });
    Ok(out.into_pyarray(py))
}

#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn cumulative_field_gradient<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyArray2<f64>>,
    r_a: &Bound<'py, PyArray2<f64>>,
    v_a: &Bound<'py, PyArray2<f64>>,
    r_b: &Bound<'py, PyArray2<f64>>,
    v_b: &Bound<'py, PyArray2<f64>>,
    k1: f64,
    k2: f64,
    gamma: f64,
    weighting: u8,
) -> PyResult<ValuesAndGradients<'py>> {
    let pts = rows3(view2(points), "points")?;
    let links = links(r_a, v_a, r_b, v_b)?;
    let p = params(k1, k2, gamma, weighting)?;
    let (vals, grads) = run_kernel(py, pts.len() * links.len(), || {
        let mut out = vec![(0.0, [0.0; 3]); pts.len()];
        batch::field_gradient(&pts, &links, &p, &mut out);
        let vals: Vec<f64> = out.iter().map(|o| o.0).collect();
        let grads: Vec<f64> = out.iter().flat_map(|o| o.1).collect();
        (vals, grads)
    });
    let n = vals.len();
    let grads = numpy::ndarray::Array2::from_shape_vec((n, 3), grads)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok((vals.into_pyarray(py), grads.into_pyarray(py)))
}

#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn danger_vector<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyArray2<f64>>,
    r_a: &Bound<'py, PyArray2<f64>>,
    v_a: &Bound<'py, PyArray2<f64>>,
    r_b: &Bound<'py, PyArray2<f64>>,
    v_b: &Bound<'py, PyArray2<f64>>,
    k1: f64,
    k2: f64,
    gamma: f64,
    weighting: u8,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let pts = rows3(view2(points), "points")?;
    let links = links(r_a, v_a, r_b, v_b)?;
    let p = params(k1, k2, gamma, weighting)?;
    let flat = run_kernel(py, pts.len() * links.len(), || {
        let mut out = vec![[0.0; 3]; pts.len()];
        batch::danger_vector(&pts, &links, &p, &mut out);
        out.into_iter().flatten().collect::<Vec<f64>>()
    });
    let n = pts.len();
    let arr = numpy::ndarray::Array2::from_shape_vec((n, 3), flat)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(arr.into_pyarray(py))
}

#[pyfunction]
fn elementary_field<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    r_t: PyReadonlyArray1<'py, f64>,
    v_t: PyReadonlyArray1<'py, f64>,
    k1: f64,
    k2: f64,
    gamma: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let pts = rows3(points.as_array(), "points")?;
    let rt = vec3(&r_t, "r_t")?;
    let vt = vec3(&v_t, "v_t")?;
    let p = params(k1, k2, gamma, 0)?;
    let out: Vec<f64> = pts
        .iter()
        .map(|r| kernel::elementary_field(r, &rt, &vt, &p))
        .collect();
    Ok(out.into_pyarray(py))
}

/// Rows of a (rows, cols) array as a row-major Vec (any strides).
fn row_major(a: ArrayView2<'_, f64>, rows: usize, cols: usize, name: &str) -> PyResult<Vec<f64>> {
    if a.nrows() != rows || a.ncols() != cols {
        return Err(PyValueError::new_err(format!(
            "{name} must have shape ({rows}, {cols}), got ({}, {})",
            a.nrows(),
            a.ncols()
        )));
    }
    Ok(a.iter().copied().collect())
}

type SubtaskArrays<'py> = (
    Bound<'py, PyArray3<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
);

/// The controller's danger subtask on a chain (rust/src/chain.rs), for
/// python/dangerfield/control.py: returns (closest (N, L, 3), field points
/// (N, 3), distances (N,), values (N,), danger vectors (N, 3), torque (nv,)).
#[pyfunction]
#[pyo3(signature = (obstacles, radii, chain, jacobian, dq, point_support, segment_support, k_f, k1, k2, gamma, weighting))]
#[allow(clippy::too_many_arguments)]
fn chain_subtask<'py>(
    py: Python<'py>,
    obstacles: PyReadonlyArray2<'py, f64>,
    radii: Option<PyReadonlyArray1<'py, f64>>,
    chain: PyReadonlyArray2<'py, f64>,
    jacobian: PyReadonlyArray2<'py, f64>,
    dq: PyReadonlyArray1<'py, f64>,
    point_support: PyReadonlyArray2<'py, f64>,
    segment_support: PyReadonlyArray2<'py, f64>,
    k_f: f64,
    k1: f64,
    k2: f64,
    gamma: f64,
    weighting: u8,
) -> PyResult<SubtaskArrays<'py>> {
    let obs = rows3(obstacles.as_array(), "obstacles")?;
    let pts = rows3(chain.as_array(), "chain")?;
    if pts.len() < 2 {
        return Err(PyValueError::new_err(format!(
            "the chain must have at least 2 points (one segment), got {}",
            pts.len()
        )));
    }
    let jac = jacobian.as_array();
    if jac.nrows() != 6 {
        return Err(PyValueError::new_err(format!(
            "jacobian must have shape (6, nv), got ({}, {})",
            jac.nrows(),
            jac.ncols()
        )));
    }
    let nv = jac.ncols();
    let mut cols = Vec::with_capacity(nv);
    for c in 0..nv {
        let col: chain::Column = std::array::from_fn(|i| jac[[i, c]]);
        if !col.iter().all(|x| x.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "jacobian must be finite, got {col:?} in column {c}"
            )));
        }
        cols.push(col);
    }
    let dq: Vec<f64> = dq.as_array().iter().copied().collect();
    if !dq.iter().all(|x| x.is_finite()) {
        return Err(PyValueError::new_err("dq must be finite"));
    }
    let ps = row_major(point_support.as_array(), pts.len(), nv, "point_support")?;
    let l = pts.len().saturating_sub(1);
    let ss = row_major(segment_support.as_array(), l, nv, "segment_support")?;
    let radii: Option<Vec<f64>> = radii.map(|r| r.as_array().iter().copied().collect());
    if let Some(r) = &radii {
        if !r.iter().all(|x| x.is_finite()) {
            return Err(PyValueError::new_err("radii must be finite"));
        }
    }
    let p = params(k1, k2, gamma, weighting)?;
    let err = |e: chain::ChainError| PyValueError::new_err(e.0);
    let s = py
        .detach(|| {
            let vel = chain::point_velocities(&pts, &cols, &dq, &ps)?;
            chain::subtask(&obs, radii.as_deref(), &pts, &vel, &cols, &ss, k_f, &p)
        })
        .map_err(err)?;
    let n = obs.len();
    let shape = |e: numpy::ndarray::ShapeError| PyValueError::new_err(e.to_string());
    let closest = numpy::ndarray::Array3::from_shape_vec(
        (n, l, 3),
        s.closest.into_iter().flatten().collect(),
    )
    .map_err(shape)?;
    let field_points = numpy::ndarray::Array2::from_shape_vec(
        (n, 3),
        s.field_points.into_iter().flatten().collect(),
    )
    .map_err(shape)?;
    let dvec = numpy::ndarray::Array2::from_shape_vec(
        (n, 3),
        s.danger_vectors.into_iter().flatten().collect(),
    )
    .map_err(shape)?;
    Ok((
        closest.into_pyarray(py),
        field_points.into_pyarray(py),
        s.distances.into_pyarray(py),
        s.values.into_pyarray(py),
        dvec.into_pyarray(py),
        s.torque.into_pyarray(py),
    ))
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(link_integrals, m)?)?;
    m.add_function(wrap_pyfunction!(cumulative_field, m)?)?;
    m.add_function(wrap_pyfunction!(cumulative_field_gradient, m)?)?;
    m.add_function(wrap_pyfunction!(danger_vector, m)?)?;
    m.add_function(wrap_pyfunction!(elementary_field, m)?)?;
    m.add_function(wrap_pyfunction!(chain_subtask, m)?)?;
    Ok(())
}
