//! Branching from saved FMU states: warm up, save both FMUs' states (fmi2GetFMUstate) with
//! the loop's own, and run variants from there without repeating the warm-up.

use std::time::Instant;

use cosim::records::Carry;
use cosim::{Clock, Recorder, Result, Scenario, Slave, Value};

use super::imported::StateId;
use super::library::FmuLib;
use super::run::{initialize, run_recorded, NativeLoop, Options, RunOutput, Timing};

/// A continuation from the warm-up state: a number of further cycles, optionally another
/// communication step and new values of tunable parameters (set after the restore, before the
/// variant's first step). The learning parameters of the controller are `fixed`; its only
/// tunable ones are the external gains K1_external..k_external (with external_gains = true,
/// applied from the next cycle start). Setting a fixed parameter is refused with the list of
/// the FMU's tunable ones.
#[derive(Clone, Debug, PartialEq)]
pub struct Variant {
    pub name: String,
    pub cycles: usize,
    pub step_size: Option<f64>,
    /// (FMU: "plant" or "controller", parameter name, value).
    pub params: Vec<(String, String, Value)>,
}

impl Variant {
    /// "NAME:cycles=N[,step_size=H][,[plant.|controller.]PARAM=VALUE...]" (or "NAME:N").
    pub fn parse(spec: &str) -> Result<Variant> {
        let (name, rest) = spec.split_once(':').ok_or_else(|| {
            format!("variant '{spec}': expected NAME:cycles=N[,step_size=H][,PARAM=VALUE]")
        })?;
        if name.is_empty()
            || !name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        {
            return Err(format!("variant '{spec}': the name must be [A-Za-z0-9._-]+").into());
        }
        let mut v = Variant {
            name: name.to_string(),
            cycles: 0,
            step_size: None,
            params: Vec::new(),
        };
        for item in rest.split(',') {
            let (key, value) = item.split_once('=').unwrap_or(("cycles", item));
            let (key, value) = (key.trim(), value.trim());
            let bad = || format!("variant '{spec}': bad value '{value}' for {key}");
            match key {
                "cycles" => v.cycles = value.parse().map_err(|_| bad())?,
                "step_size" | "h" => v.step_size = Some(value.parse().map_err(|_| bad())?),
                _ => {
                    let (fmu, param) = match key.split_once('.') {
                        Some((f @ ("plant" | "controller"), p)) => (f, p),
                        Some(_) => {
                            return Err(format!(
                                "variant '{spec}': '{key}': prefix a parameter with plant. or controller."
                            )
                            .into())
                        }
                        None => ("controller", key),
                    };
                    let value = match value {
                        "true" => Value::Bool(true),
                        "false" => Value::Bool(false),
                        x => Value::Number(x.parse().map_err(|_| bad())?),
                    };
                    v.params.push((fmu.to_string(), param.to_string(), value));
                }
            }
        }
        if v.cycles == 0 {
            return Err(format!("variant '{spec}': cycles must be at least 1").into());
        }
        Ok(v)
    }
}

/// Is `name` a tunable parameter of `lib` (settable in Step Mode)? The error lists the
/// FMU's tunable parameters.
pub fn check_tunable(lib: &FmuLib, fmu: &str, name: &str) -> Result<()> {
    let var = lib.var(name)?;
    if var.causality == "parameter" && var.variability == "tunable" {
        return Ok(());
    }
    let tunable: Vec<&str> = lib
        .variables()
        .iter()
        .filter(|v| v.causality == "parameter" && v.variability == "tunable")
        .map(|v| v.name.as_str())
        .collect();
    Err(format!(
        "{fmu}: '{name}' is a {} {} variable and cannot be set after initialization; \
         tunable parameters of this FMU: {}",
        var.variability,
        var.causality,
        if tunable.is_empty() {
            "none".to_string()
        } else {
            tunable.join(", ")
        }
    )
    .into())
}

/// Saved FMU states of both instances plus what the loop and the recorder carry.
#[derive(Clone, Debug)]
pub struct Saved {
    plant: StateId,
    controller: StateId,
    clock: Clock,
    cycle: usize,
    carry: Carry,
}

/// fmi2GetFMUstate of both FMUs, with the loop's and the recorder's state.
pub fn save(lp: &mut NativeLoop, rec: &Recorder) -> Result<Saved> {
    Ok(Saved {
        plant: lp.plant.get_fmu_state()?,
        controller: lp.controller.get_fmu_state()?,
        clock: lp.clock,
        cycle: lp.cycle,
        carry: rec.carry.clone(),
    })
}

/// fmi2SetFMUstate of both FMUs and the loop's and the recorder's state back to `saved`.
pub fn restore(lp: &mut NativeLoop, rec: &mut Recorder, saved: &Saved) -> Result<()> {
    lp.plant.set_fmu_state(saved.plant)?;
    lp.controller.set_fmu_state(saved.controller)?;
    lp.clock = saved.clock;
    lp.cycle = saved.cycle;
    rec.carry = saved.carry.clone();
    Ok(())
}

/// Set a tunable parameter in Step Mode (refused with the FMU's tunable ones if `name` is not
/// tunable).
pub fn set_tunable(lp: &mut NativeLoop, fmu: &str, name: &str, value: &Value) -> Result<()> {
    let inst = match fmu {
        "plant" => &mut lp.plant,
        "controller" => &mut lp.controller,
        other => return Err(format!("no FMU '{other}' (plant, controller)").into()),
    };
    check_tunable(inst.lib(), fmu, name)?;
    inst.set_parameter(name, value)
}

#[derive(Clone, Debug)]
pub struct BranchOutput {
    pub warmup: RunOutput,
    pub variants: Vec<(Variant, RunOutput)>,
    /// Seconds to save both FMU states, and per restore.
    pub save_seconds: f64,
    pub restore_seconds: Vec<f64>,
}

/// Warm up `warmup` cycles, save both FMUs' states, then run every variant from the restored
/// states (in the given order, each from the same saved point).
pub fn branch_loaded(
    plant: &FmuLib,
    controller: &FmuLib,
    scenario: &Scenario,
    warmup: usize,
    variants: &[Variant],
    opts: &Options,
) -> Result<BranchOutput> {
    let t_wall = Instant::now();
    if opts.model_exchange.is_some() {
        return Err("branch runs Co-Simulation only (the FMU states of a Model Exchange run are not branched here)".into());
    }
    let opts = Options {
        no_set_prior: false,
        ..opts.clone()
    };
    // Refuse a variant that sets a fixed parameter before spending the warm-up.
    for v in variants {
        for (fmu, name, _) in &v.params {
            let lib = if fmu == "plant" { plant } else { controller };
            check_tunable(lib, fmu, name).map_err(|e| format!("variant {}: {e}", v.name))?;
        }
    }
    let mut lp = initialize(plant, controller, scenario, &opts)?;
    let mut rec = Recorder::new(
        &mut lp.controller,
        scenario.record_every,
        &scenario.record_cycles,
    )?;
    let name = format!("{} warm-up", scenario.name);
    let loop_s = run_recorded(&mut lp, &mut rec, warmup, &name, opts.progress)?;
    let warm = RunOutput {
        scenario: Scenario {
            cycles: warmup,
            ..scenario.clone()
        },
        cycles: std::mem::take(&mut rec.cycles),
        trace: std::mem::take(&mut rec.trace),
        timing: Timing::of(warmup, lp.clock.k, loop_s, t_wall.elapsed().as_secs_f64()),
        model_exchange: None,
    };
    let t = Instant::now();
    let saved = save(&mut lp, &rec)?;
    let save_seconds = t.elapsed().as_secs_f64();
    let mut out = Vec::new();
    let mut restore_seconds = Vec::new();
    for v in variants {
        let t = Instant::now();
        restore(&mut lp, &mut rec, &saved)?;
        restore_seconds.push(t.elapsed().as_secs_f64());
        if let Some(h) = v.step_size {
            lp.set_step_size(h)?;
        }
        for (fmu, name, value) in &v.params {
            set_tunable(&mut lp, fmu, name, value)?;
        }
        let k_start = lp.clock.k;
        let name = format!("{} {}", scenario.name, v.name);
        let loop_s = run_recorded(&mut lp, &mut rec, v.cycles, &name, opts.progress)?;
        let sc = Scenario {
            name: format!("{}-{}", scenario.name, v.name),
            step_size: lp.clock.h,
            cycles: v.cycles,
            ..scenario.clone()
        };
        out.push((
            v.clone(),
            RunOutput {
                scenario: sc,
                cycles: std::mem::take(&mut rec.cycles),
                trace: std::mem::take(&mut rec.trace),
                timing: Timing::of(v.cycles, lp.clock.k - k_start, loop_s, loop_s),
                model_exchange: None,
            },
        ));
    }
    Ok(BranchOutput {
        warmup: warm,
        variants: out,
        save_seconds,
        restore_seconds,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variants_parse() {
        let v = Variant::parse("fine:cycles=2,step_size=5e-5").unwrap();
        assert_eq!(
            v,
            Variant {
                name: "fine".into(),
                cycles: 2,
                step_size: Some(5e-5),
                params: vec![],
            }
        );
        let v = Variant::parse("ext:cycles=1,K1_external=-400,plant.u=1,controller.learning=false")
            .unwrap();
        assert_eq!(
            v.params,
            vec![
                (
                    "controller".into(),
                    "K1_external".into(),
                    Value::Number(-400.0)
                ),
                ("plant".into(), "u".into(), Value::Number(1.0)),
                ("controller".into(), "learning".into(), Value::Bool(false)),
            ]
        );
        assert!(Variant::parse("x:cycles=1,other.p=1").is_err());
        assert_eq!(Variant::parse("a:3").unwrap().cycles, 3);
        assert!(Variant::parse("a").is_err());
        assert!(Variant::parse("a:cycles=0").is_err());
        assert!(Variant::parse("a b:1").is_err());
    }
}
