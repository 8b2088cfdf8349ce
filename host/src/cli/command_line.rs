//! How the command line is read, decided once for every command: a value that looks like a
//! negative number (`--tf -1`, `--amplitude -0.02`) is the option's value, never taken for
//! an unknown option, so that it reaches the option's own check, which names the rule it
//! breaks. (Lists whose first item may be negative, `--tf -1,2`, allow a leading hyphen
//! themselves: `allow_hyphen_values` on their arguments.)

/// `command` and its subcommands with every option that takes a value accepting a negative
/// number as its value.
pub fn with_negative_numbers(command: clap::Command) -> clap::Command {
    command
        .mut_args(|arg| {
            if arg.get_action().takes_values() {
                arg.allow_negative_numbers(true)
            } else {
                arg
            }
        })
        .mut_subcommands(with_negative_numbers)
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    use super::*;

    /// Every option of `command` and its subcommands, named with the command's path.
    fn options(command: &clap::Command, path: &str, found: &mut Vec<(String, clap::Arg)>) {
        for arg in command.get_arguments().filter(|a| !a.is_positional()) {
            found.push((format!("{path} --{}", arg.get_id()), arg.clone()));
        }
        for sub in command.get_subcommands() {
            options(sub, &format!("{path} {}", sub.get_name()), found);
        }
    }

    fn every_option(command: clap::Command) -> Vec<(String, clap::Arg)> {
        let mut command = command;
        command.build();
        let mut found = Vec::new();
        options(&command, "damper-host", &mut found);
        found
    }

    #[test]
    fn every_optional_value_shows_its_default_in_the_help() {
        let missing: Vec<String> = every_option(crate::Cli::command())
            .into_iter()
            .filter(|(_, a)| a.get_action().takes_values() && !a.is_required_set())
            .filter(|(_, a)| a.get_default_values().is_empty())
            .filter(|(_, a)| {
                let help = a.get_long_help().or(a.get_help());
                !help.is_some_and(|h| h.to_string().contains("[default: "))
            })
            .map(|(name, _)| name)
            .collect();
        assert!(missing.is_empty(), "no default in --help: {missing:?}");
    }

    #[test]
    fn every_option_with_a_value_takes_a_negative_number() {
        let options = every_option(with_negative_numbers(crate::Cli::command()));
        let values: Vec<_> = options
            .iter()
            .filter(|(_, a)| a.get_action().takes_values())
            .collect();
        assert!(values.len() > 50, "{} options", values.len());
        for (name, arg) in values {
            assert!(arg.is_allow_negative_numbers_set(), "{name}");
        }
    }
}
