//! The TraCI client: one TCP connection (TCP_NODELAY, read timeout) to one SUMO, optionally
//! owning the SUMO process. A [`Batch`] goes out as one message and comes back as one reply:
//! one round trip however many commands it holds.

use std::io::{ErrorKind, Read, Write};
use std::net::TcpStream;
use std::path::Path;
use std::time::Duration;

use crate::batch::{decode_reply, Batch, Response};
use crate::error::TraciError;
use crate::ids::SUPPORTED_API_VERSIONS;
use crate::process::SumoProcess;
use crate::subscription::SubscriptionResult;
use crate::wire::Value;

/// Default read timeout: a SUMO step of a small scene takes well under a millisecond, a load
/// well under a few seconds.
pub const DEFAULT_TIMEOUT: Duration = Duration::from_secs(30);

#[derive(Debug)]
pub struct Client {
    stream: TcpStream,
    process: Option<SumoProcess>,
    timeout: Duration,
    send_buf: Vec<u8>,
    recv_buf: Vec<u8>,
    /// Version string SUMO reported.
    pub software: String,
    pub api_version: i32,
    /// Messages sent (each one TCP round trip).
    pub round_trips: u64,
}

impl Client {
    /// Starts `sumo` with `args` (without --remote-port, which this adds), connects and checks
    /// the API version.
    pub fn launch(sumo: &Path, args: &[String], log_dir: &Path) -> Result<Self, TraciError> {
        Self::launch_with_env(sumo, args, log_dir, &[])
    }

    /// [`Client::launch`] with environment variables for SUMO (e.g. `SUMO_HOME`).
    pub fn launch_with_env(
        sumo: &Path,
        args: &[String],
        log_dir: &Path,
        envs: &[(String, String)],
    ) -> Result<Self, TraciError> {
        let (process, stream) = SumoProcess::spawn_with_env(sumo, args, log_dir, envs)?;
        Self::from_stream(stream, Some(process))
    }

    /// Connects to a SUMO already listening on `port`.
    pub fn connect(port: u16) -> Result<Self, TraciError> {
        let stream = TcpStream::connect(("127.0.0.1", port))
            .map_err(|source| TraciError::Io { context: format!("connecting to port {port}"), source })?;
        Self::from_stream(stream, None)
    }

    fn from_stream(stream: TcpStream, process: Option<SumoProcess>) -> Result<Self, TraciError> {
        stream.set_nodelay(true).map_err(|source| TraciError::Io { context: "setting TCP_NODELAY".into(), source })?;
        let mut c = Client {
            stream,
            process,
            timeout: DEFAULT_TIMEOUT,
            send_buf: Vec::with_capacity(1024),
            recv_buf: Vec::with_capacity(64 * 1024),
            software: String::new(),
            api_version: 0,
            round_trips: 0,
        };
        c.set_timeout(DEFAULT_TIMEOUT)?;
        let (api, software) = c.version()?;
        if !SUPPORTED_API_VERSIONS.contains(&api) {
            return Err(TraciError::UnsupportedVersion { found: api, software, supported: SUPPORTED_API_VERSIONS });
        }
        c.api_version = api;
        c.software = software;
        Ok(c)
    }

    pub fn set_timeout(&mut self, t: Duration) -> Result<(), TraciError> {
        self.timeout = t;
        self.stream
            .set_read_timeout(Some(t))
            .map_err(|source| TraciError::Io { context: "setting the read timeout".into(), source })
    }

    /// The SUMO process this client started, if any.
    pub fn process_mut(&mut self) -> Option<&mut SumoProcess> {
        self.process.as_mut()
    }

    fn stderr_tail(&self) -> String {
        self.process.as_ref().map(|p| p.stderr_tail()).unwrap_or_default()
    }

    fn io_error(&mut self, e: std::io::Error, context: &str) -> TraciError {
        match e.kind() {
            ErrorKind::WouldBlock | ErrorKind::TimedOut => {
                TraciError::Timeout { seconds: self.timeout.as_secs_f64(), context: context.into() }
            }
            ErrorKind::UnexpectedEof
            | ErrorKind::ConnectionReset
            | ErrorKind::ConnectionAborted
            | ErrorKind::BrokenPipe
            | ErrorKind::NotConnected => {
                // Give a dying SUMO a moment to finish writing its stderr.
                if let Some(p) = self.process.as_mut() {
                    for _ in 0..20 {
                        if p.exited() {
                            break;
                        }
                        std::thread::sleep(Duration::from_millis(10));
                    }
                }
                TraciError::ConnectionLost { context: context.into(), stderr_tail: self.stderr_tail() }
            }
            _ => TraciError::Io { context: context.into(), source: e },
        }
    }

    /// Sends the batch as one message and decodes the reply.
    pub fn execute(&mut self, batch: &Batch) -> Result<Vec<Response>, TraciError> {
        batch.check()?;
        self.round_trips += 1;
        self.send_buf.clear();
        self.send_buf.extend_from_slice(&((batch.bytes().len() + 4) as i32).to_be_bytes());
        self.send_buf.extend_from_slice(batch.bytes());
        if let Err(e) = self.stream.write_all(&self.send_buf) {
            return Err(self.io_error(e, "sending commands"));
        }
        let mut len = [0u8; 4];
        if let Err(e) = self.stream.read_exact(&mut len) {
            return Err(self.io_error(e, "waiting for SUMO's reply"));
        }
        let total = i32::from_be_bytes(len);
        if total < 4 {
            return Err(TraciError::Protocol(format!("reply length {total} below 4")));
        }
        self.recv_buf.resize(total as usize - 4, 0);
        let mut buf = std::mem::take(&mut self.recv_buf);
        let read = self.stream.read_exact(&mut buf);
        self.recv_buf = buf;
        if let Err(e) = read {
            return Err(self.io_error(e, "reading SUMO's reply"));
        }
        decode_reply(batch, &self.recv_buf)
    }

    /// Like [`execute`](Self::execute), but the first refused command is an error.
    pub fn execute_ok(&mut self, batch: &Batch) -> Result<Vec<Response>, TraciError> {
        let out = self.execute(batch)?;
        for r in &out {
            if let Response::Failed { command, status, message } = r {
                return Err(TraciError::Command {
                    command: command.clone(),
                    status: *status,
                    message: message.clone(),
                });
            }
        }
        Ok(out)
    }

    pub fn version(&mut self) -> Result<(i32, String), TraciError> {
        let mut b = Batch::new();
        b.get_version();
        match self.execute_ok(&b)?.pop() {
            Some(Response::Version(api, s)) => Ok((api, s)),
            other => Err(TraciError::Protocol(format!("getVersion answered {other:?}"))),
        }
    }

    /// One simulation step (or up to `target_time`), returning the subscription results.
    pub fn step(&mut self, target_time: f64) -> Result<Vec<SubscriptionResult>, TraciError> {
        let mut b = Batch::new();
        b.step(target_time);
        match self.execute_ok(&b)?.pop() {
            Some(Response::Step(subs)) => Ok(subs),
            other => Err(TraciError::Protocol(format!("simulationStep answered {other:?}"))),
        }
    }

    /// Restarts the simulation with a new argument list (pass every option again).
    pub fn load(&mut self, args: &[String]) -> Result<(), TraciError> {
        let mut b = Batch::new();
        b.load(args);
        self.execute_ok(&b).map(|_| ())
    }

    /// A single get command.
    pub fn get(&mut self, domain: u8, var: u8, object: &str) -> Result<Value, TraciError> {
        let mut b = Batch::new();
        b.get(domain, var, object);
        match self.execute_ok(&b)?.pop() {
            Some(Response::Value(v)) => Ok(v),
            other => Err(TraciError::Protocol(format!("get answered {other:?}"))),
        }
    }

    /// Ends the simulation and the connection.
    pub fn close(mut self) -> Result<(), TraciError> {
        let mut b = Batch::new();
        b.close();
        let r = self.execute_ok(&b).map(|_| ());
        if let Some(p) = self.process.as_mut() {
            // SUMO exits by itself after close; give it a moment before Drop kills it.
            for _ in 0..50 {
                if p.exited() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{frame_command, frame_message, Writer};
    use std::net::TcpListener;

    /// A fake TraCI server on a free port: answers the first message with `reply` (framed
    /// commands), or never answers when `reply` is None.
    fn fake_server(reply: Option<Vec<u8>>) -> u16 {
        let l = TcpListener::bind(("127.0.0.1", 0)).unwrap();
        let port = l.local_addr().unwrap().port();
        std::thread::spawn(move || {
            let (mut s, _) = l.accept().unwrap();
            let mut len = [0u8; 4];
            s.read_exact(&mut len).unwrap();
            let mut body = vec![0u8; i32::from_be_bytes(len) as usize - 4];
            s.read_exact(&mut body).unwrap();
            match reply {
                Some(r) => {
                    s.write_all(&frame_message(&r)).unwrap();
                }
                None => std::thread::sleep(Duration::from_secs(5)),
            }
        });
        port
    }

    fn version_reply(api: i32) -> Vec<u8> {
        let mut out = Vec::new();
        let mut w = Writer::new();
        w.u8(0).string("");
        frame_command(&mut out, 0x00, &w.buf);
        let mut w = Writer::new();
        w.i32(api).string("SUMO 9.9.9");
        frame_command(&mut out, 0x00, &w.buf);
        out
    }

    #[test]
    fn unsupported_api_version_is_refused_with_the_fix() {
        let port = fake_server(Some(version_reply(99)));
        let err = Client::connect(port).unwrap_err();
        assert!(matches!(err, TraciError::UnsupportedVersion { found: 99, .. }), "{err}");
        assert!(err.to_string().contains("1.28.0"), "{err}");
    }

    #[test]
    fn a_silent_peer_is_a_timeout_not_a_hang() {
        let port = fake_server(None);
        let stream = TcpStream::connect(("127.0.0.1", port)).unwrap();
        stream.set_read_timeout(Some(Duration::from_millis(200))).unwrap();
        let mut c = Client {
            stream,
            process: None,
            timeout: Duration::from_millis(200),
            send_buf: Vec::new(),
            recv_buf: Vec::new(),
            software: String::new(),
            api_version: 22,
            round_trips: 0,
        };
        let err = c.version().unwrap_err();
        assert!(matches!(err, TraciError::Timeout { .. }), "{err}");
    }

    #[test]
    fn a_closed_peer_is_a_lost_connection() {
        let l = TcpListener::bind(("127.0.0.1", 0)).unwrap();
        let port = l.local_addr().unwrap().port();
        std::thread::spawn(move || {
            let (s, _) = l.accept().unwrap();
            drop(s);
        });
        let err = Client::connect(port).unwrap_err();
        assert!(matches!(err, TraciError::ConnectionLost { .. }), "{err}");
    }
}
