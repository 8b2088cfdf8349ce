//! `damper-host a2l`: the A2L it writes names every settable parameter at its map address
//! with the gate's limits, and bad arguments get one line. (pya2l reads the file in
//! scripts/test-all: bench/check_a2l.py.)

use damper_firmware::node::limits;
use damper_firmware::xcp::map::{parameter_address, parameter_name, Measurement};
use damper_protocol::frame::param::ParamId;

#[path = "support/binary.rs"]
mod binary;

use binary::damper_host;

fn a2l(args: &[&str]) -> String {
    let output = damper_host(args);
    assert!(output.status.success(), "{args:?}: {output:?}");
    String::from_utf8(output.stdout).expect("ASCII")
}

#[test]
fn every_settable_parameter_is_a_characteristic_with_the_gates_limits() {
    let text = a2l(&["a2l"]);
    assert!(text.starts_with("ASAP2_VERSION 1 71\n"));
    for param in ParamId::ALL {
        let name = parameter_name(param);
        let line = text
            .lines()
            .find(|l| l.contains(&format!("/begin CHARACTERISTIC {name} ")));
        match limits(param) {
            Some(l) => {
                let line = line.unwrap_or_else(|| panic!("{name} is not a characteristic"));
                // After the long identifier (a label with spaces, "relief pressure [Pa]"):
                // VALUE address layout 0 conversion lower upper.
                let after_long = line.rsplit_once("\" VALUE ").unwrap().1;
                let fields: Vec<&str> = after_long.split_whitespace().collect();
                let address = u32::from_str_radix(fields[0].trim_start_matches("0x"), 16).unwrap();
                let long = format!("\"{}\"", param.label());
                assert!(line.contains(&long), "{name}: long identifier {long}");
                assert_eq!(address, parameter_address(param), "{name}");
                let lower: f32 = fields[fields.len() - 2].parse().unwrap();
                let upper: f32 = fields[fields.len() - 1].parse().unwrap();
                assert_eq!((lower, upper), (l.lower, l.upper), "{name}");
            }
            None => assert!(
                line.is_none(),
                "{name} cannot be set but is a characteristic"
            ),
        }
    }
    for m in Measurement::ALL {
        let at = text
            .find(&format!("/begin MEASUREMENT {} ", m.name()))
            .unwrap_or_else(|| panic!("{} is not a measurement", m.name()));
        let address = format!("ECU_ADDRESS {:#x}", m.address());
        assert!(
            text[at..].lines().nth(1).unwrap().contains(&address),
            "{}",
            m.name()
        );
    }
}

#[test]
fn each_node_has_its_own_name_and_ids_and_fd_its_packet_size() {
    let front = a2l(&["a2l", "--node", "0"]);
    let rear = a2l(&["a2l", "--node", "1"]);
    assert!(front.contains("/begin PROJECT DamperNodeFront "));
    assert!(rear.contains("/begin PROJECT DamperNodeRear "));
    assert!(front.contains("CAN_ID_MASTER 0x200") && rear.contains("CAN_ID_MASTER 0x201"));
    assert!(front.contains("100 100 8 8\n"));
    assert!(a2l(&["a2l", "--fd"]).contains("100 100 64 64\n"));
}

#[test]
fn out_writes_the_file_and_bad_arguments_get_one_line() {
    let dir = std::env::temp_dir().join(format!("damper-a2l-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("front.a2l");
    let out = file.to_str().unwrap();
    assert!(damper_host(&["a2l", "--out", out]).status.success());
    assert_eq!(std::fs::read_to_string(&file).unwrap(), a2l(&["a2l"]));
    for (args, needle) in [
        (vec!["a2l", "--node", "2"], "--node"),
        (vec!["a2l", "--node", "x"], "--node"),
        (
            vec!["a2l", "--out", "/nonexistent-dir/x.a2l"],
            "cannot write /nonexistent-dir/x.a2l",
        ),
    ] {
        let output = damper_host(&args);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success(), "{args:?}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
