//! Subscription results: their wire layout, and plain structs to read them into.
//!
//! A variable-subscription result (response id = subscribe id + 0x10, e.g. 0xe4 for vehicles)
//! is: object id, variable count, then per variable its id, a status and a typed value. A
//! context-subscription result (e.g. 0x94) is: object id, context domain, variable count, object
//! count, then per object its id and per variable id, status, value.

use crate::batch::read_variable_value;
use crate::error::TraciError;
use crate::ids::*;
use crate::wire::{Reader, Value};

/// The values of one object's subscribed variables.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct VariableResult {
    pub response: u8,
    pub object: String,
    /// (variable id, value); a variable SUMO could not deliver holds its error string.
    pub values: Vec<(u8, Result<Value, String>)>,
}

impl VariableResult {
    pub fn get(&self, var: u8) -> Option<&Value> {
        self.values.iter().find(|(v, _)| *v == var).and_then(|(_, r)| r.as_ref().ok())
    }
    pub fn f64(&self, var: u8) -> Option<f64> {
        self.get(var).and_then(Value::as_f64)
    }
    pub fn string(&self, var: u8) -> Option<&str> {
        self.get(var).and_then(Value::as_str)
    }
}

/// Every object of the context domain around the subscribed object.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ContextResult {
    pub response: u8,
    /// The object the context is centred on.
    pub object: String,
    pub domain: u8,
    pub objects: Vec<VariableResult>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum SubscriptionResult {
    Variable(VariableResult),
    Context(ContextResult),
}

impl SubscriptionResult {
    pub fn object(&self) -> &str {
        match self {
            SubscriptionResult::Variable(v) => &v.object,
            SubscriptionResult::Context(c) => &c.object,
        }
    }
    pub fn response(&self) -> u8 {
        match self {
            SubscriptionResult::Variable(v) => v.response,
            SubscriptionResult::Context(c) => c.response,
        }
    }
}

/// Variable-subscription responses lie in 0xe0..=0xef (and a few above for newer domains);
/// context-subscription responses in 0x90..=0x9f.
fn is_context_response(id: u8) -> bool {
    (0x90..=0x9f).contains(&id)
}

fn read_var_entry(r: &mut Reader<'_>, response: u8) -> Result<(u8, Result<Value, String>), TraciError> {
    let var = r.u8()?;
    let status = r.u8()?;
    if status != RTYPE_OK {
        // The error comes as a typed string.
        let msg = match r.value()? {
            Value::String(s) => s,
            other => format!("{other:?}"),
        };
        return Ok((var, Err(msg)));
    }
    // The value's domain is the response's domain (context values are of the target domain,
    // which for our purposes is never the simulation).
    Ok((var, Ok(read_variable_value(r, response, var)?)))
}

/// Reads one framed subscription result.
pub fn read_subscription(r: &mut Reader<'_>) -> Result<SubscriptionResult, TraciError> {
    let (response, len) = r.command_header()?;
    let start = r.position();
    let object = r.string()?;
    let result = if is_context_response(response) {
        let domain = r.u8()?;
        let n_vars = r.u8()? as usize;
        let n_objects = r.i32()?;
        if n_objects < 0 {
            return Err(TraciError::Protocol(format!("negative object count {n_objects}")));
        }
        let mut objects = Vec::with_capacity(n_objects as usize);
        for _ in 0..n_objects {
            let id = r.string()?;
            let mut values = Vec::with_capacity(n_vars);
            for _ in 0..n_vars {
                values.push(read_var_entry(r, domain + 0x50)?);
            }
            objects.push(VariableResult { response, object: id, values });
        }
        SubscriptionResult::Context(ContextResult { response, object, domain, objects })
    } else {
        let n_vars = r.u8()? as usize;
        let mut values = Vec::with_capacity(n_vars);
        for _ in 0..n_vars {
            values.push(read_var_entry(r, response)?);
        }
        SubscriptionResult::Variable(VariableResult { response, object, values })
    };
    let used = r.position() - start;
    if used > len {
        return Err(TraciError::Protocol(format!(
            "subscription result 0x{response:02x} for '{}' overran its length {len} by {}",
            result.object(),
            used - len
        )));
    }
    r.skip(len - used)?;
    Ok(result)
}

/// One vehicle's pose and motion, as the environment subscribes to it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct VehicleState {
    pub id: String,
    /// Front-bumper centre, metres.
    pub x: f64,
    pub y: f64,
    /// SUMO angle: degrees, 0 = north, clockwise.
    pub angle_deg: f64,
    pub speed: f64,
    pub length: f64,
    pub width: f64,
}

/// The variables [`VehicleState::from_result`] reads; subscribe to these.
pub const VEHICLE_STATE_VARS: &[u8] = &[VAR_POSITION, VAR_ANGLE, VAR_SPEED, VAR_LENGTH, VAR_WIDTH];

impl VehicleState {
    pub fn from_result(v: &VariableResult) -> Result<Self, TraciError> {
        let missing = |what: &str| TraciError::Protocol(format!("vehicle '{}' result lacks {what}", v.object));
        let (x, y) = v.get(VAR_POSITION).and_then(Value::as_position).ok_or_else(|| missing("position"))?;
        Ok(Self {
            id: v.object.clone(),
            x,
            y,
            angle_deg: v.f64(VAR_ANGLE).ok_or_else(|| missing("angle"))?,
            speed: v.f64(VAR_SPEED).ok_or_else(|| missing("speed"))?,
            length: v.f64(VAR_LENGTH).unwrap_or(5.0),
            width: v.f64(VAR_WIDTH).unwrap_or(1.8),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{frame_command, Writer};

    #[test]
    fn context_result_decodes_every_object() {
        let mut w = Writer::new();
        w.string("ego").u8(DOM_VEHICLE).u8(2).i32(2);
        for (id, speed) in [("ego", 5.0), ("v7", 8.5)] {
            w.string(id);
            w.u8(VAR_SPEED).u8(RTYPE_OK).value(&Value::Double(speed));
            w.u8(VAR_POSITION).u8(RTYPE_OK).value(&Value::Position2D(1.0, 2.0));
        }
        let mut framed = Vec::new();
        frame_command(&mut framed, 0x94, &w.buf);
        let mut r = Reader::new(&framed);
        let SubscriptionResult::Context(c) = read_subscription(&mut r).unwrap() else { panic!() };
        assert_eq!(c.object, "ego");
        assert_eq!(c.objects.len(), 2);
        assert_eq!(c.objects[1].object, "v7");
        assert_eq!(c.objects[1].f64(VAR_SPEED), Some(8.5));
        assert!(r.is_empty());
    }

    #[test]
    fn failed_variable_keeps_its_error_and_the_rest_decodes() {
        let mut w = Writer::new();
        w.string("ego").u8(2);
        w.u8(VAR_SPEED).u8(RTYPE_ERR).value(&Value::String("no such var".into()));
        w.u8(VAR_ANGLE).u8(RTYPE_OK).value(&Value::Double(90.0));
        let mut framed = Vec::new();
        frame_command(&mut framed, 0xe4, &w.buf);
        let SubscriptionResult::Variable(v) = read_subscription(&mut Reader::new(&framed)).unwrap() else { panic!() };
        assert_eq!(v.values[0].1, Err("no such var".to_string()));
        assert_eq!(v.f64(VAR_ANGLE), Some(90.0));
    }
}
