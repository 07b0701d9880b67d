//! Bindings of `cbefore-mavlink`: a whole tlog's bytes decoded into numpy columns per message
//! type (GIL released) with the decoder's counters, the reader's rotor-speed pass over them,
//! and the ESC assembler for live links. Conversions only; the rules live in the crate.

use cbefore_mavlink as mav;
use cbefore_mavlink::messages::ColumnData;
use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn kinds(names: Option<Vec<String>>) -> PyResult<mav::KindSet> {
    let Some(names) = names else {
        return Ok(mav::KindSet::all());
    };
    let mut ks = Vec::with_capacity(names.len());
    for n in &names {
        ks.push(mav::MessageKind::from_name(n).ok_or_else(|| {
            let known: Vec<_> = mav::MESSAGE_INFO.iter().map(|i| i.name).collect();
            value_error(format!(
                "message `{n}` is not decoded; known: {}",
                known.join(", ")
            ))
        })?);
    }
    Ok(mav::KindSet::of(&ks))
}

/// A 1-D column, or `(rows, width)` for an array field.
fn array<'py, T: numpy::Element + Copy>(
    py: Python<'py>,
    v: &[T],
    width: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let a = PyArray1::from_slice(py, v);
    if width == 1 {
        Ok(a.into_any())
    } else {
        Ok(a.reshape([v.len() / width, width])?.into_any())
    }
}

/// A decoded tlog (`decode_tlog`): columns per message type and counters.
#[pyclass(module = "cbefore._core", name = "TlogDecoded", frozen)]
pub struct TlogDecoded {
    inner: mav::DecodedTlog,
}

#[pymethods]
impl TlogDecoded {
    /// Frame and byte counters of the walk and the decode (see docs/readers.md).
    fn counters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = &self.inner.counts;
        let d = PyDict::new(py);
        d.set_item("frames", c.walk.frames)?;
        d.set_item("frame_bytes", c.walk.frame_bytes)?;
        d.set_item("skipped_bytes", c.walk.skipped_bytes)?;
        d.set_item("truncated_frames", c.walk.truncated_frames)?;
        d.set_item("truncated_bytes", c.walk.truncated_bytes)?;
        d.set_item("trailing_bytes", c.walk.trailing_bytes)?;
        d.set_item("decoded", c.decoded)?;
        d.set_item("bad_crc", c.bad_crc)?;
        d.set_item("undecoded", c.undecoded)?;
        d.set_item("first_time_us", c.first_time_us)?;
        Ok(d)
    }

    /// Columns of message `name` (e.g. `"ESC_STATUS"`): header columns `time_us`, `frame`,
    /// `sysid`, `compid`, `seq`, `protocol`, `signed` and one per field (arrays as
    /// `(rows, length)`), in file order.
    fn columns<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyDict>> {
        let kind = mav::MessageKind::from_name(name)
            .ok_or_else(|| value_error(format!("message `{name}` is not decoded")))?;
        let (h, fields) = self.inner.tables.columns(kind);
        let d = PyDict::new(py);
        d.set_item("time_us", array(py, &h.time_us, 1)?)?;
        d.set_item("frame", array(py, &h.frame, 1)?)?;
        d.set_item("sysid", array(py, &h.sysid, 1)?)?;
        d.set_item("compid", array(py, &h.compid, 1)?)?;
        d.set_item("seq", array(py, &h.seq, 1)?)?;
        d.set_item("protocol", array(py, &h.protocol, 1)?)?;
        d.set_item("signed", array(py, &h.signed, 1)?)?;
        for (fname, c) in fields {
            let w = c.width;
            let a = match c.data {
                ColumnData::U8(v) => array(py, v, w)?,
                ColumnData::I8(v) => array(py, v, w)?,
                ColumnData::U16(v) => array(py, v, w)?,
                ColumnData::I16(v) => array(py, v, w)?,
                ColumnData::U32(v) => array(py, v, w)?,
                ColumnData::I32(v) => array(py, v, w)?,
                ColumnData::U64(v) => array(py, v, w)?,
                ColumnData::I64(v) => array(py, v, w)?,
                ColumnData::F32(v) => array(py, v, w)?,
                ColumnData::F64(v) => array(py, v, w)?,
            };
            d.set_item(fname, a)?;
        }
        Ok(d)
    }

    /// Rows decoded of message `name`.
    fn count(&self, name: &str) -> PyResult<usize> {
        let kind = mav::MessageKind::from_name(name)
            .ok_or_else(|| value_error(format!("message `{name}` is not decoded")))?;
        Ok(self.inner.tables.len(kind))
    }

    /// The tlog reader's pass over system `sysid`: its ATTITUDE and ESC messages in file
    /// order through one ESC assembler (GIL released). Returns `t_s`, `recv_s`, `rpm`
    /// (rows, width), `attitude_t_s`, `roll_rad`, `pitch_rad` and the assembler's counters.
    #[pyo3(signature = (sysid, n_motors=None, *, max_clock_age_s=0.05))]
    fn rotor_speeds<'py>(
        &self,
        py: Python<'py>,
        sysid: u8,
        n_motors: Option<i64>,
        max_clock_age_s: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        let r = py
            .detach(|| mav::rotor_speeds(&self.inner, sysid, n_motors, max_clock_age_s))
            .map_err(value_error)?;
        let d = PyDict::new(py);
        let f64s = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
        d.set_item("t_s", PyArray1::from_slice(py, &r.t_s))?;
        d.set_item("recv_s", PyArray1::from_slice(py, &r.recv_s))?;
        let rpm = PyArray1::from_slice(py, &r.rpm).reshape([r.t_s.len(), r.width])?;
        d.set_item("rpm", rpm)?;
        d.set_item("attitude_t_s", PyArray1::from_slice(py, &r.attitude_t_s))?;
        d.set_item("roll_rad", PyArray1::from_vec(py, f64s(&r.roll_rad)))?;
        d.set_item("pitch_rad", PyArray1::from_vec(py, f64s(&r.pitch_rad)))?;
        d.set_item("source", r.source.map(mav::EscSource::name))?;
        // as ints (a Vec<u8> would become bytes)
        let groups: Vec<usize> = r.groups.iter().map(|&g| usize::from(g)).collect();
        d.set_item("groups", groups)?;
        d.set_item("incomplete", r.incomplete)?;
        d.set_item("receive_time_rows", r.receive_time_rows)?;
        d.set_item("extrapolated_rows", r.extrapolated_rows)?;
        d.set_item("clock_resets", r.clock_resets)?;
        Ok(d)
    }
}

/// Decodes a whole tlog (`bytes`) with the GIL released; `messages` limits the decoded types
/// (names as in `tlog_messages()`; default all). Never raises for bad bytes: what could not be
/// used is counted.
#[pyfunction]
#[pyo3(signature = (data, messages=None))]
fn decode_tlog(
    py: Python<'_>,
    data: &[u8],
    messages: Option<Vec<String>>,
) -> PyResult<TlogDecoded> {
    let ks = kinds(messages)?;
    let inner = py.detach(|| mav::decode_tlog(data, ks));
    Ok(TlogDecoded { inner })
}

/// Static facts of the decoded message types: id, name, crc_extra, min_len, len and fields
/// (name, mav_type, array, offset, extension), generated from the MAVLink XML.
#[pyfunction]
fn tlog_messages<'py>(py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
    mav::MESSAGE_INFO
        .iter()
        .map(|m| {
            let d = PyDict::new(py);
            d.set_item("id", m.id)?;
            d.set_item("name", m.name)?;
            d.set_item("crc_extra", m.crc_extra)?;
            d.set_item("min_len", m.min_len)?;
            d.set_item("len", m.len)?;
            let fields: Vec<_> = m
                .fields
                .iter()
                .map(|f| (f.name, f.mav_type, f.array, f.offset, f.extension))
                .collect();
            d.set_item("fields", fields)?;
            Ok(d)
        })
        .collect()
}

/// The vendored MAVLink enums (`cbefore-mavlink/xml/enums.xml`, generated at build time):
/// enum name -> `[(entry name, value)]` in XML order.
#[pyfunction]
fn mavlink_enums<'py>(py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, entries) in mav::enums::ENUMS {
        d.set_item(*name, entries.to_vec())?;
    }
    Ok(d)
}

/// The ESC rotor-speed assembler (`cbefore.sources.mavlink.EscAssembler` wraps it). The
/// `max_clock_age_s=0.05` defaults in the signatures are `DEFAULT_MAX_CLOCK_AGE_S` written as a
/// literal (Python sees a constant expression as `...`); a test checks they agree.
#[pyclass(module = "cbefore._core", name = "EscAssembler")]
pub struct EscAssembler {
    inner: mav::EscAssembler,
}

fn vector<'py>(
    py: Python<'py>,
    v: Option<mav::RotorVector>,
) -> Option<(f64, Bound<'py, PyArray1<f64>>)> {
    v.map(|v| (v.t_s, PyArray1::from_vec(py, v.rpm)))
}

#[pymethods]
impl EscAssembler {
    #[new]
    #[pyo3(signature = (n_motors=None, *, max_clock_age_s=0.05))]
    fn new(n_motors: Option<i64>, max_clock_age_s: f64) -> PyResult<Self> {
        let inner =
            mav::EscAssembler::with_count(n_motors, max_clock_age_s).map_err(value_error)?;
        Ok(Self { inner })
    }

    /// The crate's default ATTITUDE age limit (seconds).
    #[staticmethod]
    fn default_max_clock_age_s() -> f64 {
        mav::assemble::DEFAULT_MAX_CLOCK_AGE_S
    }

    /// Feeds an ESC_STATUS part; returns `(t_s, rpm)` when it completes a vector.
    fn esc_status<'py>(
        &mut self,
        py: Python<'py>,
        index: u8,
        time_usec: u64,
        rpm: [f64; 4],
        recv_s: f64,
    ) -> Option<(f64, Bound<'py, PyArray1<f64>>)> {
        vector(py, self.inner.esc_status(index, time_usec, rpm, recv_s))
    }

    /// Feeds an ESC_TELEMETRY group whose first ESC is `first` (0, 4, 8).
    fn esc_telemetry<'py>(
        &mut self,
        py: Python<'py>,
        first: u8,
        rpm: [f64; 4],
        recv_s: f64,
    ) -> Option<(f64, Bound<'py, PyArray1<f64>>)> {
        vector(py, self.inner.esc_telemetry(first, rpm, recv_s))
    }

    /// Maps an ATTITUDE's `time_boot_ms` onto the continuous clock (and keeps it as the
    /// clock of the ESC_TELEMETRY of the same pass).
    fn attitude(&mut self, time_boot_ms: u32, recv_s: f64) -> f64 {
        self.inner.attitude(time_boot_ms, recv_s)
    }

    #[getter]
    fn n_motors(&self) -> Option<usize> {
        self.inner.n_motors()
    }
    #[getter]
    fn max_clock_age_s(&self) -> f64 {
        self.inner.max_clock_age_s()
    }
    #[getter]
    fn groups(&self) -> Option<Vec<usize>> {
        self.inner
            .groups()
            .map(|g| g.iter().map(|&x| usize::from(x)).collect())
    }
    #[getter]
    fn source(&self) -> Option<&'static str> {
        self.inner.source().map(mav::EscSource::name)
    }
    #[getter]
    fn emitted(&self) -> u64 {
        self.inner.emitted()
    }
    #[getter]
    fn incomplete(&self) -> u64 {
        self.inner.incomplete()
    }
    #[getter]
    fn receive_time_rows(&self) -> u64 {
        self.inner.receive_time_rows()
    }
    #[getter]
    fn extrapolated_rows(&self) -> u64 {
        self.inner.extrapolated_rows()
    }
    #[getter]
    fn usec_clock_resets(&self) -> u64 {
        self.inner.usec_clock_resets()
    }
    #[getter]
    fn boot_clock_resets(&self) -> u64 {
        self.inner.boot_clock_resets()
    }
}

/// Registers the tlog decoder's classes and functions.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<TlogDecoded>()?;
    m.add_class::<EscAssembler>()?;
    m.add_function(wrap_pyfunction!(decode_tlog, m)?)?;
    m.add_function(wrap_pyfunction!(tlog_messages, m)?)?;
    m.add_function(wrap_pyfunction!(mavlink_enums, m)?)?;
    Ok(())
}
