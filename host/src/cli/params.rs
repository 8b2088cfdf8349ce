//! `damper-host params`: the parameters in effect and the constants derived from them.

use damper_host::config::DamperKind;
use std::io::Write;

use super::{CommandError, ModelArgs};

/// Arguments of `params`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    model: ModelArgs,
}

/// Prints the configuration as TOML followed by the derived damper constants as comments.
pub fn run(args: &Args) -> Result<(), CommandError> {
    super::console::require_open_stdout()?;
    let mut out = super::console::stdout();
    let config = args.model.load()?;
    write!(out, "{}", toml::to_string_pretty(&config)?)?;
    let g = &config.damper;
    let [front, rear] = config.half_car_struts(DamperKind::Sequential);
    let one_dof = config.strut_config(DamperKind::Sequential, config.one_dof.spring_n_per_m);
    let alpha = g.effective_area_m2();
    writeln!(out)?;
    writeln!(out, "# derived (docs/design.md §3.1)")?;
    writeln!(out, "# K_o = {:.5e} Pa s^2/m^2", g.orifice_coefficient())?;
    writeln!(out, "# lambda = {:.6}", g.pressure_ratio())?;
    writeln!(out, "# alpha = {alpha:.5e} m^2")?;
    writeln!(
        out,
        "# alpha K_o = {:.1} N s^2/m^2",
        alpha * g.orifice_coefficient()
    )?;
    writeln!(
        out,
        "# gas stiffness at Z = 0 = {:.2} N/m",
        g.gas_stiffness_at_rest_n_per_m()
    )?;
    for (name, strut) in [("1-DOF", one_dof), ("front", front), ("rear", rear)] {
        writeln!(
            out,
            "# P12_0 {name}: {:.5e} Pa (force cap {:.1} N)",
            strut.relief_pressure_pa,
            strut.relief_pressure_pa * alpha
        )?;
    }
    Ok(())
}
