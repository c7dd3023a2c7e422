//! Command, variable and domain identifiers of the TraCI protocol (API version 22, SUMO 1.28),
//! named after SUMO's `TraCIConstants`. Only those this client uses are listed.

// Control commands.
pub const CMD_GETVERSION: u8 = 0x00;
pub const CMD_LOAD: u8 = 0x01;
pub const CMD_SIMSTEP: u8 = 0x02;
pub const CMD_SETORDER: u8 = 0x03;
pub const CMD_CLOSE: u8 = 0x7F;

// Domains (get command ids; set = get + 0x20, variable subscribe = get + 0x30,
// context subscribe = get - 0x20; responses = command + 0x10).
pub const DOM_JUNCTION: u8 = 0xa9;
pub const DOM_LANE: u8 = 0xa3;
pub const DOM_VEHICLE: u8 = 0xa4;
pub const DOM_VEHICLETYPE: u8 = 0xa5;
pub const DOM_ROUTE: u8 = 0xa6;
pub const DOM_EDGE: u8 = 0xaa;
pub const DOM_SIMULATION: u8 = 0xab;

pub const fn get_cmd(domain: u8) -> u8 {
    domain
}
pub const fn set_cmd(domain: u8) -> u8 {
    domain + 0x20
}
pub const fn subscribe_variable_cmd(domain: u8) -> u8 {
    domain + 0x30
}
pub const fn subscribe_context_cmd(domain: u8) -> u8 {
    domain - 0x20
}
pub const fn response_of(cmd: u8) -> u8 {
    cmd + 0x10
}

// Vehicle variables.
pub const VAR_SPEED: u8 = 0x40;
pub const VAR_POSITION: u8 = 0x42;
pub const VAR_ANGLE: u8 = 0x43;
pub const VAR_LENGTH: u8 = 0x44;
pub const VAR_COLOR: u8 = 0x45;
pub const VAR_WIDTH: u8 = 0x4d;
pub const VAR_ROAD_ID: u8 = 0x50;
pub const VAR_LANE_ID: u8 = 0x51;
pub const VAR_LANE_INDEX: u8 = 0x52;
pub const VAR_LANEPOSITION: u8 = 0x56;
pub const VAR_ACCELERATION: u8 = 0x72;
pub const VAR_DISTANCE: u8 = 0x84;
pub const VAR_SPEEDSETMODE: u8 = 0xb3;
pub const VAR_LANECHANGE_MODE: u8 = 0xb6;
pub const VAR_ALLOWED_SPEED: u8 = 0xb7;
pub const VAR_SPEED_FACTOR: u8 = 0x5e;
pub const VAR_LATERAL_LANE_POSITION: u8 = 0xb8;
pub const VAR_TYPE: u8 = 0x4f;
pub const VAR_MAXSPEED: u8 = 0x41;
pub const VAR_ACCEL: u8 = 0x46;
pub const VAR_DECEL: u8 = 0x47;
pub const VAR_MAXSPEED_LAT: u8 = 0xba;
pub const VAR_EDGES: u8 = 0x54;
/// Generic parameter (get: key; set: compound of key and value strings).
pub const VAR_PARAMETER: u8 = 0x7e;
pub const CMD_CHANGESUBLANE: u8 = 0x15;
pub const MOVE_TO_XY: u8 = 0xb4;
pub const ADD_FULL: u8 = 0x85;
pub const REMOVE: u8 = 0x81;
pub const ROUTE_ADD: u8 = 0x80;
pub const TRACI_ID_LIST: u8 = 0x00;

// Simulation variables.
pub const VAR_TIME: u8 = 0x66;
pub const VAR_DEPARTED_VEHICLES_IDS: u8 = 0x74;
pub const VAR_ARRIVED_VEHICLES_IDS: u8 = 0x7a;
pub const VAR_COLLIDING_VEHICLES_IDS: u8 = 0x81;
pub const VAR_COLLISIONS: u8 = 0x23;
pub const VAR_MIN_EXPECTED_VEHICLES: u8 = 0x7d;

// Status results.
pub const RTYPE_OK: u8 = 0x00;
pub const RTYPE_NOTIMPLEMENTED: u8 = 0x01;
pub const RTYPE_ERR: u8 = 0xFF;

/// The TraCI API versions this client speaks.
pub const SUPPORTED_API_VERSIONS: &[i32] = &[21, 22];
