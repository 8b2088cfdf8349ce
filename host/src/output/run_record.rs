//! How a run was made, as its directory records it: the tool that ran it (version and commit),
//! the machine and OS it ran on, and the resolved parameters as `params.toml`, the text
//! `damper-host params` prints for them (so `--config params.toml` runs the same parameters).

use serde::{Deserialize, Serialize};

use crate::config::{Config, DamperKind};
use crate::files::input::{read_input_text, InputKind, Links};

/// The resolved parameters of a run, in its directory.
pub const PARAMS_FILE: &str = "params.toml";

/// The build of the tool that wrote a run.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ToolRecord {
    /// The program (`damper-host`).
    pub name: String,
    /// Its crate version.
    pub version: String,
    /// The git commit it was built from ("unknown" when built outside a git checkout).
    pub commit: String,
}

impl ToolRecord {
    /// This build.
    pub fn this_build() -> Self {
        Self {
            name: env!("CARGO_PKG_NAME").into(),
            version: env!("CARGO_PKG_VERSION").into(),
            commit: env!("DAMPER_HOST_COMMIT").into(),
        }
    }

    /// "damper-host 0.1.0 (commit 4ec879b)".
    pub fn describe(&self) -> String {
        let short: String = self.commit.chars().take(12).collect();
        format!("{} {} (commit {short})", self.name, self.version)
    }
}

/// The machine a run ran on. Each fact is "unknown" where the system does not say.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct MachineRecord {
    /// Host name.
    pub hostname: String,
    /// Operating system (`PRETTY_NAME` of os-release, else the kernel's name).
    pub os: String,
    /// Kernel name and release (`uname -sr`).
    pub kernel: String,
    /// Processor architecture (`uname -m`).
    pub arch: String,
    /// CPUs this process may run on.
    pub cpus: usize,
    /// CPU model (the first `model name` of /proc/cpuinfo).
    pub cpu_model: String,
}

/// A small system file, as the record reads it (os-release is a link on most systems).
const SYSTEM_FILE: InputKind = InputKind {
    what: "a system description file",
    max_bytes: 4 << 20,
    links: Links::Follow,
};

/// The value of the first `key` line (`key=value` or `key : value`) of a system file, unquoted.
fn system_fact(path: &str, key: &str, separator: char) -> Option<String> {
    let text = read_input_text(std::path::Path::new(path), SYSTEM_FILE).ok()?;
    text.lines().find_map(|line| {
        let (k, v) = line.split_once(separator)?;
        (k.trim() == key).then(|| v.trim().trim_matches('"').to_string())
    })
}

impl MachineRecord {
    /// The machine this process runs on.
    pub fn this_machine() -> Self {
        let uname = rustix::system::uname();
        let text = |s: &std::ffi::CStr| s.to_string_lossy().into_owned();
        let unknown = || "unknown".to_string();
        let sysname = text(uname.sysname());
        Self {
            hostname: text(uname.nodename()),
            os: system_fact("/etc/os-release", "PRETTY_NAME", '=')
                .unwrap_or_else(|| sysname.clone()),
            kernel: format!("{sysname} {}", text(uname.release())),
            arch: text(uname.machine()),
            cpus: std::thread::available_parallelism().map_or(0, usize::from),
            cpu_model: system_fact("/proc/cpuinfo", "model name", ':').unwrap_or_else(unknown),
        }
    }

    /// "host (Debian GNU/Linux 12, Linux 6.1.0, x86_64, 2 CPUs: ...)".
    pub fn describe(&self) -> String {
        format!(
            "{} ({}, {}, {}, {} CPUs: {})",
            self.hostname, self.os, self.kernel, self.arch, self.cpus, self.cpu_model
        )
    }
}

/// Where the key `numerics.coupling` is left unset, what `params` says instead of a value.
const COUPLING_UNSET: &str = "# coupling: unset, so each command's default: \"sampled\" for \
     simulate, run and dyno; \"continuous\" for transmissibility, tune and campaigns (\"sampled\" \
     with a relief valve time constant)";

/// The parameters of `config` as TOML, every key (`numerics.coupling` as a comment naming each
/// command's default when it is unset), followed by the derived damper constants as comments:
/// what `damper-host params` prints and a run's `params.toml` holds.
pub fn params_text(config: &Config) -> Result<String, toml::ser::Error> {
    let mut text = toml::to_string_pretty(config)?;
    if config.numerics.coupling.is_none() {
        text = with_line_in_table(&text, "[numerics]", COUPLING_UNSET);
    }
    let g = &config.damper;
    let [front, rear] = config.half_car_struts(DamperKind::Sequential);
    let one_dof = config.strut_config(DamperKind::Sequential, config.one_dof.spring_n_per_m);
    let alpha = g.effective_area_m2();
    let mut lines = vec![
        String::new(),
        "# derived (docs/design.md §3.1)".to_string(),
        format!("# K_o = {:.5e} Pa s^2/m^2", g.orifice_coefficient()),
        format!("# lambda = {:.6}", g.pressure_ratio()),
        format!("# alpha = {alpha:.5e} m^2"),
        format!(
            "# alpha K_o = {:.1} N s^2/m^2",
            alpha * g.orifice_coefficient()
        ),
        format!(
            "# gas stiffness at Z = 0 = {:.2} N/m",
            g.gas_stiffness_at_rest_n_per_m()
        ),
    ];
    for (name, strut) in [("1-DOF", one_dof), ("front", front), ("rear", rear)] {
        lines.push(format!(
            "# P12_0 {name}: {:.5e} Pa (force cap {:.1} N)",
            strut.relief_pressure_pa,
            strut.relief_pressure_pa * alpha
        ));
    }
    for line in lines {
        text.push_str(&line);
        text.push('\n');
    }
    Ok(text)
}

/// `toml` with `line` added as the last line of the table headed `header` (before the blank
/// line that ends it); unchanged if there is no such table.
fn with_line_in_table(toml: &str, header: &str, line: &str) -> String {
    let mut out = String::with_capacity(toml.len() + line.len() + 1);
    let mut in_table = false;
    let mut added = false;
    for l in toml.lines() {
        if in_table && !added && (l.trim().is_empty() || l.starts_with('[')) {
            out.push_str(line);
            out.push('\n');
            added = true;
        }
        if l.starts_with('[') {
            in_table = l.trim() == header;
        }
        out.push_str(l);
        out.push('\n');
    }
    if in_table && !added {
        out.push_str(line);
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Coupling;

    #[test]
    fn params_name_the_coupling_set_or_not() {
        let unset = params_text(&Config::default()).unwrap();
        let numerics = unset.split("[numerics]").nth(1).unwrap();
        let numerics = numerics.split("\n[").next().unwrap();
        assert!(numerics.contains("# coupling: unset"), "{numerics}");
        let mut config = Config::default();
        config.numerics.coupling = Some(Coupling::Continuous);
        let set = params_text(&config).unwrap();
        assert!(set.contains("coupling = \"continuous\""), "{set}");
        assert!(!set.contains("# coupling: unset"), "{set}");
    }

    #[test]
    fn params_text_reads_back_as_the_same_configuration() {
        let mut config = Config::default();
        config.numerics.coupling = Some(Coupling::Sampled);
        config.relief.tuning_factor = 1.5;
        let text = params_text(&config).unwrap();
        let back: Config = toml::from_str(&text).unwrap();
        assert_eq!(back, config);
        assert_eq!(params_text(&back).unwrap(), text);
    }

    #[test]
    fn this_build_and_machine_are_named() {
        let tool = ToolRecord::this_build();
        assert_eq!(tool.name, "damper-host");
        assert!(!tool.commit.is_empty());
        let machine = MachineRecord::this_machine();
        assert!(machine.cpus > 0);
        assert!(machine.kernel.starts_with("Linux "), "{}", machine.kernel);
    }
}
