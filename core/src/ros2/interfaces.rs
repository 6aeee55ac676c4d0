//! The ROS 2 interfaces an exported bag uses, as data: the standard Jazzy types formlog
//! writes and its own package `formlog_msgs`. From this one table come the `.msg` files of
//! `ros2/formlog_msgs/msg/` (checked in; a test fails when they drift), each schema's
//! complete definition (`definition.rs`) and each type's RIHS01 hash (`hash.rs`).
//!
//! The standard types are written with their fields, defaults and constants only: the
//! comments of the upstream `.msg` files are left out (rosbag2's encoding allows either,
//! docs/ROS2.md).

/// A primitive field type of the `.msg` language.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Prim {
    Bool,
    Uint8,
    Int32,
    Uint32,
    Uint64,
    Int64,
    Float64,
    String,
}

impl Prim {
    /// The name `.msg` files use.
    pub(crate) fn msg_name(self) -> &'static str {
        match self {
            Prim::Bool => "bool",
            Prim::Uint8 => "uint8",
            Prim::Int32 => "int32",
            Prim::Uint32 => "uint32",
            Prim::Uint64 => "uint64",
            Prim::Int64 => "int64",
            Prim::Float64 => "float64",
            Prim::String => "string",
        }
    }

    /// The `type_description_interfaces/msg/FieldType` id (REP 2011), before the shape's
    /// increment.
    pub(crate) fn type_id(self) -> u32 {
        match self {
            Prim::Uint8 => 3,
            Prim::Int32 => 6,
            Prim::Uint32 => 7,
            Prim::Int64 => 8,
            Prim::Uint64 => 9,
            Prim::Float64 => 11,
            Prim::Bool => 15,
            Prim::String => 17,
        }
    }
}

/// What a field holds: a primitive or another message.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Base {
    Prim(Prim),
    Msg(&'static MsgDef),
}

/// How many of its base a field holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Shape {
    /// Exactly one.
    One,
    /// A fixed-size array `T[N]`.
    Array(u32),
    /// A bounded sequence `T[<=N]`; formlog's optional values are `T[<=1]`.
    Bounded(u32),
    /// An unbounded sequence `T[]`.
    Unbounded,
}

/// One field of a message.
#[derive(Debug)]
pub(crate) struct Field {
    pub(crate) base: Base,
    pub(crate) shape: Shape,
    pub(crate) name: &'static str,
    /// A default value as the `.msg` file writes it after the name ("" for none).
    pub(crate) default: &'static str,
    /// The comment line written above the field in formlog_msgs ("" for none).
    pub(crate) doc: &'static str,
}

/// A constant of a message (formlog's enumerations are `uint8` constants).
#[derive(Debug)]
pub(crate) struct Constant {
    pub(crate) prim: Prim,
    pub(crate) name: &'static str,
    pub(crate) value: &'static str,
}

/// One message type.
#[derive(Debug)]
pub(crate) struct MsgDef {
    pub(crate) package: &'static str,
    pub(crate) name: &'static str,
    /// The comment lines at the top of a formlog_msgs file.
    pub(crate) doc: &'static [&'static str],
    /// A comment above the constants ("" for none).
    pub(crate) constants_doc: &'static str,
    pub(crate) constants: &'static [Constant],
    pub(crate) fields: &'static [Field],
}

impl MsgDef {
    /// `package/msg/Name`: the type name a bag's schema and metadata carry.
    pub(crate) fn full_name(&self) -> String {
        format!("{}/msg/{}", self.package, self.name)
    }

    /// `package/Name`: how a `.msg` file of another package refers to it, and the name
    /// rosbag2 writes in a dependency's `MSG:` line.
    pub(crate) fn short_name(&self) -> String {
        format!("{}/{}", self.package, self.name)
    }

    /// The message types its fields hold.
    pub(crate) fn nested(&self) -> impl Iterator<Item = &'static MsgDef> + '_ {
        self.fields.iter().filter_map(|f| match f.base {
            Base::Msg(m) => Some(m),
            Base::Prim(_) => None,
        })
    }
}

const fn field(base: Base, name: &'static str, doc: &'static str) -> Field {
    Field { base, shape: Shape::One, name, default: "", doc }
}

const fn prim(p: Prim, name: &'static str, doc: &'static str) -> Field {
    field(Base::Prim(p), name, doc)
}

const fn msg(m: &'static MsgDef, name: &'static str, doc: &'static str) -> Field {
    field(Base::Msg(m), name, doc)
}

const fn shaped(mut f: Field, shape: Shape) -> Field {
    f.shape = shape;
    f
}

const fn float(name: &'static str, doc: &'static str) -> Field {
    prim(Prim::Float64, name, doc)
}

const fn float_default(name: &'static str, default: &'static str) -> Field {
    Field { base: Base::Prim(Prim::Float64), shape: Shape::One, name, default, doc: "" }
}

const fn constant(name: &'static str, value: &'static str) -> Constant {
    Constant { prim: Prim::Uint8, name, value }
}

const fn standard(package: &'static str, name: &'static str, fields: &'static [Field]) -> MsgDef {
    MsgDef { package, name, doc: &[], constants_doc: "", constants: &[], fields }
}

// ---- The standard Jazzy types (builtin_interfaces, std_msgs, geometry_msgs, tf2_msgs).

pub(crate) static TIME: MsgDef = standard(
    "builtin_interfaces",
    "Time",
    &[prim(Prim::Int32, "sec", ""), prim(Prim::Uint32, "nanosec", "")],
);
pub(crate) static HEADER: MsgDef =
    standard("std_msgs", "Header", &[msg(&TIME, "stamp", ""), prim(Prim::String, "frame_id", "")]);
pub(crate) static POINT: MsgDef =
    standard("geometry_msgs", "Point", &[float("x", ""), float("y", ""), float("z", "")]);
pub(crate) static VECTOR3: MsgDef =
    standard("geometry_msgs", "Vector3", &[float("x", ""), float("y", ""), float("z", "")]);
pub(crate) static QUATERNION: MsgDef = standard(
    "geometry_msgs",
    "Quaternion",
    &[float_default("x", "0"), float_default("y", "0"), float_default("z", "0"), float_default("w", "1")],
);
pub(crate) static POSE: MsgDef =
    standard("geometry_msgs", "Pose", &[msg(&POINT, "position", ""), msg(&QUATERNION, "orientation", "")]);
pub(crate) static POSE_STAMPED: MsgDef =
    standard("geometry_msgs", "PoseStamped", &[msg(&HEADER, "header", ""), msg(&POSE, "pose", "")]);
pub(crate) static POSE_WITH_COVARIANCE: MsgDef = standard(
    "geometry_msgs",
    "PoseWithCovariance",
    &[msg(&POSE, "pose", ""), shaped(float("covariance", ""), Shape::Array(36))],
);
pub(crate) static POSE_WITH_COVARIANCE_STAMPED: MsgDef = standard(
    "geometry_msgs",
    "PoseWithCovarianceStamped",
    &[msg(&HEADER, "header", ""), msg(&POSE_WITH_COVARIANCE, "pose", "")],
);
pub(crate) static TWIST: MsgDef =
    standard("geometry_msgs", "Twist", &[msg(&VECTOR3, "linear", ""), msg(&VECTOR3, "angular", "")]);
pub(crate) static TWIST_STAMPED: MsgDef =
    standard("geometry_msgs", "TwistStamped", &[msg(&HEADER, "header", ""), msg(&TWIST, "twist", "")]);
pub(crate) static TWIST_WITH_COVARIANCE: MsgDef = standard(
    "geometry_msgs",
    "TwistWithCovariance",
    &[msg(&TWIST, "twist", ""), shaped(float("covariance", ""), Shape::Array(36))],
);
/// `nav_msgs/msg/Odometry`: read as a live pose source (never exported).
pub(crate) static ODOMETRY: MsgDef = standard(
    "nav_msgs",
    "Odometry",
    &[
        msg(&HEADER, "header", ""),
        prim(Prim::String, "child_frame_id", ""),
        msg(&POSE_WITH_COVARIANCE, "pose", ""),
        msg(&TWIST_WITH_COVARIANCE, "twist", ""),
    ],
);
pub(crate) static TRANSFORM: MsgDef = standard(
    "geometry_msgs",
    "Transform",
    &[msg(&VECTOR3, "translation", ""), msg(&QUATERNION, "rotation", "")],
);
pub(crate) static TRANSFORM_STAMPED: MsgDef = standard(
    "geometry_msgs",
    "TransformStamped",
    &[msg(&HEADER, "header", ""), prim(Prim::String, "child_frame_id", ""), msg(&TRANSFORM, "transform", "")],
);
pub(crate) static TF_MESSAGE: MsgDef =
    standard("tf2_msgs", "TFMessage", &[shaped(msg(&TRANSFORM_STAMPED, "transforms", ""), Shape::Unbounded)]);

// ---- formlog_msgs: formlog's own messages, field for field those of formlog-schemas.

/// The package's name.
pub(crate) const FORMLOG_MSGS: &str = "formlog_msgs";

const HEADER_DOC: &str = "header.stamp: the instant the message is about (see each type); frame_id is empty.";

pub(crate) static POSE_2D: MsgDef = MsgDef {
    package: FORMLOG_MSGS,
    name: "Pose2D",
    doc: &["A planar pose in the arena frame (formlog.Pose2D)."],
    constants_doc: "",
    constants: &[],
    fields: &[
        float("x", "X position in the arena frame, metres."),
        float("y", "Y position in the arena frame, metres."),
        float("theta", "Heading, radians, wrapped to (-pi, pi]."),
    ],
};

pub(crate) static CAMERA_MEASUREMENT: MsgDef = MsgDef {
    package: FORMLOG_MSGS,
    name: "CameraMeasurement",
    doc: &[
        "formlog.CameraMeasurement: a pose measured by a camera. Only nested (in CentreInput):",
        "a bag carries each measurement as a geometry_msgs/PoseStamped on /camera_C/robot_N/pose.",
    ],
    constants_doc: "",
    constants: &[],
    fields: &[
        prim(Prim::Uint32, "camera_id", "Camera that took the image (1-based)."),
        prim(Prim::Uint32, "robot_id", "Robot measured (1-based, R1..R3 as in the paper)."),
        prim(Prim::Uint64, "request_id", "The request this measurement answers."),
        prim(Prim::Uint64, "acquired_at_ns", "When the image was acquired, ns from the run's origin."),
        msg(&POSE_2D, "pose", "Measured pose (metres, radians)."),
    ],
};

pub(crate) static MEASUREMENT_REQUEST: MsgDef = MsgDef {
    package: FORMLOG_MSGS,
    name: "MeasurementRequest",
    doc: &[
        "formlog.MeasurementRequest on /centre/measurement_request: the Centre asks the cameras",
        "to acquire the listed robots at an instant. header.stamp: acquire_at_ns.",
    ],
    constants_doc: "",
    constants: &[],
    fields: &[
        msg(&HEADER, "header", HEADER_DOC),
        prim(Prim::Uint64, "request_id", "Unique, increasing id of the request."),
        shaped(
            prim(Prim::Uint32, "robot_ids", "Robots to measure (1-based ids, ascending)."),
            Shape::Unbounded,
        ),
        prim(
            Prim::Uint64,
            "acquire_at_ns",
            "When the cameras must acquire the image, ns from the run's origin.",
        ),
        prim(Prim::Uint64, "for_update_at_ns", "The control update instant t_k this measurement is for, ns."),
    ],
};

pub(crate) static TRIGGER_DECISION: MsgDef = MsgDef {
    package: FORMLOG_MSGS,
    name: "TriggerDecision",
    doc: &[
        "formlog.TriggerDecision on /centre/trigger: one control update and the predicted next",
        "one, with what it was computed from. header.stamp: t_ns.",
    ],
    constants_doc: "Values of reason and next_reason.",
    constants: &[
        constant("REASON_INITIAL", "0"),
        constant("REASON_LYAPUNOV", "1"),
        constant("REASON_T_MAX", "2"),
        constant("REASON_PERIODIC", "3"),
        constant("REASON_REMEASURE", "4"),
    ],
    fields: &[
        msg(&HEADER, "header", HEADER_DOC),
        prim(Prim::String, "strategy", "\"periodic\", \"centralized\" or \"decentralized\"."),
        shaped(
            prim(Prim::Uint32, "robot_ids", "Robots updated by this decision (1-based, ascending)."),
            Shape::Unbounded,
        ),
        prim(Prim::Uint64, "t_ns", "The update instant t_k, ns from the run's origin."),
        prim(Prim::Uint64, "next_t_ns", "The predicted next update instant t_k+1, ns."),
        prim(Prim::Uint8, "reason", "Why this update happened (REASON_*)."),
        prim(Prim::Uint8, "next_reason", "Why the next update is scheduled when it is (REASON_*)."),
        float("threshold", "Lyapunov threshold of the trigger: V0 or V0/N; dimensionless."),
        float("lyapunov", "Lyapunov function at t_k on the estimate: V (10) or V_n (9)."),
        float("predicted_next_lyapunov", "Predicted Lyapunov function at t_k+1."),
        prim(
            Prim::Bool,
            "measured",
            "True when a fresh measurement of every robot of this update arrived in time.",
        ),
    ],
};

pub(crate) static NETWORK_EVENT: MsgDef = MsgDef {
    package: FORMLOG_MSGS,
    name: "NetworkEvent",
    doc: &["formlog.NetworkEvent on /network/events (simulation): one wireless message. \
        header.stamp: sent_at_ns."],
    constants_doc: "Values of kind.",
    constants: &[
        constant("KIND_REQUEST", "0"),
        constant("KIND_MEASUREMENT", "1"),
        constant("KIND_COMMAND", "2"),
    ],
    fields: &[
        msg(&HEADER, "header", HEADER_DOC),
        prim(Prim::Uint8, "kind", "What the message carried (KIND_*)."),
        prim(Prim::Uint64, "message_id", "Unique id of the message in this run."),
        prim(Prim::Uint32, "robot_id", "Robot concerned (for a request: its first robot)."),
        prim(Prim::Uint64, "sent_at_ns", "When it was sent, ns from the run's origin."),
        shaped(
            prim(Prim::Uint64, "delivered_at_ns", "When it was delivered, ns; empty when it was lost."),
            Shape::Bounded(1),
        ),
    ],
};

pub(crate) static CENTRE_INPUT: MsgDef = MsgDef {
    package: FORMLOG_MSGS,
    name: "CentreInput",
    doc: &[
        "formlog.CentreInput on /centre/input: one input of the Centre, in the order it processed",
        "them. header.stamp: at_ns.",
    ],
    constants_doc: "Values of kind.",
    constants: &[constant("KIND_START", "0"), constant("KIND_TICK", "1"), constant("KIND_MEASUREMENT", "2")],
    fields: &[
        msg(&HEADER, "header", HEADER_DOC),
        prim(
            Prim::Uint64,
            "seq",
            "Position in the order the Centre processed its inputs, from 1 without gaps.",
        ),
        prim(Prim::Uint64, "at_ns", "Centre-clock time the input was handed over, ns from the run's origin."),
        prim(Prim::Uint8, "kind", "Start, tick or measurement (KIND_*)."),
        shaped(
            prim(Prim::Uint64, "late_ns", "For a tick: how late it was handed over, ns; empty otherwise."),
            Shape::Bounded(1),
        ),
        shaped(
            msg(&CAMERA_MEASUREMENT, "measurement", "For a measurement: the measurement; empty otherwise."),
            Shape::Bounded(1),
        ),
    ],
};

pub(crate) static REJECTED_INPUT: MsgDef = MsgDef {
    package: FORMLOG_MSGS,
    name: "RejectedInput",
    doc: &["formlog.RejectedInput on /centre/rejected: an input the Centre refused. header.stamp: at_ns."],
    constants_doc: "Values of kind.",
    constants: &[constant("KIND_START", "0"), constant("KIND_TICK", "1"), constant("KIND_MEASUREMENT", "2")],
    fields: &[
        msg(&HEADER, "header", HEADER_DOC),
        prim(Prim::Uint64, "at_ns", "When it was handed over, ns from the run's origin."),
        prim(Prim::Uint8, "kind", "What kind of input it was (KIND_*)."),
        prim(Prim::String, "reason", "Why it was refused, in words."),
        prim(
            Prim::Bool,
            "implausible",
            "True for a well-formed measurement the Centre did not believe (outside the \
                arena, or beyond the innovation gate).",
        ),
    ],
};

pub(crate) static REJECTED_DATAGRAM: MsgDef = MsgDef {
    package: FORMLOG_MSGS,
    name: "RejectedDatagram",
    doc: &[
        "formlog.RejectedDatagram on /network/rejected (field runs): a datagram refused before it",
        "could reach the Centre. header.stamp: at_ns.",
    ],
    constants_doc: "",
    constants: &[],
    fields: &[
        msg(&HEADER, "header", HEADER_DOC),
        prim(Prim::Uint64, "at_ns", "When it arrived, ns on the Centre's clock from the run's origin."),
        prim(Prim::String, "sender", "The address it came from (\"ip:port\")."),
        prim(
            Prim::String,
            "reason",
            "Why: oversized, malformed, version, unknown_sender, session, replayed, ...",
        ),
        prim(Prim::String, "detail", "What exactly was wrong, in words."),
        prim(Prim::String, "first_bytes", "Its first bytes (at most 64), hex."),
        prim(Prim::Uint64, "length", "Its length, bytes."),
    ],
};

pub(crate) static COMMAND_ACK: MsgDef = MsgDef {
    package: FORMLOG_MSGS,
    name: "CommandAck",
    doc: &[
        "formlog.CommandAck on /robot_N/ack (field runs): what became of one velocity command sent",
        "to a robot. header.stamp: sent_at_ns.",
    ],
    constants_doc: "",
    constants: &[],
    fields: &[
        msg(&HEADER, "header", HEADER_DOC),
        prim(Prim::Uint32, "robot_id", "The robot (1-based)."),
        prim(
            Prim::Uint64,
            "command_seq",
            "The seq of the command's envelope: the key the robot's ack names.",
        ),
        prim(Prim::Bool, "stop", "True for a stop the Centre sent on its way out."),
        prim(
            Prim::Uint64,
            "sent_at_ns",
            "When the command left the Centre's socket, ns from the run's origin.",
        ),
        prim(Prim::Uint64, "apply_at_ns", "When the Centre asked the robot to apply it, ns."),
        shaped(
            prim(
                Prim::Uint64,
                "received_at_ns",
                "When the robot received it, ns; empty when unacknowledged.",
            ),
            Shape::Bounded(1),
        ),
        shaped(
            prim(
                Prim::Uint64,
                "applied_at_ns",
                "When the robot applied it, or will, ns; empty when unacknowledged.",
            ),
            Shape::Bounded(1),
        ),
        shaped(
            prim(
                Prim::Uint64,
                "acked_at_ns",
                "When the ack reached the Centre, ns; empty when unacknowledged.",
            ),
            Shape::Bounded(1),
        ),
    ],
};

pub(crate) static CLOCK_SAMPLE: MsgDef = MsgDef {
    package: FORMLOG_MSGS,
    name: "ClockSample",
    doc: &[
        "formlog.ClockSample on /network/clock (field runs): one answered ping, the four instants of",
        "an NTP-style exchange. header.stamp: sent_ns.",
    ],
    constants_doc: "",
    constants: &[],
    fields: &[
        msg(&HEADER, "header", HEADER_DOC),
        prim(Prim::String, "device", "The device's wire name (\"camera_2\", \"robot_1\")."),
        prim(Prim::Uint64, "ping_seq", "The seq of the ping's envelope."),
        prim(Prim::Uint64, "sent_ns", "T1: the ping left the Centre, ns from the run's origin."),
        prim(Prim::Uint64, "device_received_ns", "T2: the device received it, device clock, ns."),
        prim(Prim::Uint64, "device_sent_ns", "T3: the device sent the pong, device clock, ns."),
        prim(Prim::Uint64, "received_ns", "T4: the pong reached the Centre, ns."),
        prim(Prim::Int64, "round_trip_ns", "(T4 - T1) - (T3 - T2): the time on the wire both ways, ns."),
        prim(
            Prim::Int64,
            "offset_ns",
            "((T2 - T1) + (T3 - T4)) / 2: the device's clock minus the Centre's, ns.",
        ),
    ],
};

pub(crate) static DEVICE_COUNTS: MsgDef = MsgDef {
    package: FORMLOG_MSGS,
    name: "DeviceCounts",
    doc: &["One device's datagrams since the capture began (cumulative); nested in LinkCounts."],
    constants_doc: "",
    constants: &[],
    fields: &[
        prim(Prim::String, "device", "The device's wire name."),
        prim(Prim::Uint64, "sent", "Datagrams the Centre sent it (every kind)."),
        prim(Prim::Uint64, "accepted", "Datagrams from it the gate admitted."),
        prim(Prim::Uint64, "pings", "Pings sent to it."),
        prim(Prim::Uint64, "pongs", "Pongs from it that answered a ping."),
        prim(Prim::Uint64, "orders", "Requests (cameras) or commands (robots) sent to it."),
        prim(Prim::Uint64, "answers", "Measurements (cameras) or acks (robots) from it."),
        prim(
            Prim::Uint64,
            "missing",
            "Datagrams of it that never arrived: gaps in its admitted sequence numbers.",
        ),
        prim(
            Prim::Uint64,
            "restarts",
            "Times a datagram began a new session of it (a restart, or a hello in its name).",
        ),
        prim(
            Prim::Bool,
            "silent",
            "True while nothing has been heard from it for longer than the silence bound (1 s).",
        ),
    ],
};

pub(crate) static LINK_COUNTS: MsgDef = MsgDef {
    package: FORMLOG_MSGS,
    name: "LinkCounts",
    doc: &[
        "formlog.LinkCounts on /network/counts (field runs): the link's cumulative datagram counts.",
        "header.stamp: at_ns.",
    ],
    constants_doc: "",
    constants: &[],
    fields: &[
        msg(&HEADER, "header", HEADER_DOC),
        prim(Prim::Uint64, "at_ns", "When the counts were taken, ns from the run's origin."),
        prim(Prim::Uint64, "received", "Datagrams read from the socket."),
        prim(Prim::Uint64, "accepted", "Of those, admitted by the gate."),
        prim(Prim::Uint64, "refused", "Of those, refused by the gate."),
        shaped(
            prim(
                Prim::Uint64,
                "kernel_dropped",
                "Datagrams the kernel dropped (full socket buffer); empty where unknown.",
            ),
            Shape::Bounded(1),
        ),
        shaped(
            msg(&DEVICE_COUNTS, "devices", "Per device of the scenario, cameras first."),
            Shape::Unbounded,
        ),
    ],
};

/// Every type of `formlog_msgs`, in file-name order (their `.msg` files).
pub(crate) static FORMLOG_TYPES: [&MsgDef; 12] = [
    &CAMERA_MEASUREMENT,
    &CENTRE_INPUT,
    &CLOCK_SAMPLE,
    &COMMAND_ACK,
    &DEVICE_COUNTS,
    &LINK_COUNTS,
    &MEASUREMENT_REQUEST,
    &NETWORK_EVENT,
    &POSE_2D,
    &REJECTED_DATAGRAM,
    &REJECTED_INPUT,
    &TRIGGER_DECISION,
];

/// The types a bag's topics carry (each with its dependencies).
pub(crate) static TOPIC_TYPES: [&MsgDef; 14] = [
    &POSE_STAMPED,
    &POSE_WITH_COVARIANCE_STAMPED,
    &TWIST,
    &TWIST_STAMPED,
    &TF_MESSAGE,
    &MEASUREMENT_REQUEST,
    &TRIGGER_DECISION,
    &NETWORK_EVENT,
    &CENTRE_INPUT,
    &REJECTED_INPUT,
    &REJECTED_DATAGRAM,
    &COMMAND_ACK,
    &CLOCK_SAMPLE,
    &LINK_COUNTS,
];

/// How a field's type is written in `def`'s `.msg` file: a bare name for a type of the
/// same package, `package/Name` for another package's.
fn type_text(def: &MsgDef, f: &Field) -> String {
    let base = match f.base {
        Base::Prim(p) => p.msg_name().to_string(),
        Base::Msg(m) if m.package == def.package => m.name.to_string(),
        Base::Msg(m) => m.short_name(),
    };
    match f.shape {
        Shape::One => base,
        Shape::Array(n) => format!("{base}[{n}]"),
        Shape::Bounded(n) => format!("{base}[<={n}]"),
        Shape::Unbounded => format!("{base}[]"),
    }
}

/// The `.msg` file of a type: its comment, constants and fields.
pub(crate) fn msg_text(def: &MsgDef) -> String {
    let mut out = String::new();
    for line in def.doc {
        out.push_str(&format!("# {line}\n"));
    }
    if !def.doc.is_empty() {
        out.push('\n');
    }
    if !def.constants_doc.is_empty() {
        out.push_str(&format!("# {}\n", def.constants_doc));
    }
    for c in def.constants {
        out.push_str(&format!("{} {}={}\n", c.prim.msg_name(), c.name, c.value));
    }
    if !def.constants.is_empty() {
        out.push('\n');
    }
    for f in def.fields {
        if !f.doc.is_empty() {
            out.push_str(&format!("# {}\n", f.doc));
        }
        out.push_str(&type_text(def, f));
        out.push(' ');
        out.push_str(f.name);
        if !f.default.is_empty() {
            out.push(' ');
            out.push_str(f.default);
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use formlog_schemas::catalogue::{FieldShape, Shape as Catalogue};
    use formlog_schemas::MessageKind;
    use std::collections::BTreeMap;

    /// Every message type of the catalogue by name, nested ones included.
    fn catalogue_types() -> BTreeMap<&'static str, Vec<FieldShape>> {
        fn collect(shape: &Catalogue, into: &mut BTreeMap<&'static str, Vec<FieldShape>>) {
            match shape {
                Catalogue::Message(name, fields) => {
                    into.insert(name, fields.clone());
                    fields.iter().for_each(|f| collect(&f.shape, into));
                }
                Catalogue::Option(s) | Catalogue::Seq(s) | Catalogue::Array(s, _) => collect(s, into),
                _ => {}
            }
        }
        let mut all = BTreeMap::new();
        MessageKind::ALL.iter().for_each(|k| collect(&k.shape(), &mut all));
        all
    }

    /// The `.msg` type a field of the catalogue's shape must have, as `.msg` text.
    fn msg_type(shape: &Catalogue) -> String {
        let (base, suffix) = match shape {
            Catalogue::Option(s) => (msg_type(s), "[<=1]".to_string()),
            Catalogue::Seq(s) => (msg_type(s), "[]".to_string()),
            Catalogue::Array(s, n) => (msg_type(s), format!("[{n}]")),
            other => (base_type(other).to_string(), String::new()),
        };
        base + &suffix
    }

    fn base_type(shape: &Catalogue) -> &'static str {
        match shape {
            Catalogue::Bool => "bool",
            Catalogue::U32 => "uint32",
            Catalogue::U64 => "uint64",
            Catalogue::I64 => "int64",
            Catalogue::F64 => "float64",
            Catalogue::Str => "string",
            Catalogue::Enum(_) => "uint8",
            Catalogue::Message(name, _) => name,
            nested => unreachable!("{nested:?} has a suffix"),
        }
    }

    /// `TMax` → `T_MAX`: a variant's name as a constant's suffix.
    fn upper_snake(variant: &str) -> String {
        let mut out = String::new();
        for (i, c) in variant.chars().enumerate() {
            if c.is_uppercase() && i > 0 {
                out.push('_');
            }
            out.push(c.to_ascii_uppercase());
        }
        out
    }

    #[test]
    fn every_formlog_msgs_type_has_the_catalogues_fields_in_order_after_its_header() {
        let catalogue = catalogue_types();
        for def in FORMLOG_TYPES {
            let fields =
                catalogue.get(def.name).unwrap_or_else(|| panic!("{}: not in the catalogue", def.name));
            let mut have: Vec<(&str, String)> =
                def.fields.iter().map(|f| (f.name, type_text(def, f))).collect();
            if TOPIC_TYPES.iter().any(|t| t.name == def.name) {
                assert_eq!(have.remove(0), ("header", "std_msgs/Header".to_string()), "{}", def.name);
            }
            let want: Vec<(&str, String)> = fields.iter().map(|f| (f.name, msg_type(&f.shape))).collect();
            assert_eq!(have, want, "{}: the .msg fields are the catalogue's", def.name);
        }
    }

    #[test]
    fn every_enumeration_field_has_a_constant_per_variant_at_its_position() {
        let catalogue = catalogue_types();
        for def in FORMLOG_TYPES {
            let mut want = BTreeMap::new();
            for f in &catalogue[def.name] {
                let Catalogue::Enum(variants) = f.shape else { continue };
                let prefix = f.name.rsplit('_').next().unwrap().to_uppercase();
                for (i, v) in variants.iter().enumerate() {
                    want.insert(format!("{prefix}_{}", upper_snake(v)), i.to_string());
                }
            }
            let have: BTreeMap<String, String> =
                def.constants.iter().map(|c| (c.name.to_string(), c.value.to_string())).collect();
            assert_eq!(have, want, "{}", def.name);
            assert!(def.constants.iter().all(|c| c.prim == Prim::Uint8), "{}", def.name);
        }
    }

    #[test]
    fn a_variant_name_becomes_the_constant_suffix_ros_uses() {
        assert_eq!(upper_snake("TMax"), "T_MAX");
        assert_eq!(upper_snake("Initial"), "INITIAL");
    }
}
