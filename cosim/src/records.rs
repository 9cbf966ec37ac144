//! What the masters record of a run — one row per cycle (`cycles.csv`) and sampled rows of the
//! trajectory (`trace.csv`) — as named fields, the columns defined once, and the [`Recorder`]
//! hook that fills them. The files are written in the same bytes as the fmpy master's
//! (Python's `repr` of every float, see [`py_repr`]).

use std::collections::BTreeSet;
use std::io::Write;
use std::path::Path;

use fmi2_slave::VarType;

use crate::coupled::{Hooks, Loop};
use crate::slave::{Error, Group, Result, Slave};

/// A value of a CSV cell, written as the fmpy master writes it.
pub trait Cell {
    fn write_cell(&self, out: &mut String);
}

impl Cell for f64 {
    fn write_cell(&self, out: &mut String) {
        out.push_str(&py_repr(*self));
    }
}

impl Cell for usize {
    fn write_cell(&self, out: &mut String) {
        out.push_str(&self.to_string());
    }
}

impl Cell for bool {
    fn write_cell(&self, out: &mut String) {
        out.push(if *self { '1' } else { '0' });
    }
}

/// A row type: named fields whose names, in order, are the CSV columns.
macro_rules! row {
    ($(#[$meta:meta])* pub struct $name:ident { $($(#[$fmeta:meta])* $field:ident : $ty:ty = $column:literal,)* }) => {
        $(#[$meta])*
        #[derive(Clone, Debug, PartialEq)]
        pub struct $name { $($(#[$fmeta])* pub $field: $ty,)* }

        impl $name {
            pub const COLUMNS: &'static [&'static str] = &[$($column),*];

            /// The row as a CSV line (with the newline).
            pub fn write_csv(&self, out: &mut String) {
                let mut first = true;
                $(
                    if !first {
                        out.push(',');
                    }
                    first = false;
                    self.$field.write_cell(out);
                )*
                let _ = first;
                out.push('\n');
            }
        }
    };
}

/// The controller outputs of the gains a cycle ran with (and the learner's proposal): the
/// columns of [`CycleRow`]'s gain fields, which are the outputs' names.
pub fn gain_outputs() -> &'static [&'static str] {
    &CycleRow::COLUMNS[1..9]
}

/// The controller outputs of a trace row: the columns of [`TraceRow`]'s controller fields.
pub fn trace_outputs() -> &'static [&'static str] {
    &TraceRow::COLUMNS[6..]
}

row! {
    /// One finished cycle: the gains it ran with, its cost and where it landed.
    pub struct CycleRow {
        cycle: usize = "cycle",
        k1: f64 = "K1",
        k2: f64 = "K2",
        k3: f64 = "K3",
        k: f64 = "k",
        k1_candidate: f64 = "K1_candidate",
        k2_candidate: f64 = "K2_candidate",
        k3_candidate: f64 = "K3_candidate",
        k_candidate: f64 = "k_candidate",
        /// The safeguard refused the candidate the cycle was to run with.
        gains_rejected: bool = "gains_rejected",
        /// The cost the controller computed for this cycle at its end.
        q: f64 = "Q",
        /// The tracking error at the last communication point before the reset.
        z1_end: f64 = "z1_end",
        z2_end: f64 = "z2_end",
        z3_end: f64 = "z3_end",
        x_end: f64 = "x_end",
        v_end: f64 = "v_end",
    }
}

row! {
    /// One sample of the trajectory at a communication point.
    pub struct TraceRow {
        t: f64 = "t",
        cycle: usize = "cycle",
        x: f64 = "x",
        v: f64 = "v",
        acc: f64 = "acc",
        i: f64 = "i",
        u: f64 = "u",
        x_ref: f64 = "x_ref",
        v_ref: f64 = "v_ref",
        a_ref: f64 = "a_ref",
        z1: f64 = "z1",
        z2: f64 = "z2",
        z3: f64 = "z3",
    }
}

/// What the recorder carries from one cycle to the next (saved with the FMU states when a
/// run branches).
#[derive(Clone, Debug, PartialEq)]
pub struct Carry {
    /// [`gain_outputs`] at the start of the running cycle.
    pub gains: [f64; 8],
    pub rejected: bool,
    z_end: [f64; 3],
    y_end: [f64; 4],
}

/// The controller outputs the recorder reads.
#[derive(Clone, Debug)]
struct RecorderSignals {
    gains: Group,
    q: Group,
    z: Group,
    trace: Group,
    rejected: Group,
}

/// What [`Recorder::on_cycle`] calls after every cycle.
pub type OnCycle = Box<dyn FnMut(&CycleRow)>;

/// The standard recording hook: cycle rows always, trace rows every `record_every` macro
/// steps of the cycles in `record_cycles` (all cycles if empty; none if `record_every` is 0),
/// never on the event step (its outputs are the reset state).
pub struct Recorder {
    pub record_every: usize,
    pub record_cycles: BTreeSet<usize>,
    pub cycles: Vec<CycleRow>,
    pub trace: Vec<TraceRow>,
    pub carry: Carry,
    signals: RecorderSignals,
    /// Called after every cycle with its row (a progress bar).
    pub on_cycle: Option<OnCycle>,
}

impl Recorder {
    /// A recorder of the loop whose controller is `controller`, reading the gains the first
    /// cycle runs with.
    pub fn new(
        controller: &mut impl Slave,
        record_every: usize,
        record_cycles: &[usize],
    ) -> Result<Recorder> {
        let c = &*controller;
        let signals = RecorderSignals {
            gains: c.group(gain_outputs(), VarType::Real)?,
            q: c.group(&["Q"], VarType::Real)?,
            z: c.group(&["z1", "z2", "z3"], VarType::Real)?,
            trace: c.group(trace_outputs(), VarType::Real)?,
            rejected: c.group(&["gains_rejected"], VarType::Boolean)?,
        };
        let mut r = Recorder {
            record_every,
            record_cycles: record_cycles.iter().copied().collect(),
            cycles: Vec::new(),
            trace: Vec::new(),
            carry: Carry {
                gains: [0.0; 8],
                rejected: false,
                z_end: [f64::NAN; 3],
                y_end: [f64::NAN; 4],
            },
            signals,
            on_cycle: None,
        };
        r.carry.gains = r.read_gains(controller)?;
        r.carry.rejected = r.read_rejected(controller)?;
        Ok(r)
    }

    fn read_gains(&self, c: &mut impl Slave) -> Result<[f64; 8]> {
        let mut g = [0.0; 8];
        c.get_real(&self.signals.gains, &mut g)?;
        Ok(g)
    }

    fn read_rejected(&self, c: &mut impl Slave) -> Result<bool> {
        let mut b = [false];
        c.get_boolean(&self.signals.rejected, &mut b)?;
        Ok(b[0])
    }

    /// Whether trace rows are recorded in `cycle`.
    pub fn records(&self, cycle: usize) -> bool {
        self.record_every > 0
            && (self.record_cycles.is_empty() || self.record_cycles.contains(&cycle))
    }

    /// The costs of the recorded cycles.
    pub fn q(&self) -> Vec<f64> {
        self.cycles.iter().map(|c| c.q).collect()
    }

    /// At the cycle's last instant before the reset: the tracking error and the plant
    /// outputs `y` there.
    pub fn end_of_cycle(&mut self, controller: &mut impl Slave, y: [f64; 4]) -> Result<()> {
        let mut z = [0.0; 3];
        controller.get_real(&self.signals.z, &mut z)?;
        self.carry.z_end = z;
        self.carry.y_end = y;
        Ok(())
    }

    /// One trace row at time `t` of cycle `cycle` with the plant outputs `y`.
    pub fn sample(
        &mut self,
        controller: &mut impl Slave,
        t: f64,
        cycle: usize,
        y: [f64; 4],
    ) -> Result<()> {
        let mut r = [0.0; 7];
        controller.get_real(&self.signals.trace, &mut r)?;
        self.trace.push(TraceRow {
            t,
            cycle,
            x: y[0],
            v: y[1],
            acc: y[2],
            i: y[3],
            u: r[0],
            x_ref: r[1],
            v_ref: r[2],
            a_ref: r[3],
            z1: r[4],
            z2: r[5],
            z3: r[6],
        });
        Ok(())
    }

    /// After the controller has finished cycle `cycle` (Q, the next gains): its row.
    pub fn finish_cycle(&mut self, controller: &mut impl Slave, cycle: usize) -> Result<()> {
        let after = self.read_gains(controller)?;
        let mut q = [0.0];
        controller.get_real(&self.signals.q, &mut q)?;
        let (g, c) = (self.carry.gains, &self.carry);
        let row = CycleRow {
            cycle,
            k1: g[0],
            k2: g[1],
            k3: g[2],
            k: g[3],
            k1_candidate: g[4],
            k2_candidate: g[5],
            k3_candidate: g[6],
            k_candidate: g[7],
            gains_rejected: c.rejected,
            q: q[0],
            z1_end: c.z_end[0],
            z2_end: c.z_end[1],
            z3_end: c.z_end[2],
            x_end: c.y_end[0],
            v_end: c.y_end[1],
        };
        self.carry.rejected = self.read_rejected(controller)?;
        self.carry.gains = after;
        if let Some(f) = self.on_cycle.as_mut() {
            f(&row);
        }
        self.cycles.push(row);
        Ok(())
    }
}

impl<P: Slave, C: Slave> Hooks<P, C> for Recorder {
    fn step_finished(&mut self, lp: &mut Loop<P, C>, cycle: usize, k: usize) -> Result<()> {
        let steps = lp.clock.steps;
        if k + 2 == steps || steps == 1 {
            // The last communication point before the reset: the cycle's end.
            self.end_of_cycle(&mut lp.controller, lp.y)?;
        }
        if self.records(cycle) && (k + 1).is_multiple_of(self.record_every) && k + 1 != steps {
            let t = lp.step_start + lp.clock.h;
            self.sample(&mut lp.controller, t, cycle, lp.y)?;
        }
        Ok(())
    }

    fn cycle_finished(&mut self, lp: &mut Loop<P, C>, cycle: usize) -> Result<()> {
        self.finish_cycle(&mut lp.controller, cycle)
    }
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |e| Error::master(format!("{}: {e}", path.display()))
}

/// Write rows with their header as the fmpy master does.
fn write_rows<R>(
    path: &Path,
    columns: &[&str],
    rows: &[R],
    line: impl Fn(&R, &mut String),
) -> Result<()> {
    let f = std::fs::File::create(path).map_err(io_err(path))?;
    let mut w = std::io::BufWriter::new(f);
    let mut buf = columns.join(",");
    buf.push('\n');
    for r in rows {
        line(r, &mut buf);
        if buf.len() > 1 << 16 {
            w.write_all(buf.as_bytes()).map_err(io_err(path))?;
            buf.clear();
        }
    }
    w.write_all(buf.as_bytes()).map_err(io_err(path))?;
    w.flush().map_err(io_err(path))
}

/// cycles.csv.
pub fn write_cycles(path: &Path, rows: &[CycleRow]) -> Result<()> {
    write_rows(path, CycleRow::COLUMNS, rows, CycleRow::write_csv)
}

/// trace.csv.
pub fn write_trace(path: &Path, rows: &[TraceRow]) -> Result<()> {
    write_rows(path, TraceRow::COLUMNS, rows, TraceRow::write_csv)
}

/// Python's `repr(float)`: the shortest representation that round-trips (Rust's `{:?}` is
/// the same digits) with Python's exponent style (`1e-05`, `1.5e+16`).
pub fn py_repr(x: f64) -> String {
    if x.is_nan() {
        return "nan".into();
    }
    if x.is_infinite() {
        return if x > 0.0 { "inf" } else { "-inf" }.into();
    }
    let s = format!("{x:?}");
    match s.find('e') {
        None => s,
        Some(i) => {
            let (mantissa, exp) = (&s[..i], &s[i + 1..]);
            let (sign, digits) = match exp.strip_prefix('-') {
                Some(d) => ('-', d),
                None => ('+', exp),
            };
            format!("{mantissa}e{sign}{digits:0>2}")
        }
    }
}

/// C's `%.{p}g` (Python's `f"{x:.{p}g}"`), for messages.
pub fn fmt_g(x: f64, p: usize) -> String {
    if !x.is_finite() {
        return py_repr(x);
    }
    if x == 0.0 {
        return if x.is_sign_negative() { "-0" } else { "0" }.into();
    }
    let p = p.max(1);
    let e = format!("{:.*e}", p - 1, x);
    let (mantissa, exp) = e.split_once('e').expect("exponent");
    let exp: i32 = exp.parse().expect("exponent");
    let strip = |s: &str| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s.to_string()
        }
    };
    if exp < -4 || exp >= p as i32 {
        let sign = if exp < 0 { '-' } else { '+' };
        format!("{}e{sign}{:02}", strip(mantissa), exp.abs())
    } else {
        let decimals = (p as i32 - 1 - exp).max(0) as usize;
        strip(&format!("{x:.decimals$}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn py_repr_matches_python() {
        // repr() of the same floats in CPython 3.11.
        let cases = [
            (1e-5, "1e-05"),
            (1.5e-5, "1.5e-05"),
            (-2.5e-7, "-2.5e-07"),
            (1e16, "1e+16"),
            (1.2345e20, "1.2345e+20"),
            (1e-4, "0.0001"),
            (0.0001234, "0.0001234"),
            (123.0, "123.0"),
            (0.0, "0.0"),
            (-0.0, "-0.0"),
            (1e300, "1e+300"),
            (5e-324, "5e-324"),
            (9999999999999998.0, "9999999999999998.0"),
            (0.1 + 0.2, "0.30000000000000004"),
            (1.0, "1.0"),
            (f64::NAN, "nan"),
            (f64::NEG_INFINITY, "-inf"),
        ];
        for (x, want) in cases {
            assert_eq!(py_repr(x), want, "{x:?}");
        }
    }

    #[test]
    fn fmt_g_matches_c() {
        for (x, p, want) in [
            (74.123456, 4, "74.12"),
            (0.5, 9, "0.5"),
            (1e-5, 6, "1e-05"),
            (-500.0, 4, "-500"),
            (123456.0, 4, "1.235e+05"),
            (0.00012345, 3, "0.000123"),
            (9.99996, 4, "10"),
        ] {
            assert_eq!(fmt_g(x, p), want, "{x} {p}");
        }
    }

    #[test]
    fn rows_write_their_columns_in_order() {
        let r = TraceRow {
            t: 1e-5,
            cycle: 2,
            x: 0.0,
            v: 1.5,
            acc: -1.0,
            i: 0.25,
            u: 3.0,
            x_ref: 0.0,
            v_ref: 0.0,
            a_ref: 0.0,
            z1: 1e-20,
            z2: 0.0,
            z3: 0.0,
        };
        let mut s = String::new();
        r.write_csv(&mut s);
        assert_eq!(
            s,
            "1e-05,2,0.0,1.5,-1.0,0.25,3.0,0.0,0.0,0.0,1e-20,0.0,0.0\n"
        );
        assert_eq!(TraceRow::COLUMNS.len(), 13);
        assert_eq!(CycleRow::COLUMNS[9], "gains_rejected");
        assert_eq!(gain_outputs()[0], "K1");
        assert_eq!(gain_outputs()[7], "k_candidate");
        assert_eq!(
            trace_outputs(),
            ["u", "x_ref", "v_ref", "a_ref", "z1", "z2", "z3"]
        );
    }
}
