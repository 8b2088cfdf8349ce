//! Frame identifiers: a base per frame kind plus the node id (0 = front, 1 = rear).

use core::fmt;

/// A damper node on the bus; one node per strut.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct NodeId(u8);

impl NodeId {
    /// Highest node id the id plan leaves room for.
    pub const MAX: u8 = 0x3f;
    /// The front strut's node.
    pub const FRONT: Self = Self(0);
    /// The rear strut's node.
    pub const REAR: Self = Self(1);

    /// A node id, if it fits the id plan.
    pub const fn new(value: u8) -> Option<Self> {
        if value <= Self::MAX {
            Some(Self(value))
        } else {
            None
        }
    }

    /// The number.
    pub const fn value(self) -> u8 {
        self.0
    }

    /// The strut this node serves, if it is one of the half-car's two.
    pub const fn strut(self) -> Option<&'static str> {
        match self.0 {
            0 => Some("front"),
            1 => Some("rear"),
            _ => None,
        }
    }
}

/// `node 0 (front)`, `node 1 (rear)`, `node 5`: how messages name a node.
impl fmt::Display for NodeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.strut() {
            Some(strut) => write!(f, "node {} ({strut})", self.0),
            None => write!(f, "node {}", self.0),
        }
    }
}

/// Base identifier of the Motion frame (host -> node).
pub const MOTION_BASE: u16 = 0x100;
/// Base identifier of the Force frame (node -> host).
pub const FORCE_BASE: u16 = 0x180;
/// Base identifier of the XCP command (XCP master -> node): CTO packets of XCP on CAN.
pub const XCP_COMMAND_BASE: u16 = 0x200;
/// Base identifier of the XCP response (node -> XCP master): responses, events and DAQ packets.
pub const XCP_RESPONSE_BASE: u16 = 0x280;
/// Base identifier of the parameter request (host -> node).
pub const PARAM_REQUEST_BASE: u16 = 0x600;
/// Base identifier of the parameter acknowledge (node -> host).
pub const PARAM_ACK_BASE: u16 = 0x580;
/// Base identifier of the heartbeat (node -> host).
pub const HEARTBEAT_BASE: u16 = 0x700;

/// Which frame an 11-bit identifier carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FrameId {
    /// Relative motion for a node.
    Motion(NodeId),
    /// A node's force answer.
    Force(NodeId),
    /// A parameter set/get for a node.
    ParamRequest(NodeId),
    /// A node's parameter acknowledge / read-back.
    ParamAck(NodeId),
    /// A node's heartbeat.
    Heartbeat(NodeId),
    /// An XCP command to a node (master -> slave); below Motion and Force in priority.
    XcpCommand(NodeId),
    /// A node's XCP response, event or DAQ packet (slave -> master); below Motion and Force.
    XcpResponse(NodeId),
}

impl FrameId {
    /// The 11-bit identifier; also the frame's E2E Data ID.
    pub fn raw(self) -> u16 {
        let (base, node) = match self {
            Self::Motion(n) => (MOTION_BASE, n),
            Self::Force(n) => (FORCE_BASE, n),
            Self::ParamRequest(n) => (PARAM_REQUEST_BASE, n),
            Self::ParamAck(n) => (PARAM_ACK_BASE, n),
            Self::Heartbeat(n) => (HEARTBEAT_BASE, n),
            Self::XcpCommand(n) => (XCP_COMMAND_BASE, n),
            Self::XcpResponse(n) => (XCP_RESPONSE_BASE, n),
        };
        base + u16::from(node.value())
    }

    /// The frame an identifier carries, if it is one of ours.
    pub fn from_raw(raw: u16) -> Option<Self> {
        type Make = fn(NodeId) -> FrameId;
        let bases: [(u16, Make); 7] = [
            (MOTION_BASE, Self::Motion),
            (FORCE_BASE, Self::Force),
            (PARAM_REQUEST_BASE, Self::ParamRequest),
            (PARAM_ACK_BASE, Self::ParamAck),
            (HEARTBEAT_BASE, Self::Heartbeat),
            (XCP_COMMAND_BASE, Self::XcpCommand),
            (XCP_RESPONSE_BASE, Self::XcpResponse),
        ];
        bases.iter().find_map(|&(base, make)| {
            let offset = raw.checked_sub(base)?;
            let node = NodeId::new(u8::try_from(offset).ok()?)?;
            Some(make(node))
        })
    }

    /// The frame's message name in the DBC files without its node suffix (`Motion`, `Force`,
    /// `ParamRequest`, `ParamAck`, `Heartbeat`, `XcpCommand`, `XcpResponse`); on the CAN FD
    /// set the exchange frames are `MotionFd` and `ForceFd`.
    pub fn dbc_base_name(self, fd: bool) -> &'static str {
        match (self, fd) {
            (Self::Motion(_), false) => "Motion",
            (Self::Motion(_), true) => "MotionFd",
            (Self::Force(_), false) => "Force",
            (Self::Force(_), true) => "ForceFd",
            (Self::ParamRequest(_), _) => "ParamRequest",
            (Self::ParamAck(_), _) => "ParamAck",
            (Self::Heartbeat(_), _) => "Heartbeat",
            (Self::XcpCommand(_), _) => "XcpCommand",
            (Self::XcpResponse(_), _) => "XcpResponse",
        }
    }

    /// The node the frame concerns.
    pub fn node(self) -> NodeId {
        match self {
            Self::Motion(n)
            | Self::Force(n)
            | Self::ParamRequest(n)
            | Self::ParamAck(n)
            | Self::Heartbeat(n)
            | Self::XcpCommand(n)
            | Self::XcpResponse(n) => n,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_follow_the_plan() {
        assert_eq!(FrameId::Motion(NodeId::FRONT).raw(), 0x100);
        assert_eq!(FrameId::Force(NodeId::REAR).raw(), 0x181);
        assert_eq!(FrameId::ParamRequest(NodeId::REAR).raw(), 0x601);
        assert_eq!(FrameId::ParamAck(NodeId::FRONT).raw(), 0x580);
        assert_eq!(FrameId::Heartbeat(NodeId::REAR).raw(), 0x701);
        assert_eq!(FrameId::XcpCommand(NodeId::FRONT).raw(), 0x200);
        assert_eq!(FrameId::XcpCommand(NodeId::REAR).raw(), 0x201);
        assert_eq!(FrameId::XcpResponse(NodeId::FRONT).raw(), 0x280);
        assert_eq!(FrameId::XcpResponse(NodeId::REAR).raw(), 0x281);
    }

    #[test]
    fn xcp_ids_are_below_the_exchange_in_priority_and_clash_with_no_other_id() {
        let max = NodeId::new(NodeId::MAX).unwrap();
        for xcp in [FrameId::XcpCommand, FrameId::XcpResponse] {
            // Lower id = higher priority: every XCP id loses arbitration to every exchange id.
            assert!(xcp(NodeId::FRONT).raw() > FrameId::Force(max).raw());
            assert_eq!(FrameId::from_raw(xcp(max).raw()), Some(xcp(max)));
        }
        assert_eq!(FrameId::from_raw(0x240), None);
        assert_eq!(FrameId::from_raw(0x2c0), None);
    }

    #[test]
    fn frames_are_named_as_the_dbcs_name_them() {
        assert_eq!(
            FrameId::Motion(NodeId::FRONT).dbc_base_name(false),
            "Motion"
        );
        assert_eq!(FrameId::Force(NodeId::REAR).dbc_base_name(true), "ForceFd");
        assert_eq!(
            FrameId::Heartbeat(NodeId::REAR).dbc_base_name(true),
            "Heartbeat"
        );
    }

    #[test]
    fn nodes_are_named_by_number_and_strut() {
        assert_eq!(NodeId::FRONT.to_string(), "node 0 (front)");
        assert_eq!(NodeId::REAR.to_string(), "node 1 (rear)");
        assert_eq!(NodeId::new(5).unwrap().to_string(), "node 5");
    }

    #[test]
    fn raw_ids_round_trip() {
        for raw in 0..0x800u16 {
            if let Some(id) = FrameId::from_raw(raw) {
                assert_eq!(id.raw(), raw);
            }
        }
        assert_eq!(FrameId::from_raw(0x0ff), None);
        assert_eq!(FrameId::from_raw(0x140), None);
    }
}
