//! Batches of TraCI commands sent as one message, and the decoding of their reply.
//!
//! A [`Batch`] collects framed commands together with what each one answers (a bare status, a
//! value, a subscription result, or the step's subscription results). [`decode_reply`] walks the
//! reply in the same order: SUMO writes each command's status followed by its response, and the
//! simulationStep's response (the subscription results) last, which is why a batch may hold at
//! most one step and only as its last command.

use crate::error::TraciError;
use crate::ids::*;
use crate::subscription::{read_subscription, SubscriptionResult};
use crate::wire::{frame_command, tag, Reader, Value, Writer};

/// What a queued command answers after its status.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Answer {
    Status,
    Value,
    Subscription,
    Version,
    Step,
}

/// One decoded answer, in the order the commands were queued.
#[derive(Debug, Clone, PartialEq)]
pub enum Response {
    /// A command that answers only with a status (set, load, close, setOrder).
    Done,
    /// A get command's value.
    Value(Value),
    /// The immediate result of a subscribe command.
    Subscribed(SubscriptionResult),
    /// getVersion: API version and software string.
    Version(i32, String),
    /// simulationStep: every active subscription's result.
    Step(Vec<SubscriptionResult>),
    /// SUMO refused this command; the rest of the batch still ran.
    Failed { command: String, status: u8, message: String },
}

/// Commands to send in one TCP round trip.
#[derive(Debug, Default, Clone)]
pub struct Batch {
    bytes: Vec<u8>,
    queue: Vec<(u8, Answer, String)>,
    body: Writer,
}

impl Batch {
    pub fn new() -> Self {
        Self::default()
    }
    pub fn is_empty(&self) -> bool {
        self.queue.is_empty()
    }
    pub fn len(&self) -> usize {
        self.queue.len()
    }
    /// Empties the batch, keeping its buffers for reuse.
    pub fn clear(&mut self) {
        self.bytes.clear();
        self.queue.clear();
    }
    /// Refuses batches SUMO cannot answer in order: a simulationStep must come last (SUMO
    /// writes its answer last whatever its place), at most once, and not beside a subscribe
    /// command (seen with SUMO 1.28: the subscribe's status and first result are dropped from
    /// a reply that also holds a step).
    pub fn check(&self) -> Result<(), TraciError> {
        let steps = self.queue.iter().filter(|(_, a, _)| *a == Answer::Step).count();
        if steps == 0 {
            return Ok(());
        }
        if steps > 1 || self.queue.last().map(|(_, a, _)| *a) != Some(Answer::Step) {
            return Err(TraciError::Protocol("a batch holds at most one simulationStep, as its last command".into()));
        }
        if self.queue.iter().any(|(_, a, _)| *a == Answer::Subscription) {
            return Err(TraciError::Protocol(
                "a subscribe command cannot share a message with simulationStep (SUMO drops its answer): send it in its own batch".into(),
            ));
        }
        Ok(())
    }

    /// The framed commands (without the message length).
    pub fn bytes(&self) -> &[u8] {
        &self.bytes
    }
    fn push(&mut self, id: u8, answer: Answer, name: String) {
        frame_command(&mut self.bytes, id, &self.body.buf);
        self.body.buf.clear();
        self.queue.push((id, answer, name));
    }

    pub fn get_version(&mut self) -> &mut Self {
        self.push(CMD_GETVERSION, Answer::Version, "getVersion".into());
        self
    }
    /// simulationStep to `target_time` seconds (0 = one step).
    pub fn step(&mut self, target_time: f64) -> &mut Self {
        self.body.f64(target_time);
        self.push(CMD_SIMSTEP, Answer::Step, "simulationStep".into());
        self
    }
    /// load: restart the simulation with a whole new argument list (options are not kept).
    pub fn load(&mut self, args: &[String]) -> &mut Self {
        self.body.value(&Value::StringList(args.to_vec()));
        self.push(CMD_LOAD, Answer::Status, "load".into());
        self
    }
    pub fn close(&mut self) -> &mut Self {
        self.push(CMD_CLOSE, Answer::Status, "close".into());
        self
    }
    pub fn set_order(&mut self, order: i32) -> &mut Self {
        self.body.i32(order);
        self.push(CMD_SETORDER, Answer::Status, "setOrder".into());
        self
    }
    /// A get command on `domain` (e.g. [`DOM_VEHICLE`]).
    pub fn get(&mut self, domain: u8, var: u8, object: &str) -> &mut Self {
        self.body.u8(var).string(object);
        self.push(get_cmd(domain), Answer::Value, format!("get 0x{domain:02x}/0x{var:02x} of '{object}'"));
        self
    }
    /// A set command on `domain` with a typed value.
    pub fn set(&mut self, domain: u8, var: u8, object: &str, value: &Value) -> &mut Self {
        self.body.u8(var).string(object).value(value);
        self.push(set_cmd(domain), Answer::Status, format!("set 0x{domain:02x}/0x{var:02x} of '{object}'"));
        self
    }
    /// A variable subscription on one object for `[begin, end]` seconds.
    pub fn subscribe(&mut self, domain: u8, object: &str, begin: f64, end: f64, vars: &[u8]) -> &mut Self {
        self.body.f64(begin).f64(end).string(object).u8(vars.len() as u8);
        for v in vars {
            self.body.u8(*v);
        }
        let cmd = subscribe_variable_cmd(domain);
        self.push(cmd, Answer::Subscription, format!("subscribe 0x{cmd:02x} to '{object}'"));
        self
    }
    /// A context subscription: every object of `target_domain` within `range` metres of
    /// `object` (of `domain`), with `vars` of each.
    #[allow(clippy::too_many_arguments)]
    pub fn subscribe_context(
        &mut self,
        domain: u8,
        object: &str,
        begin: f64,
        end: f64,
        target_domain: u8,
        range: f64,
        vars: &[u8],
    ) -> &mut Self {
        self.body.f64(begin).f64(end).string(object).u8(target_domain).f64(range).u8(vars.len() as u8);
        for v in vars {
            self.body.u8(*v);
        }
        let cmd = subscribe_context_cmd(domain);
        self.push(cmd, Answer::Subscription, format!("context-subscribe 0x{cmd:02x} around '{object}'"));
        self
    }

    // Vehicle helpers.

    pub fn vehicle_set_speed(&mut self, veh: &str, speed: f64) -> &mut Self {
        self.set(DOM_VEHICLE, VAR_SPEED, veh, &Value::Double(speed))
    }
    pub fn vehicle_set_speed_mode(&mut self, veh: &str, mode: i32) -> &mut Self {
        self.set(DOM_VEHICLE, VAR_SPEEDSETMODE, veh, &Value::Int(mode))
    }
    pub fn vehicle_set_lane_change_mode(&mut self, veh: &str, mode: i32) -> &mut Self {
        self.set(DOM_VEHICLE, VAR_LANECHANGE_MODE, veh, &Value::Int(mode))
    }
    /// Sublane model: move sideways by `lat_dist` metres (positive = left).
    pub fn vehicle_change_sublane(&mut self, veh: &str, lat_dist: f64) -> &mut Self {
        self.set(DOM_VEHICLE, CMD_CHANGESUBLANE, veh, &Value::Double(lat_dist))
    }
    /// Place the vehicle at (x, y) with heading `angle` (degrees, 0 = north, clockwise).
    pub fn vehicle_move_to_xy(
        &mut self,
        veh: &str,
        edge: &str,
        lane: i32,
        x: f64,
        y: f64,
        angle: f64,
        keep_route: i8,
    ) -> &mut Self {
        let v = Value::Compound(vec![
            Value::String(edge.into()),
            Value::Int(lane),
            Value::Double(x),
            Value::Double(y),
            Value::Double(angle),
            Value::Byte(keep_route),
        ]);
        self.set(DOM_VEHICLE, MOVE_TO_XY, veh, &v)
    }
    /// The vehicle's speed factor: its allowed speed is the lane's limit times this (SUMO
    /// draws one per vehicle from the vType's speedFactor distribution, default normc(1, 0.1)).
    pub fn vehicle_set_speed_factor(&mut self, veh: &str, factor: f64) -> &mut Self {
        self.set(DOM_VEHICLE, VAR_SPEED_FACTOR, veh, &Value::Double(factor))
    }
    /// The vehicle's own lateral speed limit of the sublane model, m/s.
    pub fn vehicle_set_max_speed_lat(&mut self, veh: &str, speed: f64) -> &mut Self {
        self.set(DOM_VEHICLE, VAR_MAXSPEED_LAT, veh, &Value::Double(speed))
    }
    /// A generic parameter, e.g. `laneChangeModel.lcAccelLat` (the lane-change model's own).
    pub fn vehicle_set_parameter(&mut self, veh: &str, key: &str, value: &str) -> &mut Self {
        let v = Value::Compound(vec![Value::String(key.into()), Value::String(value.into())]);
        self.set(DOM_VEHICLE, VAR_PARAMETER, veh, &v)
    }
    pub fn vehicle_set_color(&mut self, veh: &str, rgba: [u8; 4]) -> &mut Self {
        self.set(DOM_VEHICLE, VAR_COLOR, veh, &Value::Color(rgba))
    }
    /// Insert a vehicle on an existing route (`depart` "now" or seconds, speeds as SUMO strings).
    pub fn vehicle_add(&mut self, veh: &str, route: &str, vtype: &str, depart: &str, depart_speed: &str) -> &mut Self {
        self.vehicle_add_at(veh, route, vtype, depart, "base", depart_speed)
    }
    /// [`Batch::vehicle_add`] at a depart position on the route's first edge (`depart_pos`
    /// metres as a string, or one of SUMO's words such as "base"). Inserted with depart "now",
    /// the vehicle is on the road after the next simulation step; a `setSpeed` queued after the
    /// add in the same message is accepted (SUMO 1.28: the vehicle is known once added) and
    /// holds from its first step.
    pub fn vehicle_add_at(
        &mut self,
        veh: &str,
        route: &str,
        vtype: &str,
        depart: &str,
        depart_pos: &str,
        depart_speed: &str,
    ) -> &mut Self {
        let s = |x: &str| Value::String(x.to_string());
        let v = Value::Compound(vec![
            s(route),
            s(vtype),
            s(depart),
            s("best"),
            s(depart_pos),
            s(depart_speed),
            s("current"),
            s("max"),
            s("current"),
            s(""),
            s(""),
            s(""),
            Value::Int(0),
            Value::Int(0),
        ]);
        self.set(DOM_VEHICLE, ADD_FULL, veh, &v)
    }
    pub fn vehicle_remove(&mut self, veh: &str) -> &mut Self {
        self.set(DOM_VEHICLE, REMOVE, veh, &Value::Byte(2))
    }
    /// Define a route from a list of edges.
    pub fn route_add(&mut self, route: &str, edges: &[String]) -> &mut Self {
        self.set(DOM_ROUTE, ROUTE_ADD, route, &Value::StringList(edges.to_vec()))
    }
}

/// Decodes the reply to `batch`, one [`Response`] per queued command.
pub fn decode_reply(batch: &Batch, reply: &[u8]) -> Result<Vec<Response>, TraciError> {
    batch.check()?;
    let mut r = Reader::new(reply);
    let mut out = Vec::with_capacity(batch.queue.len());
    for (cmd, answer, name) in &batch.queue {
        let (id, body_len) = r.command_header()?;
        let start = r.position();
        if id != *cmd {
            return Err(TraciError::Protocol(format!(
                "status for command 0x{id:02x} where 0x{cmd:02x} ({name}) was expected"
            )));
        }
        let status = r.u8()?;
        let message = r.string()?;
        r.skip(body_len.saturating_sub(r.position() - start))?;
        if status != RTYPE_OK {
            out.push(Response::Failed { command: name.clone(), status, message });
            continue;
        }
        out.push(match answer {
            Answer::Status => Response::Done,
            Answer::Version => {
                let (_, len) = r.command_header()?;
                let at = r.position();
                let api = r.i32()?;
                let software = r.string()?;
                r.skip(len.saturating_sub(r.position() - at))?;
                Response::Version(api, software)
            }
            Answer::Value => {
                let (_, len) = r.command_header()?;
                let at = r.position();
                let var = r.u8()?;
                let _object = r.string()?;
                let value = read_variable_value(&mut r, *cmd, var)?;
                r.skip(len.saturating_sub(r.position() - at))?;
                Response::Value(value)
            }
            Answer::Subscription => Response::Subscribed(read_subscription(&mut r)?),
            Answer::Step => {
                let n = r.i32()?;
                if n < 0 {
                    return Err(TraciError::Protocol(format!("negative subscription count {n}")));
                }
                let mut subs = Vec::with_capacity(n as usize);
                for _ in 0..n {
                    subs.push(read_subscription(&mut r)?);
                }
                Response::Step(subs)
            }
        });
    }
    if !r.is_empty() {
        return Err(TraciError::Protocol(format!(
            "{} bytes left over after the answers to {} commands",
            r.remaining(),
            batch.queue.len()
        )));
    }
    Ok(out)
}

/// Reads a variable's typed value; `cmd` is the get or subscription command (or response) of
/// its domain. Mends one SUMO quirk: the simulation's collisions value (0x23) declares an item
/// count of 1 + 4n but carries 1 + 9n items (n collisions of 9 fields each).
pub(crate) fn read_variable_value(r: &mut Reader<'_>, cmd: u8, var: u8) -> Result<Value, TraciError> {
    let simulation = matches!(cmd, 0xab | 0xbb | 0xdb | 0xeb);
    if simulation && var == VAR_COLLISIONS {
        let t = r.u8()?;
        if t != tag::COMPOUND {
            return r.value_of(t);
        }
        let _declared = r.i32()?;
        let first = r.value()?;
        let n = first.as_i32().unwrap_or(0).max(0) as usize;
        let mut items = Vec::with_capacity(1 + 9 * n);
        items.push(first);
        for _ in 0..9 * n {
            items.push(r.value()?);
        }
        return Ok(Value::Compound(items));
    }
    r.value()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_speed_is_framed_byte_exact() {
        let mut b = Batch::new();
        b.vehicle_set_speed("ego", 2.0);
        // len = 1 + 1 + 1 (var) + 4 + 3 (id) + 1 + 8 (tagged double) = 19
        let mut expect = vec![19, 0xc4, 0x40, 0, 0, 0, 3, b'e', b'g', b'o', 0x0B];
        expect.extend_from_slice(&2.0f64.to_be_bytes());
        assert_eq!(b.bytes(), &expect[..]);
    }

    #[test]
    fn set_parameter_is_a_compound_of_two_strings() {
        let mut b = Batch::new();
        b.vehicle_set_parameter("e", "k", "v");
        // 1 len + 1 id + 1 var + (4+1) id + 1 tag + 4 count + 2 x (1 tag + 4 + 1) = 25
        let expect =
            vec![25, 0xc4, 0x7e, 0, 0, 0, 1, b'e', 0x0F, 0, 0, 0, 2, 0x0C, 0, 0, 0, 1, b'k', 0x0C, 0, 0, 0, 1, b'v'];
        assert_eq!(b.bytes(), &expect[..]);
    }

    #[test]
    fn context_subscription_is_framed_byte_exact() {
        let mut b = Batch::new();
        b.subscribe_context(DOM_VEHICLE, "e", 0.0, 1.0, DOM_VEHICLE, 50.0, &[VAR_SPEED, VAR_POSITION]);
        let mut expect = vec![0u8; 0];
        // 1 len + 1 id + 8 + 8 + (4+1) + 1 domain + 8 range + 1 count + 2 vars = 35
        expect.extend_from_slice(&[35, 0x84]);
        expect.extend_from_slice(&0.0f64.to_be_bytes());
        expect.extend_from_slice(&1.0f64.to_be_bytes());
        expect.extend_from_slice(&[0, 0, 0, 1, b'e', 0xa4]);
        expect.extend_from_slice(&50.0f64.to_be_bytes());
        expect.extend_from_slice(&[2, 0x40, 0x42]);
        assert_eq!(b.bytes(), &expect[..]);
    }

    /// A status: len, id, result, description.
    fn status(out: &mut Vec<u8>, id: u8, result: u8, msg: &str) {
        let mut w = Writer::new();
        w.u8(result).string(msg);
        frame_command(out, id, &w.buf);
    }

    #[test]
    fn batched_set_and_step_reply_decodes_in_order() {
        let mut b = Batch::new();
        b.vehicle_set_speed("ego", 1.0).vehicle_change_sublane("ego", 0.1).step(0.0);
        let mut reply = Vec::new();
        status(&mut reply, 0xc4, RTYPE_OK, "");
        status(&mut reply, 0xc4, RTYPE_ERR, "Vehicle 'ego' is not known");
        status(&mut reply, 0x02, RTYPE_OK, "");
        // one variable-subscription result: id 0xe4, object "ego", 1 var: speed = 3.0
        let mut w = Writer::new();
        w.string("ego").u8(1).u8(VAR_SPEED).u8(RTYPE_OK).value(&Value::Double(3.0));
        reply.extend_from_slice(&1i32.to_be_bytes());
        frame_command(&mut reply, 0xe4, &w.buf);

        let out = decode_reply(&b, &reply).unwrap();
        assert_eq!(out[0], Response::Done);
        match &out[1] {
            Response::Failed { message, .. } => assert!(message.contains("not known"), "{message}"),
            other => panic!("{other:?}"),
        }
        match &out[2] {
            Response::Step(subs) => {
                assert_eq!(subs.len(), 1);
                let SubscriptionResult::Variable(v) = &subs[0] else { panic!() };
                assert_eq!(v.object, "ego");
                assert_eq!(v.get(VAR_SPEED).and_then(Value::as_f64), Some(3.0));
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_step_before_other_commands_is_refused() {
        let mut b = Batch::new();
        b.step(0.0).vehicle_set_speed("ego", 1.0);
        let err = decode_reply(&b, &[]).unwrap_err();
        assert!(err.to_string().contains("last command"), "{err}");
        let mut b = Batch::new();
        b.subscribe(DOM_SIMULATION, "", 0.0, 1.0, &[VAR_TIME]).step(0.0);
        let err = b.check().unwrap_err();
        assert!(err.to_string().contains("own batch"), "{err}");
    }

    #[test]
    fn version_reply_decodes() {
        let mut b = Batch::new();
        b.get_version();
        let mut reply = Vec::new();
        status(&mut reply, 0x00, RTYPE_OK, "");
        let mut w = Writer::new();
        w.i32(22).string("SUMO 1.28.0");
        frame_command(&mut reply, 0x00, &w.buf);
        assert_eq!(decode_reply(&b, &reply).unwrap(), vec![Response::Version(22, "SUMO 1.28.0".into())]);
    }

    #[test]
    fn collisions_value_with_wrong_declared_count_decodes() {
        // SUMO declares 1 + 4n = 5 items for n = 1 but sends 1 + 9 = 10.
        let mut w = Writer::new();
        w.u8(tag::COMPOUND).i32(5).value(&Value::Int(1));
        for s in ["ego", "v1", "ego_t", "car"] {
            w.value(&Value::String(s.into()));
        }
        w.value(&Value::Double(10.0)).value(&Value::Double(3.0));
        w.value(&Value::String("collision".into())).value(&Value::String("e_0".into()));
        w.value(&Value::Double(12.5));
        w.u8(0x55); // a following byte that must stay unread
        let mut r = Reader::new(&w.buf);
        let v = read_variable_value(&mut r, 0xeb, VAR_COLLISIONS).unwrap();
        let Value::Compound(items) = v else { panic!() };
        assert_eq!(items.len(), 10);
        assert_eq!(r.remaining(), 1);
    }
}
